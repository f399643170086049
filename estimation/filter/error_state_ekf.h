// Error-state EKF with the IMU as control input and VO poses of either camera as measurements
// (docs/ekf.md). Nominal state R_T_I, p_T_I, v_T_I, b_g, b_a; 15-dof error state
// [dtheta, dp, dv, db_g, db_a] with the perturbations of filter_types.h.
//
// Propagation (real-time budget: no 15x15 product per IMU sample): every sample goes into the
// shared PreintegratedImu (midpoint integration, linearised at the current bias estimate), and
// the nominal state at that sample is PreintegratedImu::Predict from the state at the start of
// the interval. The covariance is propagated once per interval, when an update needs it (or the
// interval reaches max_covariance_interval_s), from the preintegrated deltas, their covariance and
// their bias Jacobians, plus the bias random walk. Covariance() in between computes the same
// transition on the fly without changing the filter.
//
// Update: one VO pose T_T_C at the current time, h = T_T_I * T_I_C, noise from sensors.yaml,
// chi-square gate on the NIS (6 dof), Joseph form, the error injected with the reset Jacobian,
// P kept symmetric.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "estimation/filter/filter_types.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/models/imu/preintegration.h"

namespace dualspec::filter {

struct ErrorStateEkfOptions {
  /// VO rows with NIS above the chi-square quantile of this probability (6 dof) are rejected.
  double gate_probability = 0.999;
  bool gating = true;
  /// The covariance is brought forward at least this often (s) even without updates, so that the
  /// bias random walk enters the attitude/velocity/position blocks through the transition.
  double max_covariance_interval_s = 1.0;
  /// An IMU interval longer than gap_factor nominal periods is a gap: it is integrated as one
  /// midpoint step whose noise is that of the whole interval (docs/ekf.md, "IMU gaps").
  double gap_factor = 5.0;

  /// Empty when valid, else what is wrong.
  std::string Validate() const;
};

/// Per-stream update counts of a filter.
struct StreamUpdateCounts {
  int accepted = 0;
  int rejected_gate = 0;
  int rejected_invalid = 0;
};

class ErrorStateEkf : public NavigationFilter {
 public:
  using Cameras = std::array<std::optional<io::CameraSensorConfig>, io::kDatasetCameras>;

  /// `imu` (noise figures, gravity_T) must be valid; `options` too (CHECK).
  ErrorStateEkf(const PreintegrationParams& imu, const Cameras& cameras,
                const ErrorStateEkfOptions& options = ErrorStateEkfOptions());

  std::string Name() const override { return "error_state_ekf"; }
  int ErrorDim() const override { return kFullErrorDim; }

  void Initialize(const NavState& state, const Matrix15d& P) override;
  bool Initialized() const override { return initialized_; }
  bool Propagate(const ImuSample& sample) override;
  std::vector<VoUpdateResult> Update(const std::vector<io::VoMeasurement>& rows) override;
  /// One row (sequential updates of simultaneous rows are equivalent to a stacked one: their
  /// noises are independent).
  VoUpdateResult UpdateOne(const io::VoMeasurement& row);

  /// Zero-velocity pseudo-measurement at the current time: v_T_I = 0 with noise `sigma` (m/s)
  /// per axis (docs/ekf.md, "Static start"). Gated by the chi-square(3) quantile of
  /// gate_probability; Joseph form. True when fused; `nis` (if given) gets its NIS.
  bool UpdateZeroVelocity(double sigma, double* nis = nullptr);

  int64_t TimeNs() const override { return current_.t_ns; }
  NavState State() const override { return current_; }
  Eigen::MatrixXd Covariance() const override { return CurrentCovariance(); }
  Eigen::VectorXd Sigmas() const override;
  /// The covariance at TimeNs() (propagated on the fly, see the file comment).
  Matrix15d CurrentCovariance() const;

  /// Gate threshold on the NIS (infinity when gating is off).
  double GateThreshold() const { return gate_threshold_; }
  const StreamUpdateCounts& Counts(int stream) const { return counts_.at(stream); }
  /// Adds sigma^2 to the diagonal of the 3x3 block at `offset` (kVel, kBa, ...) of the current
  /// covariance: a prior assumption found wrong (docs/ekf.md, "Static start").
  void InflateCovariance(int offset, double sigma);

  /// Zero-velocity updates fused / rejected by their gate.
  int ZeroVelocityAccepted() const { return zero_velocity_accepted_; }
  int ZeroVelocityRejected() const { return zero_velocity_rejected_; }
  /// IMU intervals bridged as gaps (longer than gap_factor nominal periods).
  int GapCount() const { return gap_count_; }

  /// The 15x15 transition and the noise it adds over the accumulated interval of `pim`, which
  /// starts at `state_i` (exposed for tests; docs/ekf.md, "Propagation"). Bias random walk over
  /// the interval is included in `Q`.
  static void IntervalTransition(const PreintegratedImu& pim, const Eigen::Matrix3d& R_T_I_i,
                                 Matrix15d* Phi, Matrix15d* Q);

 private:
  // Brings P_i_ forward to the current time and restarts the preintegration there.
  void CloseInterval();
  // The gap [last_sample_, sample]: one midpoint step carrying the noise of the whole interval.
  void BridgeGap(const ImuSample& sample);
  void RestartPreintegration();
  // Injects an update's error estimate dx into the nominal state, re-expresses the updated
  // covariance P about the new attitude, and restarts the interval there.
  void Inject(const Vector15d& dx, Matrix15d P);

  PreintegrationParams imu_;
  Cameras cameras_;
  ErrorStateEkfOptions options_;
  double gate_threshold_;
  double zero_velocity_gate_threshold_;
  int64_t gap_threshold_ns_;
  int64_t max_interval_ns_;

  bool initialized_ = false;
  bool have_last_sample_ = false;
  ImuSample last_sample_;  // the latest sample integrated (the anchor of the preintegration)
  NavState state_i_;       // nominal state at the start of the preintegrated interval
  Matrix15d P_i_ = Matrix15d::Identity();  // covariance at that instant
  PreintegratedImu pim_;
  NavState current_;  // nominal state at the latest sample

  std::array<StreamUpdateCounts, io::kDatasetCameras> counts_;
  int gap_count_ = 0;
  int zero_velocity_accepted_ = 0;
  int zero_velocity_rejected_ = 0;
};

}  // namespace dualspec::filter
