// A motion of the IMU frame I in the target frame T with exact kinematics at any instant: the
// interface that IMU and VO synthesis sample. SmoothTrajectory (sums of sinusoids) and
// RendezvousTrajectory (a waypoint approach) implement it.
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace dualspec {

/// Exact kinematics of I at one instant.
struct TrajectoryState {
  double t = 0.0;                                       ///< s since t0_ns
  Eigen::Matrix3d R_T_I = Eigen::Matrix3d::Identity();  ///< Exp(phi)
  Eigen::Vector3d p_T_I = Eigen::Vector3d::Zero();      ///< m
  Eigen::Vector3d v_T_I = Eigen::Vector3d::Zero();      ///< m/s, in T
  Eigen::Vector3d a_T_I = Eigen::Vector3d::Zero();      ///< m/s^2, in T (kinematic, no gravity)
  /// Angular velocity of I relative to T, expressed in I: R_T_I^T dR_T_I/dt = [omega_I]x,
  /// exactly Jr(phi) dphi/dt.
  Eigen::Vector3d omega_I = Eigen::Vector3d::Zero();  ///< rad/s
  Eigen::Vector3d phi = Eigen::Vector3d::Zero();      ///< rotation vector of R_T_I, rad
  Eigen::Vector3d phi_dot = Eigen::Vector3d::Zero();  ///< rad/s
};

class Trajectory {
 public:
  virtual ~Trajectory() = default;

  /// State at t seconds since OriginNs().
  virtual TrajectoryState Evaluate(double t) const = 0;
  /// The absolute time of t = 0 (seconds since it keep epoch timestamps precise).
  virtual int64_t OriginNs() const = 0;

  /// State at an absolute timestamp.
  TrajectoryState EvaluateNs(int64_t t_ns) const { return Evaluate(SecondsSinceOrigin(t_ns)); }
  double SecondsSinceOrigin(int64_t t_ns) const {
    return 1e-9 * static_cast<double>(t_ns - OriginNs());
  }
};

}  // namespace dualspec
