// On-manifold IMU preintegration (Forster et al., "On-Manifold Preintegration for Real-Time
// Visual-Inertial Odometry", TRO 2017) with midpoint (trapezoidal) integration of the samples.
//
// Split as in GTSAM's navigation module: PreintegrationParams (sensor noise, gravity) is shared,
// PreintegratedImu accumulates the samples between two instants i and j, and the residual (IMU
// factor) that compares it with two states is a separate class built on top of it.
//
// The preintegrated quantities are expressed in I_i, the IMU frame at instant i:
//   delta_R = R_Ii_Ij,  delta_v = R_T_Ii^T (v_j - v_i - g dt),
//   delta_p = R_T_Ii^T (p_j - p_i - v_i dt - g dt^2 / 2).
// Error state of the covariance and of the Jacobians, in this order:
//   [delta_phi (rad), delta_v (m/s), delta_p (m)],
// with delta_R_measured = delta_R_true * Exp(delta_phi), delta_v_measured = delta_v_true +
// delta_v and likewise for p. Equations and the noise model: docs/imu.md.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>

#include "estimation/models/imu/imu_types.h"

namespace dualspec {

struct PreintegrationParams {
  ImuNoiseParams noise;
  /// Gravity expressed in the target/world frame T (sensors.yaml gravity_T), m/s^2. Zero in
  /// free fall; there is deliberately no "down" default because T is the observed object's frame.
  Eigen::Vector3d gravity_T = Eigen::Vector3d::Zero();

  /// Empty when valid, else what is wrong.
  std::string Validate() const;
};

/// The preintegrated measurement: motion of I from instant i to j, in I_i (see file comment).
struct PreintegratedDelta {
  Eigen::Matrix3d delta_R = Eigen::Matrix3d::Identity();  ///< R_Ii_Ij
  Eigen::Vector3d delta_v = Eigen::Vector3d::Zero();      ///< m/s, in I_i, gravity removed
  Eigen::Vector3d delta_p = Eigen::Vector3d::Zero();      ///< m, in I_i, gravity removed
};

/// Pose and velocity of I in T.
struct ImuNavState {
  Eigen::Matrix3d R_T_I = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_T_I = Eigen::Vector3d::Zero();  ///< m
  Eigen::Vector3d v_T_I = Eigen::Vector3d::Zero();  ///< m/s, in T
};

/// Linearisation of one midpoint step about the values it computed. Error state order
/// [delta_phi, delta_v, delta_p]; noise of a sample ordered [gyro; accel], added to the
/// measurement:
///   error_{k+1} = A error_k + B n_a + C n_b.
struct MidpointStepJacobians {
  Eigen::Matrix<double, 9, 9> A;
  Eigen::Matrix<double, 9, 6> B;  ///< w.r.t. the noise of the first sample (a) of the interval
  Eigen::Matrix<double, 9, 6> C;  ///< w.r.t. the noise of the second sample (b)
};

/// One midpoint step of dt seconds from `delta`, given the bias-corrected angular rates w_a, w_b
/// (rad/s) and specific forces f_a, f_b (m/s^2) at both ends of the interval, in I:
///   delta_R' = delta_R Exp((w_a + w_b)/2 dt)
///   a_mid    = (delta_R f_a + delta_R' f_b) / 2
///   delta_p' = delta_p + delta_v dt + a_mid dt^2 / 2,   delta_v' = delta_v + a_mid dt.
/// Fills `jacobians` when non-null. Exposed so that tests and the EKF can use the same step.
PreintegratedDelta IntegrateMidpointStep(const PreintegratedDelta& delta,
                                         const Eigen::Vector3d& w_a, const Eigen::Vector3d& w_b,
                                         const Eigen::Vector3d& f_a, const Eigen::Vector3d& f_b,
                                         double dt, MidpointStepJacobians* jacobians = nullptr);

/// Accumulates IMU samples between instants i and j, with the covariance of the result and its
/// first-order Jacobians with respect to the biases it was linearised at.
class PreintegratedImu {
 public:
  using Matrix9d = Eigen::Matrix<double, 9, 9>;
  using Matrix96d = Eigen::Matrix<double, 9, 6>;

  /// `params` must be valid (PreintegrationParams::Validate); b_g, b_a: linearisation biases.
  PreintegratedImu(const PreintegrationParams& params, const Eigen::Vector3d& b_g,
                   const Eigen::Vector3d& b_a);
  PreintegratedImu(const PreintegrationParams& params, const ImuBias& bias);

  /// Integrates the interval [a.t_ns, b.t_ns]. The first interval sets instant i; each later one
  /// must start where the previous one ended (a.t_ns == EndTimeNs()). Returns false and leaves
  /// the accumulator unchanged when b.t_ns <= a.t_ns, on such a gap, or on non-finite values.
  /// When `a` repeats the previous `b` (same time and values) its noise is the same noise, which
  /// the covariance accounts for; a different `a` (e.g. interpolated) counts as a fresh sample.
  bool Integrate(const ImuSample& a, const ImuSample& b);

  /// Streaming form: the first sample only sets instant i; each later one integrates the interval
  /// from the previous sample. Returns false (sample ignored) on a non-increasing timestamp or
  /// non-finite values.
  bool Add(const ImuSample& sample);

  /// Starts over (empty interval) with new linearisation biases.
  void Reset(const Eigen::Vector3d& b_g, const Eigen::Vector3d& b_a);

  // Preintegrated measurement at the linearisation biases.
  const PreintegratedDelta& Delta() const { return delta_; }
  const Eigen::Matrix3d& DeltaR() const { return delta_.delta_R; }
  const Eigen::Vector3d& DeltaV() const { return delta_.delta_v; }
  const Eigen::Vector3d& DeltaP() const { return delta_.delta_p; }
  /// Length of the integrated interval, s (exact: kept in integer nanoseconds).
  double DeltaT() const { return 1e-9 * static_cast<double>(end_t_ns_ - start_t_ns_); }
  int64_t StartTimeNs() const { return start_t_ns_; }
  int64_t EndTimeNs() const { return end_t_ns_; }
  int NumIntervals() const { return num_intervals_; }
  bool Empty() const { return num_intervals_ == 0; }

  /// Covariance of [delta_phi, delta_v, delta_p] (rad, m/s, m) due to the measurement white noise;
  /// symmetric. The bias random walk is not in it (the bias factor carries it).
  const Matrix9d& Covariance() const { return covariance_; }

  /// d[delta_phi, delta_v, delta_p] / d[b_g, b_a] at the linearisation biases (9x6), and its
  /// blocks. delta_R(b_g + d) ~= delta_R Exp(dR_dbg d); delta_v(b + d) ~= delta_v + dv_db d; etc.
  const Matrix96d& BiasJacobian() const { return bias_jacobian_; }
  Eigen::Matrix3d dR_dbg() const { return bias_jacobian_.block<3, 3>(0, 0); }
  Eigen::Matrix3d dv_dbg() const { return bias_jacobian_.block<3, 3>(3, 0); }
  Eigen::Matrix3d dv_dba() const { return bias_jacobian_.block<3, 3>(3, 3); }
  Eigen::Matrix3d dp_dbg() const { return bias_jacobian_.block<3, 3>(6, 0); }
  Eigen::Matrix3d dp_dba() const { return bias_jacobian_.block<3, 3>(6, 3); }

  const ImuBias& LinearizationBias() const { return bias_lin_; }
  const PreintegrationParams& Params() const { return params_; }

  /// The measurement corrected to first order for biases (b_g, b_a) instead of the linearisation
  /// ones, without re-integrating: delta_R Exp(dR_dbg dbg), delta_v + dv_dbg dbg + dv_dba dba, ...
  PreintegratedDelta Corrected(const Eigen::Vector3d& b_g, const Eigen::Vector3d& b_a) const;
  PreintegratedDelta Corrected(const ImuBias& bias) const { return Corrected(bias.b_g, bias.b_a); }

  /// State at j from the state at i (gravity from the params, Delta() at the linearisation biases):
  ///   R_j = R_i dR,  v_j = v_i + g dt + R_i dv,  p_j = p_i + v_i dt + g dt^2/2 + R_i dp.
  ImuNavState Predict(const Eigen::Matrix3d& R_T_I_i, const Eigen::Vector3d& p_T_I_i,
                      const Eigen::Vector3d& v_T_I_i) const;
  ImuNavState Predict(const ImuNavState& state_i) const {
    return Predict(state_i.R_T_I, state_i.p_T_I, state_i.v_T_I);
  }
  /// Same with the measurement Corrected() for `bias`.
  ImuNavState Predict(const ImuNavState& state_i, const ImuBias& bias) const;

 private:
  void IntegrateChecked(const ImuSample& a, const ImuSample& b, bool a_shares_noise);
  ImuNavState PredictWith(const PreintegratedDelta& d, const ImuNavState& state_i) const;

  PreintegrationParams params_;
  ImuBias bias_lin_;
  // Covariance of one sample's noise [gyro; accel] at the nominal rate (diagonal).
  Eigen::Matrix<double, 6, 1> sample_noise_var_;

  PreintegratedDelta delta_;
  Matrix9d covariance_ = Matrix9d::Zero();
  Matrix96d bias_jacobian_ = Matrix96d::Zero();
  // Cov(error, noise of the last sample): that noise enters the next interval again.
  Matrix96d cross_last_sample_ = Matrix96d::Zero();
  double last_half_dt_ = 0.0;  // half the length of the last interval, s

  int64_t start_t_ns_ = 0;
  int64_t end_t_ns_ = 0;
  int num_intervals_ = 0;
  bool have_last_sample_ = false;
  ImuSample last_sample_;
};

}  // namespace dualspec
