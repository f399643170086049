// The files of `dualspec imu-noise` (docs/imu-noise.md): imu_noise.yaml (Kalibr's imu.yaml keys,
// bias instability, per-axis figures) and allan.csv (the curves and the fitted model lines).
#pragma once

#include <filesystem>

#include "estimation/metrics/allan_deviation.h"

namespace dualspec {

/// Writes dir/imu_noise.yaml and dir/allan.csv for the analysis of `imu_file`, both formatted
/// before either is written (each atomically). OutputError when a file cannot be written.
void WriteImuNoiseOutputs(const std::filesystem::path& dir, const std::filesystem::path& imu_file,
                          const ImuAllanAnalysis& analysis);

}  // namespace dualspec
