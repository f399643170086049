// Boards that look the same turned by 180 degrees (cols + rows even, CheckerboardSpec::
// IsSymmetricUnder180) let the detector number their corners from either end, independently in
// every image; the board frame K then jumps by a half turn between views and no hand-eye solution
// fits. The robot tells the two orders apart without knowing X or Z: for every two views i, j,
// A X = X B with A = T_W_H[i]^-1 T_W_H[j] and B = T_C_K[i] T_C_K[j]^-1, so A and B have the same
// rotation angle and the same translation along their rotation axis (conjugation invariants),
// and turning one view's order (T_C_K -> T_C_K F, F the half turn about the board's centre)
// changes B's (docs/handeye.md).
#pragma once

#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

/// F: the half turn about the board normal (z) through centre_K, K -> K; F = F^-1.
SE3d HalfTurnAboutBoardCentre(const Eigen::Vector3d& centre_K);

struct TurnedViewOptions {
  /// Scales of the invariant mismatch of a view pair (robot plus PnP noise; a wrong order
  /// typically mismatches by tens of degrees).
  double angle_sigma_deg = 2.0;
  double pitch_sigma_mm = 10.0;
  /// The axis and hence the pitch are used when both rotations are between these (deg).
  double min_pitch_angle_deg = 10.0;
  double max_pitch_angle_deg = 170.0;
  /// A pair's cost is capped here (squared sigmas), so that one bad pose cannot decide.
  double max_pair_cost = 25.0;
  /// A view whose other order costs less than this much more (summed over its pairs) is reported
  /// as undecided.
  double min_margin = 9.0;
};

/// Sets with more views are not checked (the pair table grows with the square of the views).
inline constexpr int kMaxViews = 4000;

struct TurnedViews {
  std::vector<bool> turned;     ///< per view: its corner order is the turned one
  std::vector<double> margin;   ///< per view: total cost of its other order minus this one's
  std::vector<bool> undecided;  ///< margin below TurnedViewOptions::min_margin
  int num_turned = 0;
  int num_undecided = 0;
  bool too_many_views = false;  ///< more than kMaxViews: nothing checked
};

/// Per view v (any camera, several views may share a robot pose): T_W_H[v] the hand pose of its
/// robot pose (as in closed_form.h) and T_C0_K[v] its board pose in camera 0 (PnP with the
/// detector's order); may_turn[v] whether its order can be the turned one (empty: every view).
/// Chooses the orders that make all view pairs agree. The views that cannot turn fix the global
/// choice; when all can, it keeps the majority of the detector's orders. Fewer than 2 views:
/// nothing turned; more than kMaxViews: nothing checked (too_many_views).
TurnedViews FindTurnedViews(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C0_K,
                            const SE3d& F, const std::vector<bool>& may_turn = {},
                            const TurnedViewOptions& options = {});

}  // namespace dualspec::calib
