// Residuals and parameterisations of the dual-spectrum checkerboard calibration
// (docs/calibration.md).
//
// Parameter blocks:
//   intrinsics   CameraModel<double>::kNumParams doubles, the shared model's own layout
//                (PinholeRadtan: fx fy cx cy k1 k2 p1 p2 k3; PinholeEquidistant: fx fy cx cy
//                k1..k4)
//   pose         7 doubles [qx qy qz qw px py pz] on PoseManifold, tangent [phi; dp] with
//                R = R_est Exp(phi): the layout and convention of every Ceres problem here
//                (estimation/models/geometry/pose_block.h)
// The board pose of an instant is T_C0_K (K = board frame, docs/conventions.md); the extrinsic is
// T_C1_C0. A corner seen by the reference camera C0 goes K -> C0; one seen by C1 goes
// K -> C0 -> C1.
#pragma once

#include <ceres/autodiff_cost_function.h>
#include <ceres/loss_function.h>
#include <ceres/manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <memory>

#include "calib/dualspec/problem.h"
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/pose_block.h"
#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

/// The whitened reprojection residual of a board corner p_K in a camera at T_C_K:
/// r = (Project(T_C_K * p_K) - observed) * inv_sigma. False where the model has no projection.
/// Shared by every corner residual (dual-spectrum calibration, hand-eye).
template <template <typename> class CameraModel, typename T>
bool WhitenedCornerResidual(const T* intrinsics, const SE3<T>& T_C_K, const Eigen::Vector3d& p_K,
                            const Eigen::Vector2d& observed_px, double inv_sigma, T* residual) {
  Vec2<T> pixel;
  if (!ProjectWithParams<CameraModel>(intrinsics, Vec3<T>(T_C_K * p_K.cast<T>()), &pixel))
    return false;
  residual[0] = (pixel.x() - T(observed_px.x())) * T(inv_sigma);
  residual[1] = (pixel.y() - T(observed_px.y())) * T(inv_sigma);
  return true;
}

/// The robust loss of a corner residual whitened by its sigma; `scale` in whitened units. nullptr
/// (plain least squares) for RobustLoss::kNone.
inline ceres::LossFunction* NewRobustLoss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::kHuber:
      return new ceres::HuberLoss(scale);
    case RobustLoss::kCauchy:
      return new ceres::CauchyLoss(scale);
    case RobustLoss::kNone:
      break;
  }
  return nullptr;
}

/// Reprojection of one board corner, whitened by its 1-sigma:
///   r = (Project(T_C_K * p_K) - observed) / sigma,  T_C_K = T_C0_K or T_C1_C0 * T_C0_K.
/// CameraModel is a shared model template (PinholeRadtan, PinholeEquidistant); the projection runs
/// on ceres::Jet for autodiff. Evaluation fails (returns false) where the model has no valid
/// projection, which makes Ceres reject that step.
template <template <typename> class CameraModel>
class BoardCornerReprojection {
 public:
  static constexpr int kNumIntrinsics = CameraModel<double>::kNumParams;

  BoardCornerReprojection(const Eigen::Vector3d& p_K, const Eigen::Vector2d& observed_px,
                          double sigma_px)
      : p_K_(p_K), observed_px_(observed_px), inv_sigma_(1.0 / sigma_px) {}

  /// Corner seen by the reference camera: blocks (intrinsics, T_C0_K).
  template <typename T>
  bool operator()(const T* intrinsics, const T* pose_C0_K, T* residual) const {
    return Evaluate(intrinsics, PoseFromBlock(pose_C0_K), residual);
  }

  /// Corner seen by camera 1: blocks (intrinsics of C1, T_C0_K, T_C1_C0).
  template <typename T>
  bool operator()(const T* intrinsics, const T* pose_C0_K, const T* pose_C1_C0, T* residual) const {
    return Evaluate(intrinsics, PoseFromBlock(pose_C1_C0) * PoseFromBlock(pose_C0_K), residual);
  }

  /// Cost function for a corner of the reference camera (blocks intrinsics, T_C0_K).
  static ceres::CostFunction* Create(const Eigen::Vector3d& p_K, const Eigen::Vector2d& observed_px,
                                     double sigma_px) {
    return new ceres::AutoDiffCostFunction<BoardCornerReprojection, 2, kNumIntrinsics,
                                           kPoseBlockSize>(
        new BoardCornerReprojection(p_K, observed_px, sigma_px));
  }

  /// Cost function for a corner of camera 1 (blocks intrinsics, T_C0_K, T_C1_C0).
  static ceres::CostFunction* CreateThroughExtrinsic(const Eigen::Vector3d& p_K,
                                                     const Eigen::Vector2d& observed_px,
                                                     double sigma_px) {
    return new ceres::AutoDiffCostFunction<BoardCornerReprojection, 2, kNumIntrinsics,
                                           kPoseBlockSize, kPoseBlockSize>(
        new BoardCornerReprojection(p_K, observed_px, sigma_px));
  }

 private:
  template <typename T>
  bool Evaluate(const T* intrinsics, const SE3<T>& T_C_K, T* residual) const {
    return WhitenedCornerResidual<CameraModel>(intrinsics, T_C_K, p_K_, observed_px_, inv_sigma_,
                                               residual);
  }

  Eigen::Vector3d p_K_;
  Eigen::Vector2d observed_px_;
  double inv_sigma_;
};

/// Manifold of a radtan intrinsics block with k3 (index 8) held at its value, for the
/// 4-coefficient radtan model.
inline ceres::Manifold* NewRadtan4Manifold() {
  return new ceres::SubsetManifold(PinholeRadtan<double>::kNumParams, {8});
}

}  // namespace dualspec::calib
