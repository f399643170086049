#include "calib/handeye/turned_views.h"

#include <algorithm>
#include <cmath>

#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::calib {
namespace {

// Rotation angle (rad) and translation along the rotation axis (m) of a motion: both unchanged
// by conjugation, T -> X T X^-1.
struct ScrewInvariants {
  double angle = 0.0;
  double pitch = 0.0;
};

ScrewInvariants Invariants(const SE3d& T) {
  const Eigen::Vector3d phi = LogSO3<double>(T.R());
  ScrewInvariants s;
  s.angle = phi.norm();
  if (s.angle > 1e-9) s.pitch = T.translation().dot(phi / s.angle);
  return s;
}

}  // namespace

SE3d HalfTurnAboutBoardCentre(const Eigen::Vector3d& centre_K) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  R(0, 0) = R(1, 1) = -1.0;
  return SE3d(R, centre_K - R * centre_K);
}

TurnedViews FindTurnedViews(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C0_K,
                            const SE3d& F, const std::vector<bool>& may_turn,
                            const TurnedViewOptions& options) {
  const int n = static_cast<int>(std::min(T_W_H.size(), T_C0_K.size()));
  const auto can_turn = [&](int v) {
    return may_turn.empty() || (v < static_cast<int>(may_turn.size()) && may_turn[v]);
  };
  int num_fixed = 0;
  for (int v = 0; v < n; ++v) num_fixed += can_turn(v) ? 0 : 1;
  TurnedViews out;
  out.turned.assign(n, false);
  out.margin.assign(n, 0.0);
  out.undecided.assign(n, false);
  if (n < 2 || n > kMaxViews) {
    out.too_many_views = n > kMaxViews;
    return out;
  }

  // cost[x][i * n + j]: mismatch of pair (i, j) when exactly x of the two views are turned.
  std::vector<double> cost[2];
  cost[0].assign(n * n, 0.0);
  cost[1].assign(n * n, 0.0);
  const double min_pitch_angle = options.min_pitch_angle_deg * kDegToRad;
  const double max_pitch_angle = options.max_pitch_angle_deg * kDegToRad;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      const ScrewInvariants a = Invariants(T_W_H[i].inverse() * T_W_H[j]);
      for (int x = 0; x < 2; ++x) {
        const SE3d B =
            x == 0 ? T_C0_K[i] * T_C0_K[j].inverse() : T_C0_K[i] * F * T_C0_K[j].inverse();
        const ScrewInvariants b = Invariants(B);
        double c = std::pow((a.angle - b.angle) / (options.angle_sigma_deg * kDegToRad), 2);
        const bool axes_defined = std::min(a.angle, b.angle) > min_pitch_angle &&
                                  std::max(a.angle, b.angle) < max_pitch_angle;
        if (axes_defined) c += std::pow((a.pitch - b.pitch) / (1e-3 * options.pitch_sigma_mm), 2);
        c = std::min(c, options.max_pair_cost);
        cost[x][i * n + j] = cost[x][j * n + i] = c;
      }
    }
  }
  const auto pair_cost = [&](int i, int j, bool ti, bool tj) {
    return cost[ti != tj ? 1 : 0][i * n + j];
  };
  const auto total = [&](const std::vector<bool>& t) {
    double sum = 0.0;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) sum += pair_cost(i, j, t[i], t[j]);
    return sum;
  };
  // Views in turn as the reference (at most kMaxReferences, spread over the set: each costs a
  // pass over all pairs): the others' orders relative to it, the best kept.
  constexpr int kMaxReferences = 64;
  const int step = std::max(1, n / kMaxReferences);
  std::vector<bool> best;
  double best_total = 0.0;
  for (int r = 0; r < n; r += step) {
    std::vector<bool> t(n, false);
    for (int j = 0; j < n; ++j)
      if (j != r) t[j] = cost[1][r * n + j] < cost[0][r * n + j];
    if (num_fixed > 0) {
      // Relative to the views that keep their order: turn all if most of those came out turned,
      // then hold them.
      int fixed_turned = 0;
      for (int v = 0; v < n; ++v) fixed_turned += !can_turn(v) && t[v] ? 1 : 0;
      if (2 * fixed_turned > num_fixed) t.flip();
      for (int v = 0; v < n; ++v)
        if (!can_turn(v)) t[v] = false;
    }
    const double sum = total(t);
    if (best.empty() || sum < best_total) {
      best = t;
      best_total = sum;
    }
  }
  // Then single-view changes while they lower the total.
  const auto change_cost = [&](const std::vector<bool>& t, int v) {
    double delta = 0.0;
    for (int j = 0; j < n; ++j) {
      if (j == v) continue;
      delta += pair_cost(v, j, !t[v], t[j]) - pair_cost(v, j, t[v], t[j]);
    }
    return delta;
  };
  for (int sweep = 0; sweep < 20; ++sweep) {
    bool changed = false;
    for (int v = 0; v < n; ++v) {
      if (can_turn(v) && change_cost(best, v) < -1e-12) {
        best[v] = !best[v];
        changed = true;
      }
    }
    if (!changed) break;
  }
  // The global half turn is a free choice of K: keep the detector's order where most views are.
  if (num_fixed == 0 && 2 * std::count(best.begin(), best.end(), true) > n) best.flip();
  out.turned = best;
  for (int v = 0; v < n; ++v) {
    out.margin[v] = change_cost(best, v);
    out.undecided[v] = can_turn(v) && out.margin[v] < options.min_margin;
    out.num_turned += best[v] ? 1 : 0;
    out.num_undecided += out.undecided[v] ? 1 : 0;
  }
  return out;
}

}  // namespace dualspec::calib
