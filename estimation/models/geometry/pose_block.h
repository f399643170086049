// A pose as a Ceres parameter block: the one layout and tangent convention of every Ceres problem
// (dual-spectrum calibration, hand-eye, smoothers).
//
//   block    7 doubles [q_x, q_y, q_z, q_w, p_x, p_y, p_z]: the rotation of T_A_B as an Eigen
//            quaternion (memory order x, y, z, w), then its translation.
//   tangent  [dtheta; dp] with R = R_est Exp(dtheta) (right perturbation, in B's axes) and
//            p = p_est + dp (in A): the filters' error-state convention (docs/conventions.md), so
//            a covariance read in the tangent (ceres::Covariance::GetCovarianceBlockInTangentSpace)
//            is already that of [phi; p] and needs no conversion.
#pragma once

#include <ceres/autodiff_manifold.h>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "estimation/models/geometry/se3.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec {

inline constexpr int kPoseBlockSize = 7;
inline constexpr int kPoseTangentSize = 6;

template <typename T>
Eigen::Quaternion<T> PoseBlockRotation(const T* block) {
  return Eigen::Quaternion<T>(block[3], block[0], block[1], block[2]);
}
template <typename T>
Vec3<T> PoseBlockTranslation(const T* block) {
  return Vec3<T>(block[4], block[5], block[6]);
}
/// The block as an SE3 (the block holds a unit quaternion; SE3 renormalises).
template <typename T>
SE3<T> PoseFromBlock(const T* block) {
  return SE3<T>(PoseBlockRotation(block), PoseBlockTranslation(block));
}
inline void PoseToBlock(const SE3d& T_A_B, double* block) {
  const Eigen::Quaterniond& q = T_A_B.rotation();
  block[0] = q.x();
  block[1] = q.y();
  block[2] = q.z();
  block[3] = q.w();
  for (int k = 0; k < 3; ++k) block[4 + k] = T_A_B.translation()[k];
}

/// Plus(x, [dtheta; dp]) = (q Exp(dtheta), p + dp), Minus(y, x) = [Log(q_x^-1 q_y); p_y - p_x].
struct PoseManifoldFunctor {
  template <typename T>
  bool Plus(const T* x, const T* delta, T* x_plus_delta) const {
    const Eigen::Quaternion<T> q =
        PoseBlockRotation(x) * ExpQuaternion(Vec3<T>(delta[0], delta[1], delta[2]));
    x_plus_delta[0] = q.x();
    x_plus_delta[1] = q.y();
    x_plus_delta[2] = q.z();
    x_plus_delta[3] = q.w();
    for (int k = 0; k < 3; ++k) x_plus_delta[4 + k] = x[4 + k] + delta[3 + k];
    return true;
  }
  template <typename T>
  bool Minus(const T* y, const T* x, T* y_minus_x) const {
    const Vec3<T> phi = LogQuaternion(PoseBlockRotation(x).conjugate() * PoseBlockRotation(y));
    for (int k = 0; k < 3; ++k) {
      y_minus_x[k] = phi[k];
      y_minus_x[3 + k] = y[4 + k] - x[4 + k];
    }
    return true;
  }
};
using PoseManifold = ceres::AutoDiffManifold<PoseManifoldFunctor, kPoseBlockSize, kPoseTangentSize>;

/// A new PoseManifold (for Problem::SetManifold, which takes ownership).
inline ceres::Manifold* NewPoseManifold() { return new PoseManifold(); }

}  // namespace dualspec
