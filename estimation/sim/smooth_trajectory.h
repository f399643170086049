// An analytic, infinitely smooth motion of the IMU frame I in the target frame T, with exact
// position, velocity, acceleration, attitude and body angular rate at any instant. Ground truth
// for IMU synthesis (imu_synthesis.h), preintegration tests, the rendezvous simulator and the demo.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "estimation/sim/trajectory.h"

namespace dualspec {

/// Per-axis sinusoid: amplitude .* sin(2 pi frequency_hz .* t + phase_rad).
struct SinusoidTerm {
  Eigen::Vector3d amplitude = Eigen::Vector3d::Zero();
  Eigen::Vector3d frequency_hz = Eigen::Vector3d::Zero();
  Eigen::Vector3d phase_rad = Eigen::Vector3d::Zero();
};

/// A sum of SinusoidTerms and its first two time derivatives at t.
struct SinusoidSum {
  Eigen::Vector3d value = Eigen::Vector3d::Zero();
  Eigen::Vector3d rate = Eigen::Vector3d::Zero();
  Eigen::Vector3d acceleration = Eigen::Vector3d::Zero();
};
SinusoidSum EvaluateSinusoids(const std::vector<SinusoidTerm>& terms, double t);

/// t is in seconds since t0_ns (so that epoch timestamps keep their precision).
///   p_T_I(t) = p0 + v0 t + a0 t^2 / 2 + sum of position_terms            (m)
///   phi(t)   = phi0 + phi_rate t + sum of rotation_terms,  R_T_I = Exp(phi)  (rad)
struct SmoothTrajectoryParams {
  int64_t t0_ns = 0;
  Eigen::Vector3d p0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d v0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d a0 = Eigen::Vector3d::Zero();
  std::vector<SinusoidTerm> position_terms;
  Eigen::Vector3d phi0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d phi_rate = Eigen::Vector3d::Zero();
  std::vector<SinusoidTerm> rotation_terms;

  /// Hand-held-like motion over a metre: up to ~0.84 rad/s and ~1.7 rad/s^2, ~2.6 m/s^2 and
  /// ~9.5 m/s^3, with incommensurate frequencies on every axis so that no axis or coupling is left
  /// unexcited. Midpoint preintegration at 200 Hz drifts ~1e-3 m over 10 s on it (docs/imu.md).
  static SmoothTrajectoryParams Brisk();
  /// The same shape, slower (a careful approach): up to ~0.35 rad/s and ~0.14 rad/s^2,
  /// ~0.13 m/s^2, still turning ~1.1 rad away from its initial attitude within 10 s.
  static SmoothTrajectoryParams Gentle();

  /// Empty when valid, else what is wrong (non-finite values, negative frequencies).
  std::string Validate() const;
};

class SmoothTrajectory : public Trajectory {
 public:
  explicit SmoothTrajectory(SmoothTrajectoryParams params);

  /// State at t seconds since the origin t0_ns.
  TrajectoryState Evaluate(double t) const override;
  int64_t OriginNs() const override { return params_.t0_ns; }

  const SmoothTrajectoryParams& Params() const { return params_; }

 private:
  SmoothTrajectoryParams params_;
};

}  // namespace dualspec
