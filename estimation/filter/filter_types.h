// Types shared by the navigation filters (error_state_ekf.h, thesis_ekf.h) and their runner
// (ekf_runner.h): the nominal state, the VO measurement model, update results and the common
// filter interface. Conventions and equations: docs/ekf.md.
//
// Error state (both filters, this order):  dx = [dtheta, dp, dv, db_g, db_a]
//   R_T_I = R_T_I_est * Exp(dtheta)   dtheta in I, rad (right perturbation, docs/conventions.md)
//   p_T_I = p_T_I_est + dp            m, in T
//   v_T_I = v_T_I_est + dv            m/s, in T
//   b_g   = b_g_est + db_g            rad/s, in I
//   b_a   = b_a_est + db_a            m/s^2, in I
// The thesis filter has the first 9 only (no bias states).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "estimation/io/asl_dataset.h"
#include "estimation/models/geometry/eigen_types.h"
#include "estimation/models/geometry/se3.h"
#include "estimation/models/imu/imu_types.h"

namespace dualspec::filter {

/// Offsets of the error-state blocks.
inline constexpr int kTheta = 0;
inline constexpr int kPos = 3;
inline constexpr int kVel = 6;
inline constexpr int kBg = 9;
inline constexpr int kBa = 12;
inline constexpr int kFullErrorDim = 15;
inline constexpr int kNavErrorDim = 9;  ///< [dtheta, dp, dv]

/// The nominal state at t_ns.
struct NavState {
  int64_t t_ns = 0;
  Eigen::Matrix3d R_T_I = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_T_I = Eigen::Vector3d::Zero();  ///< m
  Eigen::Vector3d v_T_I = Eigen::Vector3d::Zero();  ///< m/s, in T
  ImuBias bias;                                     ///< zero in the thesis filter

  SE3d T_T_I() const { return SE3d(R_T_I, p_T_I); }
};

/// The ground-truth state as a filter state, biases included.
NavState NavStateFromGroundTruth(const io::GroundTruthState& truth);

/// What became of one VO row.
enum class VoStatus {
  kAccepted,         ///< fused
  kRejectedGate,     ///< NIS above the chi-square gate (a gross outlier, or a diverged filter)
  kRejectedLate,     ///< older than the filter time when it arrived (outside the latency window)
  kBeforeInit,       ///< the filter was not initialised yet (and the row could not initialise it)
  kUsedForInit,      ///< the row initialised (or re-initialised) the filter
  kNoImu,  ///< no IMU at its time: after the last sample (the filter cannot reach it), before the
           ///< first, or (smoothers) more than 50 ms from every sample, inside an IMU gap
  kRejectedInvalid,  ///< no camera config for its stream, non-finite values, or S not positive
};

/// Stable lower-case name of a status, as written to updates.csv.
const char* VoStatusName(VoStatus status);

struct VoUpdateResult {
  int64_t t_ns = 0;
  int stream = 0;  ///< 0 = vo0 (visible), 1 = vo1 (thermal)
  VoStatus status = VoStatus::kRejectedInvalid;
  double nis = 0.0;  ///< normalised innovation squared, 6 dof; NaN when not computed
};

/// Noise of one VO pose (docs/formats.md, sensors.yaml): sigma_pos = base + per_metre * range
/// (m, isotropic in T), sigma_rot (rad, isotropic, right perturbation R_meas = R_true Exp(n)).
Vector6d VoNoiseVariance(const io::CameraSensorConfig& camera, double range_m);

/// The VO measurement model h(x) = T_T_I * T_I_C and its linearisation about the nominal state.
/// Residual (rotation first, as SE(3) tangents) as a function of the error state:
///   r(dx) = [Log(R_T_C(dx)^T R_T_C_meas); p_T_C_meas - p_T_C(dx)].
/// At the true state r is exactly the measurement noise n = [n_rot; n_pos], so to first order
///   r(0) = H dx + n,  H = -dr/d[dtheta, dp] at 0
/// (the only states h depends on; the other columns of the full H are zero). The rotation rows
/// include the inverse left Jacobian of the current residual, so H is exact to first order in dx
/// even when r(0) is not small (tests check it against finite differences).
struct VoLinearization {
  Vector6d residual;  ///< r(0)
  Matrix6d H;         ///< columns [dtheta, dp]
  SE3d T_T_C_pred;    ///< h at the nominal state
};
VoLinearization LinearizeVo(const Eigen::Matrix3d& R_T_I, const Eigen::Vector3d& p_T_I,
                            const SE3d& T_I_C, const SE3d& T_T_C_meas);

/// Pose of I from a VO pose: T_T_I = T_T_C * T_I_C^-1, and the covariance of [dtheta, dp] that
/// the measurement noise gives it (lever-arm coupling included).
struct VoPoseOfImu {
  Eigen::Matrix3d R_T_I;
  Eigen::Vector3d p_T_I;
  Matrix6d covariance;  ///< of [dtheta, dp]
};
VoPoseOfImu ImuPoseFromVo(const io::VoMeasurement& measurement,
                          const io::CameraSensorConfig& camera);

/// The interface the runner drives; both filters implement it.
class NavigationFilter {
 public:
  virtual ~NavigationFilter() = default;

  virtual std::string Name() const = 0;
  /// 15 (biases estimated) or 9 (thesis).
  virtual int ErrorDim() const = 0;

  /// Starts at state.t_ns. `P15` is a 15x15 prior in the error-state order above; a 9-state
  /// filter takes its top-left 9x9 block (and ignores the biases of `state`).
  virtual void Initialize(const NavState& state, const Matrix15d& P15) = 0;
  virtual bool Initialized() const = 0;

  /// Advances to sample.t_ns (> TimeNs(); the first sample after Initialize may have t_ns ==
  /// TimeNs()). Intervals longer than a few nominal periods are bridged with the noise of the
  /// whole interval (docs/ekf.md, "IMU gaps"). False (nothing changed) when not initialised,
  /// the time does not advance, or the sample is not finite.
  virtual bool Propagate(const ImuSample& sample) = 0;

  /// Fuses VO rows taken at the filter's current time (all with the same t_ns == TimeNs()).
  /// One result per row, in order.
  virtual std::vector<VoUpdateResult> Update(const std::vector<io::VoMeasurement>& rows) = 0;

  virtual int64_t TimeNs() const = 0;
  /// The current nominal state.
  virtual NavState State() const = 0;
  /// The current covariance, ErrorDim() x ErrorDim(), error-state order above.
  virtual Eigen::MatrixXd Covariance() const = 0;
  /// sqrt of its diagonal.
  virtual Eigen::VectorXd Sigmas() const { return Covariance().diagonal().cwiseSqrt(); }
};

}  // namespace dualspec::filter
