// Closed-form hand-eye solutions (docs/handeye.md): AX = XB (Park & Martin) over selected motion
// pairs, and the robot-world form AX = ZB (Shah's Kronecker method), with the degeneracy checks
// that say which motion is missing.
//
// Both take the same two lists, one entry per robot pose i:
//   T_W_H[i]  the "hand" H in the "world" W as the robot reports it,
//   T_C_K[i]  the board K in the camera C (e.g. from PnP),
// and solve for X = T_H_C (camera on the hand) and Z = T_W_K (board in the world), which satisfy
//   T_W_H[i] * X = Z * T_C_K[i]^-1   for every i.
// Eye-in-hand: W = B (robot base), H = E (flange): X = T_E_C, Z = T_B_K, T_W_H = T_B_E.
// Eye-to-hand: W = E, H = B: X = T_B_C, Z = T_E_K, T_W_H = T_E_B = T_B_E^-1.
#pragma once

#include <stdexcept>
#include <string>
#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

/// Hand-eye input that cannot give a trustworthy answer (too few poses, degenerate motion, no
/// board views, inconsistent files): the message says what is wrong and what to do.
class HandEyeInputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
  /// What SolveHandEye had warned about before it gave up (images skipped for their size, ...):
  /// often the cause, so the command prints them with the error.
  std::vector<std::string> warnings;
};

struct MotionPairOptions {
  /// Pairs of poses whose relative hand rotation is smaller than this are dropped: their
  /// rotation axis is dominated by noise.
  double min_pair_rotation_deg = 5.0;
  /// Pairs closer to a half turn than this are dropped as well (the axis sign is ambiguous).
  double max_pair_rotation_deg = 175.0;
  /// The rotation axes of the kept pairs must span at least this angle (two axes this far apart),
  /// else the rotation about their common axis and the translation along it are unobservable.
  double min_axis_angle_deg = 5.0;
  /// The largest relative rotation must reach this.
  double min_max_rotation_deg = 10.0;
};

/// What pair selection did.
struct MotionPairReport {
  int num_poses = 0;
  int num_pairs = 0;           ///< all pairs i < j
  int num_used = 0;            ///< kept
  int num_small_rotation = 0;  ///< dropped: rotation below min_pair_rotation_deg
  int num_near_half_turn = 0;  ///< dropped: rotation above max_pair_rotation_deg
  double max_rotation_deg = 0.0;
  double axis_spread_deg = 0.0;  ///< largest angle between two kept rotation axes (0..90)
  std::string Summary() const;
};

/// Checks that the hand motions can determine X and Z and returns the kept pairs (i, j).
/// HandEyeInputError, saying which motion to add, for fewer than 3 poses, too little rotation
/// or rotations about parallel axes only. `hand` names the frame H in messages.
std::vector<std::pair<int, int>> SelectMotionPairs(const std::vector<SE3d>& T_W_H,
                                                   const MotionPairOptions& options,
                                                   const std::string& hand,
                                                   MotionPairReport* report);

/// AX = XB by Park & Martin (1994): A = T_Hi_Hj, B = T_Ci_Cj over the selected pairs; the
/// rotation from the log-rotation vectors (alpha = R_X beta, solved by SVD with det = +1), then
/// the translation from (R_A - I) t_X = R_X t_B - t_A by least squares. Returns X = T_H_C.
SE3d SolveAxXbParkMartin(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C_K,
                         const std::vector<std::pair<int, int>>& pairs);

/// Z = T_W_K given X: the chordal mean of T_W_H[i] X T_C_K[i] over all poses.
SE3d BoardInWorld(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C_K, const SE3d& X);

struct AxZbSolution {
  SE3d X;  ///< T_H_C
  SE3d Z;  ///< T_W_K
};
/// AX = ZB by Shah (2013): with A_i = T_W_H[i], B_i = T_C_K[i]^-1, vec(R_Z) = (R_B ⊗ R_A) vec(R_X)
/// for every i; the singular vectors of sum_i R_B ⊗ R_A for the largest singular value give
/// vec(R_X) and vec(R_Z), projected onto SO(3); then [R_A, -I] [t_X; t_Z] = R_Z t_B - t_A by
/// least squares. Needs at least 3 poses with non-parallel rotation axes (see SelectMotionPairs).
AxZbSolution SolveAxZbShah(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C_K);

}  // namespace dualspec::calib
