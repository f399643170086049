// TUM trajectory files (docs/formats.md, "Trajectory output"): a "# timestamp tx ty tz qx qy qz qw"
// header, then one whitespace-separated line per pose, time in seconds, quaternion x,y,z,w.
#pragma once

#include <cstdint>
#include <filesystem>
#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec::io {

/// A pose at a time; in trajectory.tum it is T_T_I (pose of the IMU in the target frame).
struct StampedPose {
  int64_t t_ns = 0;
  SE3d pose;
};

/// Reads a TUM file. Times are converted to ns exactly (numbers.h). InputError (file:line) for a
/// wrong field count, a malformed or non-finite number, a quaternion far from unit norm, or
/// timestamps that are not strictly increasing.
std::vector<StampedPose> ReadTum(const std::filesystem::path& file);

/// Writes a TUM file atomically: seconds with exactly 9 decimals from the integer ns (a round
/// trip is exact), other values with the shortest text that reads back exactly. OutputError for
/// non-finite values or timestamps that are not strictly increasing.
void WriteTum(const std::filesystem::path& file, const std::vector<StampedPose>& poses);

}  // namespace dualspec::io
