// Why a hand-eye solution does not fit its images (docs/handeye.md, "When the solution does not
// fit"): the usual ways robot_poses.csv or --setup are got wrong, each tried as another reading
// of the same input.
#pragma once

#include <string>
#include <vector>

#include "calib/handeye/problem.h"

namespace dualspec::calib {

/// One reading of a hand-eye input other than the one given.
struct HandEyeReading {
  bool other_setup = false;  ///< the other setup (the same as robot poses holding T_E_B)
  bool millimetres = false;  ///< robot translations given in mm, not m
  bool xyzw = false;         ///< robot quaternions given as x, y, z, w, not w, x, y, z
  std::string Describe(HandEyeSetup given) const;  ///< what it would mean; what to change
};

/// Every reading but the given one (7: each combination of the three mistakes), fewest
/// changes first.
std::vector<HandEyeReading> AlternativeHandEyeReadings();

/// A robot reporting its flange farther than this (m) from its base is reporting millimetres;
/// the millimetre reading is tried only then.
inline constexpr double kMaxRobotReachM = 5.0;

/// The input as the reading takes it (the setup swapped, translations / 1000, quaternions
/// reordered).
HandEyeInput ReinterpretHandEyeInput(const HandEyeInput& input, const HandEyeReading& reading);

/// The message of a solution that does not fit (`fit`): which reading fits (a quick solve of
/// each on the same views, QuickHandEyeFit; the fewest changes that fit, the best of those) and
/// what to change, or, if none does, what else to check.
std::string ExplainHandEyeMisfit(const HandEyeInput& input, const HandEyeOptions& options,
                                 const HandEyeFit& fit);

}  // namespace dualspec::calib
