// The TRON-like approach: exact derivatives (against finite differences), speed limit, range
// profile, rest at the waypoints, boresight on the target within the jitter, and Validate().
#include "estimation/sim/rendezvous_trajectory.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include "estimation/models/geometry/se3.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

// Instants where the jerk jumps (segment starts and ends): a finite difference straddling one
// sees that jump, so samples near them are skipped.
std::vector<double> Breakpoints(const RendezvousTrajectory& trajectory) {
  std::vector<double> t;
  const auto& waypoints = trajectory.Params().waypoints;
  for (size_t k = 0; k < waypoints.size(); ++k) {
    t.push_back(trajectory.ArrivalS(k));
    t.push_back(trajectory.ArrivalS(k) + waypoints[k].hold_s);
  }
  return t;
}

bool NearBreakpoint(double t, const std::vector<double>& breakpoints, double margin) {
  for (double b : breakpoints)
    if (std::abs(t - b) < margin) return true;
  return false;
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

TEST(RendezvousTrajectoryTest, DerivativesMatchFiniteDifferences) {
  const RendezvousTrajectory trajectory(RendezvousTrajectoryParams::TronApproach());
  const std::vector<double> breakpoints = Breakpoints(trajectory);
  // Central differences: truncation h^2/6 * third derivative (jerk ~1 m/s^3, angular terms
  // ~1 rad/s^3 at most) ~ 2e-9, round-off ~1e-16 * 4 / h ~ 4e-12.
  const double h = 1e-4;
  const double tolerance = 1e-6;
  int checked = 0;
  double max_omega = 0.0, max_accel = 0.0;
  for (double t = -2.0; t <= trajectory.MotionEndS() + 5.0; t += 0.0371) {
    if (NearBreakpoint(t, breakpoints, 2 * h)) continue;
    const TrajectoryState s = trajectory.Evaluate(t);
    const TrajectoryState before = trajectory.Evaluate(t - h);
    const TrajectoryState after = trajectory.Evaluate(t + h);
    const Eigen::Vector3d v_fd = (after.p_T_I - before.p_T_I) / (2 * h);
    const Eigen::Vector3d a_fd = (after.v_T_I - before.v_T_I) / (2 * h);
    // R(t+h) = R(t-h) Exp(2 h omega_I(t) + O(h^3)).
    const Eigen::Vector3d w_fd = LogSO3<double>(before.R_T_I.transpose() * after.R_T_I) / (2 * h);
    // d(phi)/dt of the rotation vector, consistent with omega = Jr(phi) phi_dot.
    const Eigen::Vector3d phi_dot_fd = (after.phi - before.phi) / (2 * h);
    ASSERT_LT((v_fd - s.v_T_I).norm(), tolerance) << "t=" << t;
    ASSERT_LT((a_fd - s.a_T_I).norm(), tolerance) << "t=" << t;
    ASSERT_LT((w_fd - s.omega_I).norm(), tolerance) << "t=" << t;
    ASSERT_LT((phi_dot_fd - s.phi_dot).norm(), 1e-5) << "t=" << t;
    ASSERT_LT((s.R_T_I - ExpSO3(s.phi)).norm(), 1e-12) << "t=" << t;
    ASSERT_LT((s.R_T_I.transpose() * s.R_T_I - Eigen::Matrix3d::Identity()).norm(), 1e-13);
    max_omega = std::max(max_omega, s.omega_I.norm());
    max_accel = std::max(max_accel, s.a_T_I.norm());
    ++checked;
  }
  std::printf("checked %d instants; max |omega| %.3f rad/s, max |a| %.3f m/s^2\n", checked,
              max_omega, max_accel);
  EXPECT_GT(checked, 2000);
  // The motion is not trivial: the pointing turns the body and the segments accelerate it.
  EXPECT_GT(max_omega, 0.1);
  EXPECT_GT(max_accel, 0.2);
}

TEST(RendezvousTrajectoryTest, ContinuousAndAtRestAtWaypoints) {
  const RendezvousTrajectory trajectory(RendezvousTrajectoryParams::TronApproach());
  const auto& waypoints = trajectory.Params().waypoints;
  const double eps = 1e-7;
  for (size_t k = 0; k < waypoints.size(); ++k) {
    const double arrival = trajectory.ArrivalS(k);
    for (double t : {arrival, arrival + waypoints[k].hold_s}) {
      const TrajectoryState before = trajectory.Evaluate(t - eps);
      const TrajectoryState after = trajectory.Evaluate(t + eps);
      // Position, velocity, acceleration and body rate do not jump at a breakpoint.
      EXPECT_LT((after.p_T_I - before.p_T_I).norm(), 1e-9) << "waypoint " << k;
      EXPECT_LT((after.v_T_I - before.v_T_I).norm(), 1e-6) << "waypoint " << k;
      EXPECT_LT((after.a_T_I - before.a_T_I).norm(), 1e-5) << "waypoint " << k;
      EXPECT_LT((after.omega_I - before.omega_I).norm(), 1e-5) << "waypoint " << k;
      const TrajectoryState at = trajectory.Evaluate(t);
      EXPECT_LT((at.p_T_I - waypoints[k].p_T_I).norm(), 1e-12) << "waypoint " << k;
      EXPECT_LT(at.v_T_I.norm(), 1e-12) << "waypoint " << k;
      EXPECT_LT(at.a_T_I.norm(), 1e-9) << "waypoint " << k;
    }
    // Holding in between.
    if (waypoints[k].hold_s > 0.0) {
      const TrajectoryState mid = trajectory.Evaluate(arrival + 0.5 * waypoints[k].hold_s);
      EXPECT_EQ((mid.p_T_I - waypoints[k].p_T_I).norm(), 0.0);
      EXPECT_EQ(mid.v_T_I.norm(), 0.0);
    }
  }
  // At rest before the start and after the end.
  EXPECT_EQ((trajectory.Evaluate(-10.0).p_T_I - waypoints.front().p_T_I).norm(), 0.0);
  EXPECT_EQ((trajectory.Evaluate(1e4).p_T_I - waypoints.back().p_T_I).norm(), 0.0);
}

TEST(RendezvousTrajectoryTest, SpeedAndRangeProfile) {
  const RendezvousTrajectory trajectory(RendezvousTrajectoryParams::TronApproach());
  double max_speed = 0.0, min_range = 1e9;
  for (double t = 0.0; t <= trajectory.MotionEndS() + 1.0; t += 0.01) {
    const TrajectoryState s = trajectory.Evaluate(t);
    max_speed = std::max(max_speed, s.v_T_I.norm());
    min_range = std::min(min_range, s.p_T_I.norm());
  }
  const double start_range = trajectory.Evaluate(0.0).p_T_I.norm();
  const double end_range = trajectory.Evaluate(trajectory.MotionEndS()).p_T_I.norm();
  std::printf("range %.2f m -> %.2f m (min %.2f m), peak speed %.4f m/s, motion %.1f s\n",
              start_range, end_range, min_range, max_speed, trajectory.MotionEndS());
  // TRON: about 0.75 m/s at most, reached on the first, longest segment.
  EXPECT_LE(max_speed, 0.75 + 1e-12);
  EXPECT_GT(max_speed, 0.749);
  EXPECT_DOUBLE_EQ(trajectory.MaxSpeed(), 0.75);
  // From a few metres down to under a metre.
  EXPECT_GT(start_range, 3.0);
  EXPECT_LT(end_range, 1.0);
  EXPECT_GT(min_range, 0.5);
  // The motion fills most of a ~110 s run.
  EXPECT_GT(trajectory.MotionEndS(), 80.0);
  EXPECT_LT(trajectory.MotionEndS(), 110.0);
}

TEST(RendezvousTrajectoryTest, BoresightOnTargetWithinJitter) {
  RendezvousTrajectoryParams params = RendezvousTrajectoryParams::TronApproach();
  const RendezvousTrajectory jittery(params);
  params.attitude_jitter.clear();
  const RendezvousTrajectory steady(params);
  const double bound = jittery.JitterBound();
  ASSERT_GT(bound, 0.01);
  ASSERT_LT(bound, 0.05);
  // The visible camera of data/demo/sensors.yaml: boresight (camera z) along +x of I.
  Eigen::Matrix3d R_I_C;
  R_I_C << 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0;
  const SE3d T_I_C(R_I_C, Eigen::Vector3d(0.05, 0.03, 0.0));
  double max_jitter_angle = 0.0;
  for (double t = 0.0; t <= 110.0; t += 0.05) {
    const TrajectoryState s = jittery.Evaluate(t);
    const TrajectoryState s0 = steady.Evaluate(t);
    const Eigen::Vector3d line_of_sight = -s.p_T_I;  // the aim is the target origin
    const double angle = AngleBetween(s.R_T_I * Eigen::Vector3d::UnitX(), line_of_sight);
    ASSERT_LE(angle, bound + 1e-12) << "t=" << t;
    ASSERT_LT(AngleBetween(s0.R_T_I * Eigen::Vector3d::UnitX(), line_of_sight), 1e-12);
    // up_I (z) stays near up_T: the line of sight is never steep in this approach.
    ASSERT_GT((s.R_T_I * Eigen::Vector3d::UnitZ()).z(), 0.9) << "t=" << t;
    max_jitter_angle = std::max(max_jitter_angle, angle);
    // The camera's own boresight misses by the jitter plus the parallax of its offset from I.
    const SE3d T_T_C = SE3d(s.R_T_I, s.p_T_I) * T_I_C;
    const double range = T_T_C.translation().norm();
    const double parallax = std::asin(T_I_C.translation().norm() / range);
    ASSERT_LE(AngleBetween(T_T_C.R() * Eigen::Vector3d::UnitZ(), -T_T_C.translation()),
              bound + parallax)
        << "t=" << t;
  }
  std::printf("boresight off the line of sight by up to %.4f rad (bound %.4f)\n", max_jitter_angle,
              bound);
  // The jitter is really there (this test would notice a pointing that ignores it).
  EXPECT_GT(max_jitter_angle, 0.4 * bound);
}

TEST(RendezvousTrajectoryTest, EpochOriginKeepsPrecision) {
  RendezvousTrajectoryParams params = RendezvousTrajectoryParams::TronApproach();
  params.t0_ns = 1700000000LL * 1000000000LL;
  const RendezvousTrajectory at_epoch(params);
  const RendezvousTrajectory at_zero(RendezvousTrajectoryParams::TronApproach());
  EXPECT_EQ(at_epoch.OriginNs(), params.t0_ns);
  const TrajectoryState a = at_epoch.EvaluateNs(params.t0_ns + 12345678901LL);
  const TrajectoryState b = at_zero.EvaluateNs(12345678901LL);
  EXPECT_EQ((a.p_T_I - b.p_T_I).norm(), 0.0);
  EXPECT_EQ((a.omega_I - b.omega_I).norm(), 0.0);
}

TEST(RendezvousTrajectoryTest, StaticIsAtRest) {
  const RendezvousTrajectory still(RendezvousTrajectoryParams::Static());
  for (double t : {-1.0, 0.0, 10.0, 3600.0}) {
    const TrajectoryState s = still.Evaluate(t);
    EXPECT_EQ(s.v_T_I.norm(), 0.0);
    EXPECT_EQ(s.a_T_I.norm(), 0.0);
    EXPECT_EQ(s.omega_I.norm(), 0.0);
    EXPECT_LT((s.R_T_I - Eigen::Matrix3d::Identity()).norm(), 1e-15);  // looking along +x
  }
}

TEST(RendezvousTrajectoryTest, Validate) {
  EXPECT_EQ(RendezvousTrajectoryParams::TronApproach().Validate(), "");
  RendezvousTrajectoryParams p = RendezvousTrajectoryParams::TronApproach();
  p.waypoints.clear();
  EXPECT_NE(p.Validate().find("no waypoint"), std::string::npos);
  p = RendezvousTrajectoryParams::TronApproach();
  p.waypoints[3].peak_speed = 0.0;
  EXPECT_NE(p.Validate().find("waypoints[3].peak_speed"), std::string::npos);
  p = RendezvousTrajectoryParams::TronApproach();
  p.waypoints[2].hold_s = -1.0;
  EXPECT_NE(p.Validate().find("waypoints[2].hold_s"), std::string::npos);
  p = RendezvousTrajectoryParams::TronApproach();
  p.waypoints[4].p_T_I = -0.5 * p.waypoints[3].p_T_I;  // the segment crosses the target
  EXPECT_NE(p.Validate().find("passes within"), std::string::npos) << p.Validate();
  p = RendezvousTrajectoryParams::TronApproach();
  p.waypoints[1].p_T_I = Eigen::Vector3d(0.0, 0.0, -2.0);  // below the target, looking up
  EXPECT_NE(p.Validate().find("looks along up_T"), std::string::npos) << p.Validate();
  p = RendezvousTrajectoryParams::TronApproach();
  p.up_I = Eigen::Vector3d(2.0, 0.0, 0.0);
  EXPECT_NE(p.Validate().find("parallel"), std::string::npos);
  p = RendezvousTrajectoryParams::TronApproach();
  p.attitude_jitter[0].frequency_hz.x() = -0.1;
  EXPECT_NE(p.Validate().find("attitude_jitter[0]"), std::string::npos);
  p = RendezvousTrajectoryParams::TronApproach();
  p.waypoints[0].p_T_I.y() = std::nan("");
  EXPECT_NE(p.Validate().find("non-finite"), std::string::npos);
}

}  // namespace
}  // namespace dualspec
