// SE(3) rigid transform, templated on the scalar (ceres::Jet safe).
//
// An SE3<T> named T_A_B maps coordinates in frame B to frame A: x_A = T_A_B * x_B
// (docs/conventions.md). Tangent vectors are ordered rotation first: xi = [phi; rho], and
// Exp(xi) = [Exp(phi), Jl(phi) rho; 0, 1].
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <utility>

#include "estimation/models/geometry/so3.h"

namespace dualspec {

template <typename T>
using Vec6 = Eigen::Matrix<T, 6, 1>;
template <typename T>
using Mat4 = Eigen::Matrix<T, 4, 4>;

template <typename T>
class SE3 {
 public:
  using Quaternion = Eigen::Quaternion<T>;

  SE3() : q_(Quaternion::Identity()), p_(Vec3<T>::Zero()) {}
  /// q must be unit (it is normalised here, cheaply, to absorb round-off).
  SE3(const Quaternion& q, const Vec3<T>& p) : q_(q.normalized()), p_(p) {}
  SE3(const Mat3<T>& R, const Vec3<T>& p) : q_(Quaternion(R).normalized()), p_(p) {}

  static SE3 Identity() { return SE3(); }

  /// From a homogeneous 4x4 matrix; the rotation block must already be orthonormal.
  static SE3 FromMatrix(const Mat4<T>& m) {
    return SE3(Mat3<T>(m.template block<3, 3>(0, 0)), Vec3<T>(m.template block<3, 1>(0, 3)));
  }

  Mat4<T> Matrix() const {
    Mat4<T> m = Mat4<T>::Identity();
    m.template block<3, 3>(0, 0) = q_.toRotationMatrix();
    m.template block<3, 1>(0, 3) = p_;
    return m;
  }

  const Quaternion& rotation() const { return q_; }
  Mat3<T> R() const { return q_.toRotationMatrix(); }
  const Vec3<T>& translation() const { return p_; }
  Vec3<T>& translation() { return p_; }

  SE3 inverse() const {
    const Quaternion q_inv = q_.conjugate();
    return SE3(q_inv, -(q_inv * p_));
  }

  /// Composition: T_A_C = T_A_B * T_B_C.
  SE3 operator*(const SE3& other) const { return SE3(q_ * other.q_, q_ * other.p_ + p_); }

  /// Point transform: x_A = T_A_B * x_B.
  Vec3<T> operator*(const Vec3<T>& x) const { return q_ * x + p_; }

  static SE3 Exp(const Vec6<T>& xi) {
    const Vec3<T> phi = xi.template head<3>();
    const Vec3<T> rho = xi.template tail<3>();
    return SE3(ExpQuaternion(phi), LeftJacobianSO3(phi) * rho);
  }

  Vec6<T> Log() const {
    Vec6<T> xi;
    const Vec3<T> phi = LogQuaternion(q_);
    xi.template head<3>() = phi;
    xi.template tail<3>() = LeftJacobianInverseSO3(phi) * p_;
    return xi;
  }

  template <typename NewT>
  SE3<NewT> cast() const {
    return SE3<NewT>(q_.template cast<NewT>(), p_.template cast<NewT>());
  }

 private:
  Quaternion q_;
  Vec3<T> p_;
};

using SE3d = SE3<double>;

/// Rotation angle (rad) and translation distance between two transforms, for test/metrics.
inline std::pair<double, double> PoseDistance(const SE3d& a, const SE3d& b) {
  const SE3d d = a.inverse() * b;
  return {LogQuaternion(d.rotation()).norm(), d.translation().norm()};
}

}  // namespace dualspec
