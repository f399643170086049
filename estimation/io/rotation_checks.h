// How far a rotation read from a file may be from a proper rotation, and what happens then. One
// place, so that CSV quaternions and YAML matrices follow the same documented rules
// (docs/formats.md, "Rotations in files").
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

namespace dualspec::io {

/// | |q| - 1 | up to this is round-off of printed decimals: the quaternion is normalised
/// silently. Beyond it the row is rejected (it is not a rotation, or columns are swapped).
constexpr double kUnitQuaternionTolerance = 1e-3;
/// max |R^T R - I| up to this: accepted as printed (then projected onto SO(3) exactly).
constexpr double kOrthonormalTolerance = 1e-6;
/// Up to this: projected onto SO(3) with a warning (a hand-typed or low-precision matrix).
/// Beyond it, or with det(R) < 0: rejected.
constexpr double kOrthonormalProjectTolerance = 1e-3;

/// Unit quaternion from file values; on failure returns false and sets *problem.
bool NormalizeFileQuaternion(const Eigen::Quaterniond& q, Eigen::Quaterniond* unit,
                             std::string* problem);

enum class RotationCheck { kOk, kProjected, kRejected };

/// Checks a rotation block read from a file; *rotation is the projection onto SO(3) unless
/// rejected, *deviation the max |R^T R - I|, *problem describes a rejection or projection.
RotationCheck CheckFileRotation(const Eigen::Matrix3d& R, Eigen::Matrix3d* rotation,
                                double* deviation, std::string* problem);

}  // namespace dualspec::io
