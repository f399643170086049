// One entry point for the post-flight modes (docs/smoother.md): runs the EKF the smoothers start
// from, then the batch or window smoother, and returns the run in the EKF's record format so that
// `dualspec estimate` and `dualspec compare` write and evaluate every mode the same way.
#pragma once

#include <optional>
#include <string>

#include "estimation/filter/ekf_runner.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/smoother/smoother_graph.h"

namespace dualspec::smoother {

enum class SmootherMode { kBatch, kWindow };

/// "batch" / "window" -> mode.
std::optional<SmootherMode> ParseSmootherMode(const std::string& name);

struct SmootherModeRun {
  filter::EkfRunResult record;  ///< the smoother's run, as filter::WriteEkfOutputs takes it
  SmootherResult smoother;
  double ekf_seconds = 0.0;       ///< the initialising EKF, wall clock
  double smoother_seconds = 0.0;  ///< the smoother incl. covariances and the IMU-rate output
};

/// Runs the smoother of `mode` over `dataset`, initialised from `ekf` (a standard-variant run
/// over the same dataset). filter::EkfInputError on unusable input (as RunEkf).
SmootherModeRun RunSmootherMode(const io::AslDataset& dataset, const filter::EkfRunResult& ekf,
                                SmootherMode mode, const SmootherOptions& options);

}  // namespace dualspec::smoother
