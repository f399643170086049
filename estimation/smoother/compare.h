// EKF vs window vs batch on one dataset (`dualspec compare`, docs/smoother.md): runs the three
// modes, evaluates them against the ground truth when the dataset has it (ATE, RPE over 1 s and
// 10 s, NEES) and formats the metrics table (CSV, Markdown) and the data of the HTML report
// (scripts/compare_report.py).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "estimation/filter/ekf_runner.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/smoother/smoother_graph.h"

namespace dualspec::smoother {

/// Relative pose error over a fixed time step: for every estimate pose at t paired with the first
/// one at or after t + dt (within 5 ms), the translation and rotation angle of
/// (T_gt(t)^-1 T_gt(t+dt))^-1 (T_est(t)^-1 T_est(t+dt)); RMS over the pairs.
struct RpeResult {
  double dt_s = 0.0;
  size_t count = 0;
  double translation_rms_m = 0.0;
  double rotation_rms_deg = 0.0;
};
RpeResult ComputeRpe(const std::vector<io::StampedPose>& estimate,
                     const metrics::GroundTruthInterpolator& ground_truth, double dt_s);

struct ModeComparison {
  std::string mode;  ///< "ekf", "window", "batch"
  filter::EkfRunResult run;
  double runtime_s = 0.0;  ///< wall clock of this mode alone (the smoothers: without the EKF)
  std::optional<metrics::EkfMetrics> metrics;
  std::optional<RpeResult> rpe_1s;
  std::optional<RpeResult> rpe_10s;
};

struct ComparisonResult {
  std::vector<ModeComparison> modes;  ///< ekf, window, batch
};

/// Runs the three modes (the smoothers from the EKF's run). filter::EkfInputError on unusable
/// input.
ComparisonResult RunComparison(const io::AslDataset& dataset, const filter::EkfRunOptions& ekf,
                               const SmootherOptions& smoother);

/// metrics.csv and metrics.md (one row per mode; "nan" / "n/a" without ground truth).
std::string FormatComparisonCsv(const ComparisonResult& result);
std::string FormatComparisonMarkdown(const ComparisonResult& result);

/// The report data handed to scripts/compare_report.py (JSON): per mode the trajectory at 10 Hz
/// (position, 1-sigma of position), the ground truth at the same times, VO rows accepted per
/// stream, and the metrics table.
std::string ComparisonReportJson(const ComparisonResult& result, const io::AslDataset& dataset);

}  // namespace dualspec::smoother
