#include "estimation/smoother/smoother_run.h"

#include <chrono>

#include "estimation/smoother/batch_smoother.h"
#include "estimation/smoother/window_smoother.h"

namespace dualspec::smoother {

std::optional<SmootherMode> ParseSmootherMode(const std::string& name) {
  if (name == "batch") return SmootherMode::kBatch;
  if (name == "window") return SmootherMode::kWindow;
  return std::nullopt;
}

SmootherModeRun RunSmootherMode(const io::AslDataset& dataset, const filter::EkfRunResult& ekf,
                                SmootherMode mode, const SmootherOptions& options) {
  SmootherModeRun run;
  const auto start = std::chrono::steady_clock::now();
  run.smoother = mode == SmootherMode::kBatch ? RunBatchSmoother(dataset, ekf, options)
                                              : RunWindowSmoother(dataset, ekf, options);
  run.record = ToRunRecord(run.smoother, dataset);
  run.smoother_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return run;
}

}  // namespace dualspec::smoother
