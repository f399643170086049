// Residuals of the post-flight smoothers (docs/smoother.md). Each is a small templated functor
// with a static Create() returning an autodiff cost function, pre-whitened by the square-root
// information (as Ceres' examples/slam/pose_graph_3d), so that at the truth its residual is
// N(0, I).
//
// Parameter blocks (layouts shared by every residual and the smoothers):
//   pose        7 doubles [q_x, q_y, q_z, q_w, p_x, p_y, p_z]: R_T_I as an Eigen quaternion (memory
//               order x, y, z, w) and p_T_I (m). Manifold PoseManifold
//               (estimation/models/geometry/pose_block.h, shared with calib/), tangent
//               [dtheta; dp] with R = R_est Exp(dtheta) (right perturbation, in I) and
//               p = p_est + dp (in T): the filters' error-state convention (docs/ekf.md).
//   speed_bias  9 doubles [v_T_I (m/s, in T), b_g (rad/s), b_a (m/s^2)], Euclidean.
//   extrinsic   7 doubles T_I_C, same layout and manifold as a pose.
//   time_offset 1 double td (s): t_imu = t_camera + td (Kalibr's timeshift_cam_imu), so a VO row
//               stamped t was taken at IMU time t + td.
// The tangent of [pose, speed_bias] is therefore the 15-dof error state of the EKF, in its order.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/autodiff_manifold.h>
#include <ceres/sized_cost_function.h>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <stdexcept>

#include "estimation/models/geometry/eigen_types.h"
#include "estimation/models/geometry/pose_block.h"
#include "estimation/models/geometry/se3.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/models/imu/preintegration.h"

namespace dualspec::smoother {

inline constexpr int kSpeedBiasSize = 9;

/// Square-root information of a covariance: W with W^T W = covariance^-1 (W = L^-1 for
/// covariance = L L^T). Throws std::invalid_argument on a covariance that is not finite, has a
/// non-positive variance, or is indefinite. A (numerically) singular one, where some variable is
/// fixed by the others to within 1e-6 of its own sigma, gets the inverse of its correlation matrix
/// with the eigenvalues floored at 1e-12 instead of a garbage L^-1 (huge or unfinished): a
/// direction that the covariance says is exact is then weighted 1e6 times its sigma, stiff but
/// finite. The smoothers' graph avoids such factors (smoother_graph.h); this is the safety net.
template <int N>
Eigen::Matrix<double, N, N> SqrtInformation(const Eigen::Matrix<double, N, N>& covariance) {
  using Matrix = Eigen::Matrix<double, N, N>;
  using Vector = Eigen::Matrix<double, N, 1>;
  if (!covariance.allFinite() || !(covariance.diagonal().array() > 0.0).all())
    throw std::invalid_argument("a residual's covariance is not finite or not positive");
  const Eigen::LLT<Matrix> llt(covariance);
  if (llt.info() == Eigen::Success) {
    // L_ii / sigma_i: the sigma of variable i given the ones before it, over its own sigma.
    const Vector conditional =
        llt.matrixLLT().diagonal().cwiseQuotient(covariance.diagonal().cwiseSqrt());
    if (conditional.minCoeff() > 1e-6) return llt.matrixL().solve(Matrix::Identity());
  }
  const Vector inv_sigma = covariance.diagonal().cwiseSqrt().cwiseInverse();
  const Matrix correlation = inv_sigma.asDiagonal() * covariance * inv_sigma.asDiagonal();
  const Eigen::SelfAdjointEigenSolver<Matrix> eig(0.5 * (correlation + correlation.transpose()));
  // Singular is rounding below zero; clearly negative is a covariance that is wrong (a
  // correlation beyond 1), not one to weight by.
  if (!(eig.eigenvalues().minCoeff() > -1e-9))
    throw std::invalid_argument("a residual's covariance is not positive semi-definite");
  const Vector inv_sqrt = eig.eigenvalues().cwiseMax(1e-12).cwiseSqrt().cwiseInverse();
  return inv_sqrt.asDiagonal() * eig.eigenvectors().transpose() * inv_sigma.asDiagonal();
}

/// Preintegrated IMU between consecutive states i and j (9 residuals, order [phi, v, p] of the
/// preintegration). The measurement is corrected to first order for the biases of state i
/// through the preintegration's bias Jacobians (PreintegratedImu::Corrected), then
///   r_phi = Log(dR(b)^T R_i^T R_j)
///   r_v   = R_i^T (v_j - v_i - g dt) - dv(b)
///   r_p   = R_i^T (p_j - p_i - v_i dt - g dt^2 / 2) - dp(b)
/// whitened by the preintegration's covariance. Parameters: pose_i, speed_bias_i, pose_j,
/// speed_bias_j (only v_j of the last is used; the bias walk is ImuBiasWalkResidual).
class ImuPreintegrationResidual {
 public:
  explicit ImuPreintegrationResidual(const PreintegratedImu& pim)
      : q_delta_(Eigen::Quaterniond(pim.DeltaR()).normalized()),
        delta_v_(pim.DeltaV()),
        delta_p_(pim.DeltaP()),
        jacobian_(pim.BiasJacobian()),
        bias_lin_g_(pim.LinearizationBias().b_g),
        bias_lin_a_(pim.LinearizationBias().b_a),
        gravity_T_(pim.Params().gravity_T),
        dt_(pim.DeltaT()),
        sqrt_information_(SqrtInformation<9>(pim.Covariance())) {}

  template <typename T>
  bool operator()(const T* pose_i, const T* speed_bias_i, const T* pose_j, const T* speed_bias_j,
                  T* residual) const {
    const Eigen::Quaternion<T> q_i = PoseBlockRotation(pose_i);
    const Eigen::Quaternion<T> q_j = PoseBlockRotation(pose_j);
    const Vec3<T> p_i = PoseBlockTranslation(pose_i);
    const Vec3<T> p_j = PoseBlockTranslation(pose_j);
    const Eigen::Map<const Vec3<T>> v_i(speed_bias_i);
    const Eigen::Map<const Vec3<T>> v_j(speed_bias_j);
    const Eigen::Map<const Vec3<T>> b_g(speed_bias_i + 3);
    const Eigen::Map<const Vec3<T>> b_a(speed_bias_i + 6);
    const Vec3<T> dbg = b_g - bias_lin_g_.cast<T>();
    const Vec3<T> dba = b_a - bias_lin_a_.cast<T>();

    const Eigen::Quaternion<T> q_delta =
        q_delta_.cast<T>() * ExpQuaternion(Vec3<T>(jacobian_.block<3, 3>(0, 0).cast<T>() * dbg));
    const Vec3<T> dv = delta_v_.cast<T>() + jacobian_.block<3, 3>(3, 0).cast<T>() * dbg +
                       jacobian_.block<3, 3>(3, 3).cast<T>() * dba;
    const Vec3<T> dp = delta_p_.cast<T>() + jacobian_.block<3, 3>(6, 0).cast<T>() * dbg +
                       jacobian_.block<3, 3>(6, 3).cast<T>() * dba;

    const T dt(dt_);
    const Vec3<T> g = gravity_T_.cast<T>();
    const Eigen::Quaternion<T> q_i_inv = q_i.conjugate();
    Eigen::Matrix<T, 9, 1> r;
    r.template head<3>() = LogQuaternion(q_delta.conjugate() * (q_i_inv * q_j));
    r.template segment<3>(3) = q_i_inv * Vec3<T>(v_j - v_i - g * dt) - dv;
    r.template tail<3>() = q_i_inv * Vec3<T>(p_j - p_i - v_i * dt - g * (T(0.5) * dt * dt)) - dp;
    Eigen::Map<Eigen::Matrix<T, 9, 1>> out(residual);
    out = sqrt_information_.cast<T>() * r;
    return true;
  }

  static ceres::CostFunction* Create(const PreintegratedImu& pim) {
    return new ceres::AutoDiffCostFunction<ImuPreintegrationResidual, 9, kPoseBlockSize,
                                           kSpeedBiasSize, kPoseBlockSize, kSpeedBiasSize>(
        new ImuPreintegrationResidual(pim));
  }

 private:
  Eigen::Quaterniond q_delta_;
  Eigen::Vector3d delta_v_;
  Eigen::Vector3d delta_p_;
  Eigen::Matrix<double, 9, 6> jacobian_;
  Eigen::Vector3d bias_lin_g_;
  Eigen::Vector3d bias_lin_a_;
  Eigen::Vector3d gravity_T_;
  double dt_;
  Matrix9d sqrt_information_;
};

/// Bias random walk between consecutive states (6 residuals): b_j - b_i ~ N(0, Q_bc dt)
/// (ImuNoiseParams::BiasRandomWalkCovariance). Parameters: speed_bias_i, speed_bias_j.
/// Linear with a constant Jacobian, so it is written analytically.
class ImuBiasWalkResidual : public ceres::SizedCostFunction<6, kSpeedBiasSize, kSpeedBiasSize> {
 public:
  ImuBiasWalkResidual(const ImuNoiseParams& noise, double dt) {
    const Eigen::Matrix<double, 6, 1> var = noise.BiasRandomWalkCovariance(dt).diagonal();
    weight_ = var.cwiseSqrt().cwiseInverse();
  }
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    for (int k = 0; k < 6; ++k)
      residuals[k] = weight_[k] * (parameters[1][3 + k] - parameters[0][3 + k]);
    if (jacobians == nullptr) return true;
    for (int b = 0; b < 2; ++b) {
      if (jacobians[b] == nullptr) continue;
      Eigen::Map<Eigen::Matrix<double, 6, kSpeedBiasSize, Eigen::RowMajor>> J(jacobians[b]);
      J.setZero();
      J.rightCols<6>().diagonal() = (b == 0 ? -1.0 : 1.0) * weight_;
    }
    return true;
  }
  static ceres::CostFunction* Create(const ImuNoiseParams& noise, double dt) {
    return new ImuBiasWalkResidual(noise, dt);
  }

 private:
  Eigen::Matrix<double, 6, 1> weight_;
};

/// A VO pose T_T_C of a camera (6 residuals, rotation first, as the EKF's update):
///   r = [Log(R_T_C_pred^T R_T_C_meas) / sigma_rot;  (p_T_C_meas - p_T_C_pred) / sigma_pos]
/// with the prediction T_T_C_pred = T_T_I(t_node + s) T_I_C, s = (t_row - t_node) + td. The
/// state is brought from its node time to the row's instant to first order in s with the rates
/// at the node: R_T_I Exp((gyro - b_g) s), p_T_I + v s + (R (accel - b_a) + g) s^2 / 2 (gyro and
/// accel: the IMU sample at the node). sigma_pos = base + per_metre * range with the range given
/// at construction (the smoothers take it at the initial estimate, so that an outlier far from
/// the target does not widen its own weight). Parameters: pose, speed_bias, extrinsic T_I_C,
/// time_offset (hold the last two constant when they are not estimated). A robust loss goes on
/// top (the smoothers use Huber at the chi-square gate).
class VoPoseResidual {
 public:
  struct Measurement {
    SE3d T_T_C;                 ///< the VO row
    double row_minus_node_s;    ///< t_row - t_node, s (the row's time on the camera clock)
    Eigen::Vector3d gyro;       ///< IMU sample at the node (rad/s)
    Eigen::Vector3d accel;      ///< (m/s^2)
    Eigen::Vector3d gravity_T;  ///< m/s^2
    double sigma_rotation;      ///< rad
    double sigma_position;      ///< m
  };
  explicit VoPoseResidual(const Measurement& m)
      : q_meas_(m.T_T_C.rotation()),
        p_meas_(m.T_T_C.translation()),
        row_minus_node_s_(m.row_minus_node_s),
        gyro_(m.gyro),
        accel_(m.accel),
        gravity_T_(m.gravity_T),
        inv_sigma_rot_(1.0 / m.sigma_rotation),
        inv_sigma_pos_(1.0 / m.sigma_position) {}

  template <typename T>
  bool operator()(const T* pose, const T* speed_bias, const T* extrinsic, const T* time_offset,
                  T* residual) const {
    const Eigen::Quaternion<T> q_T_I = PoseBlockRotation(pose);
    const Eigen::Map<const Vec3<T>> v(speed_bias);
    const Eigen::Map<const Vec3<T>> b_g(speed_bias + 3);
    const Eigen::Map<const Vec3<T>> b_a(speed_bias + 6);
    const T s = T(row_minus_node_s_) + time_offset[0];
    const Vec3<T> w = gyro_.cast<T>() - b_g;
    const Vec3<T> a = q_T_I * Vec3<T>(accel_.cast<T>() - b_a) + gravity_T_.cast<T>();
    const Eigen::Quaternion<T> q_T_I_s = q_T_I * ExpQuaternion(Vec3<T>(w * s));
    const Vec3<T> p_T_I_s = PoseBlockTranslation(pose) + v * s + a * (T(0.5) * s * s);
    const Eigen::Quaternion<T> q_I_C = PoseBlockRotation(extrinsic);
    const Eigen::Quaternion<T> q_T_C = q_T_I_s * q_I_C;
    const Vec3<T> p_T_C = q_T_I_s * PoseBlockTranslation(extrinsic) + p_T_I_s;
    const Vec3<T> r_rot = LogQuaternion(q_T_C.conjugate() * q_meas_.cast<T>());
    for (int k = 0; k < 3; ++k) {
      residual[k] = r_rot[k] * T(inv_sigma_rot_);
      residual[3 + k] = (T(p_meas_[k]) - p_T_C[k]) * T(inv_sigma_pos_);
    }
    return true;
  }

  static ceres::CostFunction* Create(const Measurement& m) {
    return new ceres::AutoDiffCostFunction<VoPoseResidual, 6, kPoseBlockSize, kSpeedBiasSize,
                                           kPoseBlockSize, 1>(new VoPoseResidual(m));
  }

 private:
  Eigen::Quaterniond q_meas_;
  Eigen::Vector3d p_meas_;
  double row_minus_node_s_;
  Eigen::Vector3d gyro_;
  Eigen::Vector3d accel_;
  Eigen::Vector3d gravity_T_;
  double inv_sigma_rot_;
  double inv_sigma_pos_;
};

/// Gaussian prior on a pose block (a state's pose or an extrinsic), 6 residuals:
///   r = W [Log(R_0^T R); p - p_0],  W^T W = covariance^-1 (covariance of [dtheta; dp]).
class PosePriorResidual {
 public:
  PosePriorResidual(const SE3d& prior, const Matrix6d& covariance)
      : q_0_(prior.rotation()),
        p_0_(prior.translation()),
        sqrt_information_(SqrtInformation<6>(covariance)) {}

  template <typename T>
  bool operator()(const T* pose, T* residual) const {
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = LogQuaternion(q_0_.conjugate().cast<T>() * PoseBlockRotation(pose));
    e.template tail<3>() = PoseBlockTranslation(pose) - p_0_.cast<T>();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> out(residual);
    out = sqrt_information_.cast<T>() * e;
    return true;
  }
  static ceres::CostFunction* Create(const SE3d& prior, const Matrix6d& covariance) {
    return new ceres::AutoDiffCostFunction<PosePriorResidual, 6, kPoseBlockSize>(
        new PosePriorResidual(prior, covariance));
  }

 private:
  Eigen::Quaterniond q_0_;
  Eigen::Vector3d p_0_;
  Matrix6d sqrt_information_;
};

/// Gaussian prior on a whole state [pose, speed_bias], 15 residuals in the error-state order
/// [dtheta, dp, dv, db_g, db_a]: r = W (x - x_0) (rotation through Log as above).
class StatePriorResidual {
 public:
  StatePriorResidual(const SE3d& pose, const Vector9d& speed_bias, const Matrix15d& covariance)
      : q_0_(pose.rotation()),
        p_0_(pose.translation()),
        speed_bias_0_(speed_bias),
        sqrt_information_(SqrtInformation<15>(covariance)) {}

  template <typename T>
  bool operator()(const T* pose, const T* speed_bias, T* residual) const {
    Eigen::Matrix<T, 15, 1> e;
    e.template head<3>() = LogQuaternion(q_0_.conjugate().cast<T>() * PoseBlockRotation(pose));
    e.template segment<3>(3) = PoseBlockTranslation(pose) - p_0_.cast<T>();
    for (int k = 0; k < 9; ++k) e[6 + k] = speed_bias[k] - T(speed_bias_0_[k]);
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(residual);
    out = sqrt_information_.cast<T>() * e;
    return true;
  }
  static ceres::CostFunction* Create(const SE3d& pose, const Vector9d& speed_bias,
                                     const Matrix15d& covariance) {
    return new ceres::AutoDiffCostFunction<StatePriorResidual, 15, kPoseBlockSize, kSpeedBiasSize>(
        new StatePriorResidual(pose, speed_bias, covariance));
  }

 private:
  Eigen::Quaterniond q_0_;
  Eigen::Vector3d p_0_;
  Vector9d speed_bias_0_;
  Matrix15d sqrt_information_;
};

/// The Gaussian prior that marginalising older states leaves on a state [pose, speed_bias]
/// (the window smoother's Schur complement), 15 residuals:
///   r = W (x (-) x_lin) + e,   x (-) x_lin = [Log(R_lin^T R); p - p_lin; sb - sb_lin]
/// with W^T W the marginal information H' and W^T e its gradient g' at the linearisation point,
/// so that |r|^2 / 2 = d^T H' d / 2 + g'^T d + const to second order.
class MarginalPriorResidual {
 public:
  MarginalPriorResidual(const SE3d& pose_lin, const Vector9d& speed_bias_lin,
                        const Matrix15d& sqrt_information, const Vector15d& offset)
      : q_lin_(pose_lin.rotation()),
        p_lin_(pose_lin.translation()),
        speed_bias_lin_(speed_bias_lin),
        sqrt_information_(sqrt_information),
        offset_(offset) {}

  template <typename T>
  bool operator()(const T* pose, const T* speed_bias, T* residual) const {
    Eigen::Matrix<T, 15, 1> d;
    d.template head<3>() = LogQuaternion(q_lin_.conjugate().cast<T>() * PoseBlockRotation(pose));
    d.template segment<3>(3) = PoseBlockTranslation(pose) - p_lin_.cast<T>();
    for (int k = 0; k < 9; ++k) d[6 + k] = speed_bias[k] - T(speed_bias_lin_[k]);
    Eigen::Map<Eigen::Matrix<T, 15, 1>> out(residual);
    out = sqrt_information_.cast<T>() * d + offset_.cast<T>();
    return true;
  }
  static ceres::CostFunction* Create(const SE3d& pose_lin, const Vector9d& speed_bias_lin,
                                     const Matrix15d& sqrt_information, const Vector15d& offset) {
    return new ceres::AutoDiffCostFunction<MarginalPriorResidual, 15, kPoseBlockSize,
                                           kSpeedBiasSize>(
        new MarginalPriorResidual(pose_lin, speed_bias_lin, sqrt_information, offset));
  }

 private:
  Eigen::Quaterniond q_lin_;
  Eigen::Vector3d p_lin_;
  Vector9d speed_bias_lin_;
  Matrix15d sqrt_information_;
  Vector15d offset_;
};

/// Gaussian prior on a scalar (a time offset): r = (x - x_0) / sigma.
class ScalarPriorResidual : public ceres::SizedCostFunction<1, 1> {
 public:
  ScalarPriorResidual(double prior, double sigma) : prior_(prior), inv_sigma_(1.0 / sigma) {}
  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    residuals[0] = (parameters[0][0] - prior_) * inv_sigma_;
    if (jacobians != nullptr && jacobians[0] != nullptr) jacobians[0][0] = inv_sigma_;
    return true;
  }
  static ceres::CostFunction* Create(double prior, double sigma) {
    return new ScalarPriorResidual(prior, sigma);
  }

 private:
  double prior_;
  double inv_sigma_;
};

}  // namespace dualspec::smoother
