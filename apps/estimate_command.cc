// dualspec estimate: runs the navigation filter over a rendezvous dataset and writes the
// trajectory, its sigmas and the update log (docs/ekf.md).
#include <gflags/gflags.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>
#include <string>
#include <utility>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "estimation/filter/ekf_runner.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/io/atomic_file.h"
#include "estimation/io/numbers.h"
#include "estimation/io/output_set.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/smoother/smoother_run.h"

DEFINE_string(mode, "ekf", "estimator: ekf, window or batch (smoothers, docs/smoother.md)");
DEFINE_string(variant, "standard",
              "ekf variant: standard (15-state error-state EKF with biases and gating) or "
              "thesis (the thesis' 10-state filter, equations corrected)");
DEFINE_string(estimate_extrinsic, "",
              "--mode batch: cameras whose T_I_C the smoother estimates under a prior at "
              "sensors.yaml's value, e.g. cam1 or cam0,cam1; writes OUT/calibration.yaml");
DEFINE_string(estimate_time_offset, "",
              "--mode batch: cameras whose time offset (t_imu = t_cam + td) the smoother "
              "estimates, e.g. cam1; writes OUT/calibration.yaml");
namespace dualspec::app {
namespace {

namespace fs = std::filesystem;

int Usage(const std::string& problem) { return UsageError("estimate", problem); }

void PrintCounts(const filter::EkfRunResult& run, const io::AslDataset& ds) {
  const filter::EkfRunCounts& c = run.counts;
  std::printf("  imu0: %d samples, %d propagated, %d before initialisation, %d rejected, %d gaps",
              c.imu_samples, c.imu_propagated, c.imu_before_init, c.imu_rejected, c.imu_gaps);
  // The largest gap only when there is one (the largest ordinary interval is not a gap).
  if (c.imu_gaps > 0)
    std::printf(" (largest %.3f s)", 1e-9 * static_cast<double>(c.imu_max_gap_ns));
  std::printf("\n");
  for (int cam = 0; cam < io::kDatasetCameras; ++cam) {
    const filter::EkfStreamCounts& s = c.streams[cam];
    const std::string name =
        ds.sensors.cams[cam] ? " (" + ds.sensors.cams[cam]->name + ")" : std::string();
    if (s.rows == 0) {
      std::printf("  vo%d%s: empty\n", cam, name.c_str());
      continue;
    }
    std::printf(
        "  vo%d%s: %d rows: %d accepted, %d rejected by the gate, %d late, %d invalid, "
        "%d used for initialisation, %d before initialisation, %d without IMU (outside its span, "
        "or, for the smoothers, in an IMU gap)\n",
        cam, name.c_str(), s.rows, s.accepted, s.rejected_gate, s.rejected_late, s.rejected_invalid,
        s.used_for_init, s.before_init, s.no_imu);
  }
  std::printf("  initialisations: %d, warnings: %d\n", c.initialisations, c.warnings);
  if (c.static_start)
    std::printf("  static start: at rest until %s s, %d zero-velocity updates (%d rejected)\n",
                io::FormatNanosecondsAsSeconds(c.static_start_end_ns).c_str(),
                c.zero_velocity_updates, c.zero_velocity_rejected);
}

void PrintMetrics(const metrics::EkfMetrics& m) {
  const metrics::AteResult& a = m.ate;
  std::printf(
      "  ATE (%zu poses, no alignment): position RMS %.4f m (max %.4f m), rotation RMS "
      "%.3f deg (max %.3f deg); final position error %.4f m\n",
      a.count, a.position_rms_m, a.position_max_m, a.rotation_rms_deg, a.rotation_max_deg,
      a.final_position_error_m);
  const metrics::NeesResult& n = m.nees;
  std::printf(
      "  NEES (%zu samples, mean; expected = dof): full %.2f (%d dof), attitude %.2f, "
      "position %.2f, velocity %.2f (3 dof each)\n",
      n.full.count, n.full.mean, n.full.dof, n.attitude.mean, n.position.mean, n.velocity.mean);
}

int Run() {
  // Every flag is checked before anything is read or written.
  // ekf, or a smoother (window, batch) that starts from the standard EKF's run.
  const std::optional<smoother::SmootherMode> smoother_mode =
      smoother::ParseSmootherMode(FLAGS_mode);
  if (FLAGS_mode != "ekf" && !smoother_mode)
    return Usage("unknown --mode '" + FLAGS_mode + "' (ekf, window or batch)");
  if (smoother_mode && FLAGS_variant != "standard")
    return Usage("--variant " + FLAGS_variant + " applies to --mode ekf only");
  smoother::SmootherOptions smoother_options;
  std::string problem;
  if (!smoother::ParseCameraList(FLAGS_estimate_extrinsic, &smoother_options.estimate_extrinsic,
                                 &problem))
    return Usage("--estimate_extrinsic: " + problem);
  if (!smoother::ParseCameraList(FLAGS_estimate_time_offset, &smoother_options.estimate_time_offset,
                                 &problem))
    return Usage("--estimate_time_offset: " + problem);
  const bool estimates_calibration =
      !FLAGS_estimate_extrinsic.empty() || !FLAGS_estimate_time_offset.empty();
  if (estimates_calibration && smoother_mode != smoother::SmootherMode::kBatch)
    return Usage(
        "--estimate_extrinsic and --estimate_time_offset need --mode batch (the EKF and the "
        "window hold sensors.yaml's calibration)");
  filter::EkfRunOptions options;
  if (FLAGS_variant == "standard") {
    options.variant = filter::FilterVariant::kStandard;
  } else if (FLAGS_variant == "thesis") {
    options.variant = filter::FilterVariant::kThesis;
  } else {
    return Usage("unknown --variant '" + FLAGS_variant + "' (standard or thesis)");
  }
  if (const std::string problem = EkfOptionsFromFlags(&options); !problem.empty())
    return Usage(problem);
  if (options.variant == filter::FilterVariant::kThesis &&
      options.static_init.mode == filter::StaticInitMode::kAuto)
    return Usage(
        "--static_init auto applies to the standard variant (the thesis filter has no "
        "bias states for the rest to settle)");
  if (FLAGS_dataset.empty()) return Usage("--dataset is required (an ASL dataset folder)");
  if (FLAGS_out.empty()) return Usage("--out is required (the folder to write the results to)");
  const fs::path out = FLAGS_out;
  if (const std::string problem = OutFolderProblem(out.string()); !problem.empty())
    return Usage(problem);

  std::vector<std::string> read_warnings;
  io::AslDataset dataset =
      io::ReadAslDatasetForEstimation(FLAGS_dataset, &read_warnings);  // InputError: exit 2
  for (const std::string& w : read_warnings)
    std::cerr << "dualspec estimate: warning: " << w << "\n";
  filter::EkfRunResult run;
  std::string poor_fit;  // of the EKF, which the smoothers start from
  std::optional<smoother::SmootherResult> smoothed;
  try {
    run = filter::RunEkf(dataset, options);
    poor_fit = filter::PoorFitWarning(run.counts);
    if (smoother_mode) {
      smoother::SmootherModeRun smoother_run =
          smoother::RunSmootherMode(dataset, run, *smoother_mode, smoother_options);
      run = std::move(smoother_run.record);
      smoothed = std::move(smoother_run.smoother);
    }
  } catch (const filter::EkfInputError& e) {
    std::cerr << "dualspec estimate: error: " << FLAGS_dataset << ": " << e.what()
              << ". Nothing was written.\n";
    return kExitBadInput;
  }
  std::optional<metrics::EkfMetrics> metrics;
  if (dataset.ground_truth && !dataset.ground_truth->empty()) {
    const metrics::GroundTruthInterpolator gt(*dataset.ground_truth);
    metrics = filter::EvaluateRun(run, gt);
  }
  std::string calibration_yaml;
  if (estimates_calibration) {
    // A camera without sensors.yaml section or usable VO rows cannot be calibrated: say so
    // rather than write its given values as estimates.
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      const bool missing =
          (smoother_options.estimate_extrinsic[c] && !smoothed->extrinsic_estimated[c]) ||
          (smoother_options.estimate_time_offset[c] && !smoothed->time_offset_estimated[c]);
      if (missing) {
        std::cerr << "dualspec estimate: error: " << FLAGS_dataset << ": cam" << c
                  << " cannot be calibrated: "
                  << (dataset.sensors.cams[c] ? "vo" + std::to_string(c) + " has no usable rows"
                                              : "sensors.yaml has no cam" + std::to_string(c))
                  << ". Drop cam" << c << " from --estimate_extrinsic/--estimate_time_offset. "
                  << "Nothing was written.\n";
        return kExitBadInput;
      }
    }
    calibration_yaml = smoother::FormatCalibrationYaml(*smoothed);
  }
  // All or nothing: the files land in OUT together, and an earlier run's metrics.yaml or
  // calibration.yaml does not stay beside this run's trajectory.
  io::OutputSet outputs(out, {{"", "sigma\\.csv", "sigma_theta"},
                              {"", "metrics\\.yaml", "dualspec estimate"},
                              {"", "calibration\\.yaml", "camera-IMU calibration"}});
  filter::WriteEkfOutputs(outputs.dir(), run, metrics ? &*metrics : nullptr);
  if (estimates_calibration)
    io::WriteFileAtomically(outputs.dir() / "calibration.yaml", calibration_yaml);
  outputs.Commit();

  std::printf("%s: %s (--variant %s, --init %s) on %s\n", out.string().c_str(),
              run.filter_name.c_str(), FLAGS_variant.c_str(), FLAGS_init.c_str(),
              FLAGS_dataset.c_str());
  PrintCounts(run, dataset);
  if (metrics) PrintMetrics(*metrics);
  if (estimates_calibration) std::printf("%s", smoother::SummarizeCalibration(*smoothed).c_str());
  for (const std::string& w : run.warnings)
    std::cerr << "dualspec estimate: warning: " << w << "\n";
  if (run.counts.warnings > static_cast<int>(run.warnings.size()))
    std::cerr << "dualspec estimate: " << run.counts.warnings - run.warnings.size()
              << " more warnings\n";
  // Last, so that it is what a reader sees: the outputs are written, for diagnosis.
  if (!poor_fit.empty()) std::cerr << "dualspec estimate: warning: " << poor_fit << "\n";
  std::printf("  wrote trajectory.tum%s, updates.csv%s%s\n",
              fs::exists(out / "sigma.csv") ? ", sigma.csv" : "", metrics ? ", metrics.yaml" : "",
              estimates_calibration ? ", calibration.yaml" : "");
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    estimate, "estimate", "estimate the IMU trajectory in the target frame from IMU and VO",
    "dualspec estimate --dataset DS --mode ekf|window|batch --out OUT [--variant standard|thesis] "
    "[--init vo|groundtruth] [--gate_probability P] [--static_init auto|off] "
    "[--estimate_extrinsic cam1] [--estimate_time_offset cam1]\n\n"
    "Runs the filter over DS (ASL layout: imu0, vo0, vo1, sensors.yaml, optional ground truth) "
    "and writes OUT/trajectory.tum (T_T_I at every IMU sample after initialisation), "
    "OUT/sigma.csv (1-sigma of attitude [rad], position, velocity and biases), OUT/updates.csv "
    "(every VO row: stream, status, NIS) and, with ground truth, OUT/metrics.yaml (ATE, NEES). "
    "Prints the counts of IMU samples, updates per stream and gaps (docs/ekf.md). With --mode "
    "batch, --estimate_extrinsic / --estimate_time_offset also estimate T_I_C and the time "
    "offset of the cameras named, with 1-sigma, into OUT/calibration.yaml (docs/smoother.md).",
    {"dataset", "mode", "variant", "init", "gate_probability", "static_init", "estimate_extrinsic",
     "estimate_time_offset", "out"},
    Run);

}  // namespace dualspec::app
