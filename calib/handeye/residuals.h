// Residuals of the hand-eye refinement (docs/handeye.md).
//
// Parameter blocks are 7-double poses [qx qy qz qw px py pz] on PoseManifold
// (estimation/models/geometry/pose_block.h, as every Ceres problem here: right perturbation, so a
// tangent covariance is that of [phi; p]), and the camera's intrinsics in the shared model's
// layout (held constant: they come from the camchain).
//   X      T_H_C0: eye-in-hand T_E_C0, eye-to-hand T_B_C0
//   Z      T_W_K:  eye-in-hand T_B_K,  eye-to-hand T_E_K
//   P_i    T_B_E of pose i: the robot's report is a noisy measurement of it (RobotPosePrior)
//   E      T_C1_C0 for the thermal camera (held or refined)
// The board in camera 0 at pose i:
//   eye-in-hand  T_C0_K = X^-1 * P_i^-1 * Z      (K -> B -> E -> C0)
//   eye-to-hand  T_C0_K = X^-1 * P_i * Z         (K -> E -> B -> C0)
// and in camera 1 T_C1_K = E * T_C0_K.
#pragma once

#include <ceres/autodiff_cost_function.h>

#include <Eigen/Core>

#include "calib/dualspec/residuals.h"
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

/// The board pose in camera 0 from the chain's blocks (see the file comment).
template <typename T>
SE3<T> HandEyeBoardInCamera0(bool eye_in_hand, const T* X, const T* P, const T* Z) {
  const SE3<T> T_H_C0 = PoseFromBlock(X);
  const SE3<T> T_B_E = PoseFromBlock(P);
  const SE3<T> T_W_K = PoseFromBlock(Z);
  return eye_in_hand ? T_H_C0.inverse() * T_B_E.inverse() * T_W_K
                     : T_H_C0.inverse() * T_B_E * T_W_K;
}

/// Reprojection of one board corner through the robot chain, whitened by its 1-sigma:
///   r = (Project(T_C_K * p_K) - observed) / sigma
/// with the shared camera model (ProjectWithParams) on Jets. Blocks (intrinsics, X, P_i, Z) for
/// camera 0, (intrinsics, X, P_i, Z, E) for camera 1.
template <template <typename> class CameraModel>
class HandEyeCornerReprojection {
 public:
  static constexpr int kNumIntrinsics = CameraModel<double>::kNumParams;

  HandEyeCornerReprojection(bool eye_in_hand, const Eigen::Vector3d& p_K,
                            const Eigen::Vector2d& observed_px, double sigma_px)
      : eye_in_hand_(eye_in_hand),
        p_K_(p_K),
        observed_px_(observed_px),
        inv_sigma_(1.0 / sigma_px) {}

  template <typename T>
  bool operator()(const T* intrinsics, const T* X, const T* P, const T* Z, T* residual) const {
    return Evaluate(intrinsics, HandEyeBoardInCamera0(eye_in_hand_, X, P, Z), residual);
  }

  template <typename T>
  bool operator()(const T* intrinsics, const T* X, const T* P, const T* Z, const T* E,
                  T* residual) const {
    return Evaluate(intrinsics, PoseFromBlock(E) * HandEyeBoardInCamera0(eye_in_hand_, X, P, Z),
                    residual);
  }

  /// Camera 0: blocks (intrinsics, X, P_i, Z).
  static ceres::CostFunction* Create(bool eye_in_hand, const Eigen::Vector3d& p_K,
                                     const Eigen::Vector2d& observed_px, double sigma_px) {
    return new ceres::AutoDiffCostFunction<HandEyeCornerReprojection, 2, kNumIntrinsics,
                                           kPoseBlockSize, kPoseBlockSize, kPoseBlockSize>(
        new HandEyeCornerReprojection(eye_in_hand, p_K, observed_px, sigma_px));
  }

  /// Camera 1: blocks (intrinsics of C1, X, P_i, Z, T_C1_C0).
  static ceres::CostFunction* CreateThroughExtrinsic(bool eye_in_hand, const Eigen::Vector3d& p_K,
                                                     const Eigen::Vector2d& observed_px,
                                                     double sigma_px) {
    return new ceres::AutoDiffCostFunction<HandEyeCornerReprojection, 2, kNumIntrinsics,
                                           kPoseBlockSize, kPoseBlockSize, kPoseBlockSize,
                                           kPoseBlockSize>(
        new HandEyeCornerReprojection(eye_in_hand, p_K, observed_px, sigma_px));
  }

 private:
  template <typename T>
  bool Evaluate(const T* intrinsics, const SE3<T>& T_C_K, T* residual) const {
    return WhitenedCornerResidual<CameraModel>(intrinsics, T_C_K, p_K_, observed_px_, inv_sigma_,
                                               residual);
  }

  bool eye_in_hand_;
  Eigen::Vector3d p_K_;
  Eigen::Vector2d observed_px_;
  double inv_sigma_;
};

/// The robot's report of T_B_E as a measurement of the pose block P_i:
///   r = [Log(R_meas^T R) / sigma_rot; (p - p_meas) / sigma_trans]
/// i.e. R = R_meas Exp(n_R), p = p_meas + n_p with isotropic 1-sigmas (rad, m): the square-root
/// information of a diagonal covariance.
class RobotPosePrior {
 public:
  RobotPosePrior(const SE3d& T_B_E_measured, double sigma_rotation_rad, double sigma_translation_m)
      : q_meas_inv_(T_B_E_measured.rotation().conjugate()),
        p_meas_(T_B_E_measured.translation()),
        inv_sigma_rotation_(1.0 / sigma_rotation_rad),
        inv_sigma_translation_(1.0 / sigma_translation_m) {}

  template <typename T>
  bool operator()(const T* P, T* residual) const {
    const SE3<T> T_B_E = PoseFromBlock(P);
    const Vec3<T> phi =
        LogQuaternion(Eigen::Quaternion<T>(q_meas_inv_.cast<T>() * T_B_E.rotation()));
    const Vec3<T> dp = T_B_E.translation() - p_meas_.cast<T>();
    for (int k = 0; k < 3; ++k) {
      residual[k] = phi[k] * T(inv_sigma_rotation_);
      residual[3 + k] = dp[k] * T(inv_sigma_translation_);
    }
    return true;
  }

  static ceres::CostFunction* Create(const SE3d& T_B_E_measured, double sigma_rotation_rad,
                                     double sigma_translation_m) {
    return new ceres::AutoDiffCostFunction<RobotPosePrior, 6, kPoseBlockSize>(
        new RobotPosePrior(T_B_E_measured, sigma_rotation_rad, sigma_translation_m));
  }

 private:
  Eigen::Quaterniond q_meas_inv_;
  Eigen::Vector3d p_meas_;
  double inv_sigma_rotation_;
  double inv_sigma_translation_;
};

}  // namespace dualspec::calib
