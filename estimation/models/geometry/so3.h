// SO(3) helpers: hat/vee, Exp/Log, left/right Jacobians, quaternion conversions.
//
// Every function is templated on the scalar so that ceres::Jet works. Small-angle branches use
// Taylor series so that value and derivative stay finite at zero (a Jet through sqrt(0) is not).
// Conventions (docs/conventions.md): Hamilton quaternions, Eigen::Quaternion in code; the
// tangent vector phi of R = Exp(phi) is the rotation vector (axis * angle).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cmath>

namespace dualspec {

template <typename T>
using Vec3 = Eigen::Matrix<T, 3, 1>;
template <typename T>
using Mat3 = Eigen::Matrix<T, 3, 3>;

namespace so3_internal {
// Below this angle (rad) the closed forms lose precision; Taylor series take over.
constexpr double kSmallAngle = 1e-4;
}  // namespace so3_internal

/// Skew-symmetric matrix: Hat(a) * b == a.cross(b).
template <typename T>
Mat3<T> Hat(const Vec3<T>& v) {
  Mat3<T> m;
  m << T(0), -v.z(), v.y(), v.z(), T(0), -v.x(), -v.y(), v.x(), T(0);
  return m;
}

/// Inverse of Hat for a skew-symmetric matrix (takes the antisymmetric part).
template <typename T>
Vec3<T> Vee(const Mat3<T>& m) {
  return Vec3<T>(m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1)) * T(0.5);
}

/// Quaternion of the rotation vector phi.
template <typename T>
Eigen::Quaternion<T> ExpQuaternion(const Vec3<T>& phi) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta_sq = phi.squaredNorm();
  if (theta_sq < T(so3_internal::kSmallAngle * so3_internal::kSmallAngle)) {
    // sin(t/2)/t = 1/2 - t^2/48; cos(t/2) = 1 - t^2/8.
    const T s = T(0.5) - theta_sq / T(48);
    Eigen::Quaternion<T> q(T(1) - theta_sq / T(8), s * phi.x(), s * phi.y(), s * phi.z());
    return q.normalized();
  }
  const T theta = sqrt(theta_sq);
  const T s = sin(theta / T(2)) / theta;
  return Eigen::Quaternion<T>(cos(theta / T(2)), s * phi.x(), s * phi.y(), s * phi.z());
}

/// Rotation vector of a unit quaternion, angle in [0, pi]. Robust near 0 and pi.
template <typename T>
Vec3<T> LogQuaternion(const Eigen::Quaternion<T>& q_in) {
  using std::atan2;
  using std::sqrt;
  Eigen::Quaternion<T> q = q_in;
  if (q.w() < T(0)) q.coeffs() = -q.coeffs();  // q and -q are the same rotation
  const Vec3<T> v = q.vec();
  const T s_sq = v.squaredNorm();
  if (s_sq < T(so3_internal::kSmallAngle * so3_internal::kSmallAngle / 4)) {
    // 2 atan(s/w)/s = (2/w)(1 - s^2/(3 w^2)) + O(s^4)
    const T w = q.w();
    return v * (T(2) / w * (T(1) - s_sq / (T(3) * w * w)));
  }
  const T s = sqrt(s_sq);
  // atan2 stays accurate near pi, where w -> 0 (acos(w) would not).
  return v * (T(2) * atan2(s, q.w()) / s);
}

/// Rotation matrix of the rotation vector phi (Rodrigues).
template <typename T>
Mat3<T> ExpSO3(const Vec3<T>& phi) {
  return ExpQuaternion(phi).toRotationMatrix();
}

/// Rotation vector of a rotation matrix; goes through the quaternion, which is stable near pi.
template <typename T>
Vec3<T> LogSO3(const Mat3<T>& R) {
  return LogQuaternion(Eigen::Quaternion<T>(R));
}

/// Right Jacobian: Exp(phi + d) ~= Exp(phi) Exp(Jr(phi) d).
template <typename T>
Mat3<T> RightJacobianSO3(const Vec3<T>& phi) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta_sq = phi.squaredNorm();
  const Mat3<T> W = Hat(phi);
  T a, b;  // Jr = I - a W + b W^2
  if (theta_sq < T(so3_internal::kSmallAngle * so3_internal::kSmallAngle)) {
    a = T(0.5) - theta_sq / T(24);
    b = T(1.0 / 6.0) - theta_sq / T(120);
  } else {
    const T theta = sqrt(theta_sq);
    a = (T(1) - cos(theta)) / theta_sq;
    b = (theta - sin(theta)) / (theta_sq * theta);
  }
  return Mat3<T>::Identity() - a * W + b * W * W;
}

/// Inverse of the right Jacobian: Log(Exp(phi) Exp(d)) ~= phi + JrInv(phi) d.
template <typename T>
Mat3<T> RightJacobianInverseSO3(const Vec3<T>& phi) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  const T theta_sq = phi.squaredNorm();
  const Mat3<T> W = Hat(phi);
  T c;  // JrInv = I + W/2 + c W^2
  if (theta_sq < T(so3_internal::kSmallAngle * so3_internal::kSmallAngle)) {
    c = T(1.0 / 12.0) + theta_sq / T(720);
  } else {
    const T theta = sqrt(theta_sq);
    // (1 + cos t) / (2 t sin t) written as cot(t/2) / (2 t): finite at t = pi.
    c = T(1) / theta_sq - cos(theta / T(2)) / (T(2) * theta * sin(theta / T(2)));
  }
  return Mat3<T>::Identity() + T(0.5) * W + c * W * W;
}

/// Left Jacobian: Exp(phi + d) ~= Exp(Jl(phi) d) Exp(phi). Jl(phi) = Jr(-phi).
template <typename T>
Mat3<T> LeftJacobianSO3(const Vec3<T>& phi) {
  return RightJacobianSO3<T>(-phi);
}

/// Inverse of the left Jacobian.
template <typename T>
Mat3<T> LeftJacobianInverseSO3(const Vec3<T>& phi) {
  return RightJacobianInverseSO3<T>(-phi);
}

/// Nearest rotation matrix (SVD projection), for matrices read from files or accumulated.
inline Eigen::Matrix3d ProjectToSO3(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

// The one place where file quaternion orders meet Eigen (which stores x,y,z,w in memory but
// constructs from w,x,y,z). EuRoC CSV rows are w,x,y,z; TUM lines are x,y,z,w.
inline Eigen::Quaterniond QuaternionFromWxyz(double w, double x, double y, double z) {
  return Eigen::Quaterniond(w, x, y, z);
}
inline Eigen::Quaterniond QuaternionFromXyzw(double x, double y, double z, double w) {
  return Eigen::Quaterniond(w, x, y, z);
}
inline Eigen::Vector4d QuaternionToWxyz(const Eigen::Quaterniond& q) {
  return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z());
}
inline Eigen::Vector4d QuaternionToXyzw(const Eigen::Quaterniond& q) {
  return Eigen::Vector4d(q.x(), q.y(), q.z(), q.w());
}

}  // namespace dualspec
