// Pinhole camera with equidistant (Kannala-Brandt) distortion, exactly OpenCV's cv::fisheye model
// (without skew) and Kalibr's "pinhole" + "equidistant". Templated on the scalar so that Ceres
// autodiff can run through it (docs/cameras.md).
#pragma once

#include <glog/logging.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>

#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/camera/camera_math.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec {

/// Parameters [fx, fy, cx, cy, k1, k2, k3, k4]. With rho = |(X, Y)| and theta = atan2(rho, Z),
/// the angle from the optical axis:
///   theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
///   pixel = (fx theta_d X / rho + cx, fy theta_d Y / rho + cy)
///
/// Valid points: |p_C| > kMinDistance and theta < max_valid_angle(), the first angle at which
/// d(theta_d)/d(theta) reaches 0, or pi. theta_d increases on that range, so every valid pixel
/// has exactly one ray. Points behind the camera plane (Z <= 0) are valid when theta is in
/// range (lenses beyond 180 degrees).
template <typename Scalar>
class PinholeEquidistant {
 public:
  static constexpr int kNumParams = 8;
  using ParamVector = Eigen::Matrix<Scalar, kNumParams, 1>;

  /// Closer to the camera centre than this (m) a point has no direction.
  static constexpr double kMinDistance = 1e-9;
  /// Below this theta^2 the projection uses its Taylor series, so that value and derivatives
  /// stay finite on the optical axis; the dropped terms are O(theta^4) relative, i.e. < 1e-32.
  static constexpr double kSmallAngleSquared = 1e-16;
  /// Unproject stops when |theta_d(theta) - target| is below this times (1 + target).
  static constexpr double kUnprojectTolerance = 1e-14;
  static constexpr int kMaxUnprojectIterations = 100;

  /// params: any Eigen vector of 8 Scalars (Matrix, Map of a Ceres parameter block, VectorXd).
  /// Computes the validity limit from the parameter values (about 0.5 us), or finds it in a small
  /// per-thread cache when the same distortion values were seen just before (a few ns).
  template <typename Derived>
  explicit PinholeEquidistant(const Eigen::MatrixBase<Derived>& params) {
    static_assert(
        Derived::SizeAtCompileTime == kNumParams || Derived::SizeAtCompileTime == Eigen::Dynamic,
        "PinholeEquidistant takes 8 parameters [fx, fy, cx, cy, k1, k2, k3, k4]");
    CHECK_EQ(params.size(), kNumParams);
    params_ = params;
    std::array<double, 4> k;
    for (int i = 0; i < 4; ++i) k[i] = camera_internal::ScalarPart(params_[4 + i]);
    const std::array<double, 2> limits = ValidityLimits(k);
    max_valid_theta_ = limits[0];
    max_valid_theta_d_ = limits[1];
  }

  /// From kNumParams contiguous values, e.g. a Ceres parameter block in a functor:
  /// `const PinholeEquidistant<T> camera(intrinsics);`. Pass an Eigen::Map in braces: in
  /// parentheses, `Model<T> camera(Eigen::Map<...>(intrinsics))` declares a function (most vexing
  /// parse).
  explicit PinholeEquidistant(const Scalar* params)
      : PinholeEquidistant(Eigen::Map<const ParamVector>(params)) {}

  const ParamVector& params() const { return params_; }
  /// Angle from the optical axis below which points are valid (rad), at most pi.
  double max_valid_angle() const { return max_valid_theta_; }
  /// theta_d at max_valid_angle(): the normalised image radius no valid ray reaches.
  double max_valid_distorted_angle() const { return max_valid_theta_d_; }

  /// Pixel of p_C (camera frame) and, when asked for, the analytic Jacobians. Returns false and
  /// leaves the outputs alone for a point outside the valid region.
  bool Project(const Vec3<Scalar>& p_C, Vec2<Scalar>* pixel,
               Eigen::Matrix<Scalar, 2, 3>* d_pixel_d_point = nullptr,
               Eigen::Matrix<Scalar, 2, kNumParams>* d_pixel_d_params = nullptr) const {
    using camera_internal::ScalarPart;
    using std::atan2;
    using std::sqrt;
    const Scalar& x = p_C.x();
    const Scalar& y = p_C.y();
    const Scalar& z = p_C.z();
    const Scalar& k1 = params_[4];
    const Scalar& k2 = params_[5];
    const Scalar& k3 = params_[6];
    const Scalar& k4 = params_[7];
    const Scalar rho2 = x * x + y * y;
    const double rho2_value = ScalarPart(rho2);
    const double z_value = ScalarPart(z);
    if (!(rho2_value + z_value * z_value > kMinDistance * kMinDistance)) return false;

    // pixel = f * scale * (X, Y) + c with scale = theta_d / rho; its gradient and its
    // derivatives by k1..k4 feed the Jacobians.
    const bool jacobians = d_pixel_d_point != nullptr || d_pixel_d_params != nullptr;
    Scalar scale;
    Vec3<Scalar> d_scale_d_point = Vec3<Scalar>::Zero();  // filled only for Jacobians
    Eigen::Matrix<Scalar, 4, 1> d_scale_d_k = Eigen::Matrix<Scalar, 4, 1>::Zero();
    if (z_value > 0.0 && rho2_value < kSmallAngleSquared * z_value * z_value) {
      // theta = t - t^3/3, theta^2 = t^2 with t = rho / Z: scale = (1 + (k1 - 1/3) t^2) / Z.
      const Scalar inv_z = Scalar(1) / z;
      const Scalar t2 = rho2 * inv_z * inv_z;
      const Scalar c = k1 - Scalar(1.0 / 3.0);
      scale = (Scalar(1) + c * t2) * inv_z;
      if (jacobians) {
        const Scalar inv_z3 = inv_z * inv_z * inv_z;
        d_scale_d_point << Scalar(2) * c * x * inv_z3, Scalar(2) * c * y * inv_z3,
            -(Scalar(1) + Scalar(3) * c * t2) * inv_z * inv_z;
        d_scale_d_k << t2 * inv_z, Scalar(0), Scalar(0), Scalar(0);
      }
    } else {
      const Scalar rho = sqrt(rho2);
      const Scalar theta = atan2(rho, z);
      if (!(ScalarPart(theta) < max_valid_theta_)) return false;
      const Scalar theta2 = theta * theta;
      const Scalar theta_d =
          theta * (Scalar(1) + theta2 * (k1 + theta2 * (k2 + theta2 * (k3 + theta2 * k4))));
      const Scalar inv_rho = Scalar(1) / rho;
      scale = theta_d * inv_rho;
      if (jacobians) {
        const Scalar theta_d_slope =
            Scalar(1) + theta2 * (Scalar(3) * k1 +
                                  theta2 * (Scalar(5) * k2 +
                                            theta2 * (Scalar(7) * k3 + Scalar(9) * theta2 * k4)));
        const Scalar inv_range2 = Scalar(1) / (rho2 + z * z);
        // d(scale)/d(rho) / rho; multiplied by X or Y below, so its cancellation near the axis
        // costs no accuracy in the product.
        const Scalar radial = (theta_d_slope * z * inv_range2 - scale) * inv_rho * inv_rho;
        d_scale_d_point << radial * x, radial * y, -theta_d_slope * inv_range2;
        const Scalar theta3 = theta2 * theta;
        d_scale_d_k << theta3, theta3 * theta2, theta3 * theta2 * theta2,
            theta3 * theta2 * theta2 * theta2;
        d_scale_d_k *= inv_rho;
      }
    }

    const Scalar& fx = params_[0];
    const Scalar& fy = params_[1];
    const Scalar mx = scale * x;
    const Scalar my = scale * y;
    (*pixel) << fx * mx + params_[2], fy * my + params_[3];
    if (d_pixel_d_point) {
      d_pixel_d_point->row(0) = fx * x * d_scale_d_point.transpose();
      d_pixel_d_point->row(1) = fy * y * d_scale_d_point.transpose();
      (*d_pixel_d_point)(0, 0) += fx * scale;
      (*d_pixel_d_point)(1, 1) += fy * scale;
    }
    if (d_pixel_d_params) {
      d_pixel_d_params->setZero();
      auto& J = *d_pixel_d_params;
      J(0, 0) = mx;
      J(1, 1) = my;
      J(0, 2) = Scalar(1);
      J(1, 3) = Scalar(1);
      J.template block<1, 4>(0, 4) = fx * x * d_scale_d_k.transpose();
      J.template block<1, 4>(1, 4) = fy * y * d_scale_d_k.transpose();
    }
    return true;
  }

  /// Unit bearing (camera frame) of a pixel. Newton's method on theta_d(theta) = |m|, m the
  /// normalised pixel, kept inside the bracket [0, max_valid_angle()] where theta_d increases
  /// (bisection when a step would leave it). Returns false for |m| >= theta_d(max_valid_angle()),
  /// a pixel no valid ray reaches, or when it does not converge.
  bool Unproject(const Vec2<Scalar>& pixel, Vec3<Scalar>* bearing) const {
    using camera_internal::ScalarPart;
    using std::cos;
    using std::sin;
    const Vec2<Scalar> m((pixel.x() - params_[2]) / params_[0],
                         (pixel.y() - params_[3]) / params_[1]);
    const Scalar target = m.norm();
    const double target_value = ScalarPart(target);
    if (!(target_value < max_valid_theta_d_)) return false;  // also rejects NaN
    if (target_value == 0.0) {
      *bearing = Vec3<Scalar>(Scalar(0), Scalar(0), Scalar(1));
      return true;
    }
    const double tolerance = kUnprojectTolerance * (1.0 + target_value);
    const Scalar& k1 = params_[4];
    const Scalar& k2 = params_[5];
    const Scalar& k3 = params_[6];
    const Scalar& k4 = params_[7];
    double lo = 0.0;
    double hi = max_valid_theta_;
    Scalar theta = Scalar(std::min(target_value, 0.5 * hi));  // theta_d ~ theta near the axis
    for (int iteration = 0; iteration < kMaxUnprojectIterations; ++iteration) {
      const Scalar theta2 = theta * theta;
      const Scalar error =
          theta * (Scalar(1) + theta2 * (k1 + theta2 * (k2 + theta2 * (k3 + theta2 * k4)))) -
          target;
      const double error_value = ScalarPart(error);
      if (std::abs(error_value) <= tolerance) {
        const Scalar sin_over_target = sin(theta) / target;
        *bearing = Vec3<Scalar>(sin_over_target * m.x(), sin_over_target * m.y(), cos(theta));
        return true;
      }
      (error_value > 0.0 ? hi : lo) = ScalarPart(theta);
      const Scalar slope =
          Scalar(1) + theta2 * (Scalar(3) * k1 +
                                theta2 * (Scalar(5) * k2 +
                                          theta2 * (Scalar(7) * k3 + Scalar(9) * theta2 * k4)));
      Scalar next = theta - error / slope;
      if (!(ScalarPart(next) > lo && ScalarPart(next) < hi)) next = Scalar(0.5 * (lo + hi));
      theta = next;
    }
    return false;
  }

 private:
  /// ComputeValidityLimits, cached per thread: a Ceres functor builds the model from the same
  /// intrinsics for every residual.
  static std::array<double, 2> ValidityLimits(const std::array<double, 4>& k) {
    static thread_local camera_internal::ResultCache<4, std::array<double, 2>> cache;
    return cache.Get(k, [&] { return ComputeValidityLimits(k); });
  }

  /// {theta_max, theta_d(theta_max)}: the first root of d(theta_d)/d(theta), a polynomial in
  /// theta^2, in [0, pi], found exactly (no sampling).
  static std::array<double, 2> ComputeValidityLimits(const std::array<double, 4>& k) {
    camera_internal::Polynomial<5> ratio = {1.0, k[0], k[1], k[2], k[3]};  // theta_d / theta
    camera_internal::Polynomial<5> slope = ratio;
    for (int i = 1; i <= 4; ++i) slope[i] = (2 * i + 1) * ratio[i];
    const double theta_max = std::sqrt(camera_internal::FirstNonPositive(slope, kPi * kPi));
    return {theta_max, theta_max * camera_internal::Evaluate(ratio, theta_max * theta_max)};
  }

  ParamVector params_;
  double max_valid_theta_ = 0.0;
  double max_valid_theta_d_ = 0.0;
};

}  // namespace dualspec
