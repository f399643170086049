// Pinhole camera with radial-tangential (Brown-Conrady) distortion, exactly OpenCV's model with
// distortion coefficients (k1, k2, p1, p2[, k3]); Kalibr's "pinhole" + "radtan". Templated on the
// scalar so that Ceres autodiff can run through it (docs/cameras.md).
#pragma once

#include <glog/logging.h>

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>

#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/camera/camera_math.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec {

/// Parameters [fx, fy, cx, cy, k1, k2, p1, p2, k3] (a 4-coefficient radtan has k3 = 0). With the
/// normalised point (x, y) = (X/Z, Y/Z) and r^2 = x^2 + y^2:
///   x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
///   y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
///   pixel = (fx x_d + cx, fy y_d + cy)
///
/// Valid points: Z > kMinDepth and r^2 < max_valid_radius_squared(), the largest disc around the
/// optical axis on which d(r_d)/dr > 0 and the Jacobian of (x, y) -> (x_d, y_d) is positive
/// definite (capped at kMaxNormalizedRadius). On that disc the distortion is one-to-one, so
/// Unproject has exactly one answer; beyond it the polynomial folds back and a pixel can have
/// several preimages. Project and Unproject return false outside.
template <typename Scalar>
class PinholeRadtan {
 public:
  static constexpr int kNumParams = 9;
  using ParamVector = Eigen::Matrix<Scalar, kNumParams, 1>;

  /// Closer to the camera plane than this (m) a point has no meaningful projection.
  static constexpr double kMinDepth = 1e-9;
  /// Normalised radius beyond which nothing is valid even if the distortion stays monotonic:
  /// 84.3 degrees off the axis, where a pinhole model has long stopped describing a real lens.
  static constexpr double kMaxNormalizedRadius = 10.0;
  /// Unproject stops when the distortion residual (normalised units) is below this times
  /// (1 + |x_d|): about 1e-11 px at fx = 500.
  static constexpr double kUnprojectTolerance = 1e-14;
  static constexpr int kMaxUnprojectIterations = 50;

  /// params: any Eigen vector of 9 Scalars (Matrix, Map of a Ceres parameter block, VectorXd).
  /// Computes the validity limit from the parameter values (about 0.6 us), or finds it in a small
  /// per-thread cache when the same distortion values were seen just before (about 10 ns).
  template <typename Derived>
  explicit PinholeRadtan(const Eigen::MatrixBase<Derived>& params) {
    static_assert(
        Derived::SizeAtCompileTime == kNumParams || Derived::SizeAtCompileTime == Eigen::Dynamic,
        "PinholeRadtan takes 9 parameters [fx, fy, cx, cy, k1, k2, p1, p2, k3]");
    CHECK_EQ(params.size(), kNumParams);
    params_ = params;
    Eigen::Matrix<double, kNumParams, 1> values;
    for (int i = 0; i < kNumParams; ++i) values[i] = camera_internal::ScalarPart(params_[i]);
    max_valid_radius_squared_ =
        MaxValidRadiusSquared(values[4], values[5], values[8], values[6], values[7]);
  }

  /// From kNumParams contiguous values, e.g. a Ceres parameter block in a functor:
  /// `const PinholeRadtan<T> camera(intrinsics);`. Pass an Eigen::Map in braces: in parentheses,
  /// `Model<T> camera(Eigen::Map<...>(intrinsics))` declares a function (most vexing parse).
  explicit PinholeRadtan(const Scalar* params)
      : PinholeRadtan(Eigen::Map<const ParamVector>(params)) {}

  const ParamVector& params() const { return params_; }
  /// Squared normalised radius (X/Z)^2 + (Y/Z)^2 below which points are valid.
  double max_valid_radius_squared() const { return max_valid_radius_squared_; }
  /// Angle from the optical axis below which points in front of the camera are valid (rad).
  double max_valid_angle() const { return std::atan(std::sqrt(max_valid_radius_squared_)); }

  /// Pixel of p_C (camera frame) and, when asked for, the analytic Jacobians. Returns false and
  /// leaves the outputs alone for a point outside the valid region.
  bool Project(const Vec3<Scalar>& p_C, Vec2<Scalar>* pixel,
               Eigen::Matrix<Scalar, 2, 3>* d_pixel_d_point = nullptr,
               Eigen::Matrix<Scalar, 2, kNumParams>* d_pixel_d_params = nullptr) const {
    const Scalar& z = p_C.z();
    if (!(camera_internal::ScalarPart(z) > kMinDepth)) return false;  // also rejects NaN
    const Scalar inv_z = Scalar(1) / z;
    const Vec2<Scalar> normalized(p_C.x() * inv_z, p_C.y() * inv_z);
    const Scalar r2 = normalized.squaredNorm();
    if (!(camera_internal::ScalarPart(r2) < max_valid_radius_squared_)) return false;

    Eigen::Matrix<Scalar, 2, 2> d_distorted_d_normalized;
    const Vec2<Scalar> distorted =
        Distort(normalized, d_pixel_d_point ? &d_distorted_d_normalized : nullptr);
    const Scalar& fx = params_[0];
    const Scalar& fy = params_[1];
    (*pixel) << fx * distorted.x() + params_[2], fy * distorted.y() + params_[3];

    if (d_pixel_d_point) {
      // d(x, y)/dp = [1/Z, 0, -x/Z; 0, 1/Z, -y/Z], scaled row-wise by the focal lengths.
      for (int row = 0; row < 2; ++row) {
        const Scalar f = params_[row];
        const Scalar a = f * d_distorted_d_normalized(row, 0) * inv_z;
        const Scalar b = f * d_distorted_d_normalized(row, 1) * inv_z;
        (*d_pixel_d_point)(row, 0) = a;
        (*d_pixel_d_point)(row, 1) = b;
        (*d_pixel_d_point)(row, 2) = -(a * normalized.x() + b * normalized.y());
      }
    }
    if (d_pixel_d_params) {
      const Scalar& x = normalized.x();
      const Scalar& y = normalized.y();
      const Scalar r4 = r2 * r2;
      const Scalar two_xy = Scalar(2) * x * y;
      d_pixel_d_params->setZero();
      auto& J = *d_pixel_d_params;
      J(0, 0) = distorted.x();
      J(1, 1) = distorted.y();
      J(0, 2) = Scalar(1);
      J(1, 3) = Scalar(1);
      J(0, 4) = fx * x * r2;
      J(1, 4) = fy * y * r2;
      J(0, 5) = fx * x * r4;
      J(1, 5) = fy * y * r4;
      J(0, 6) = fx * two_xy;
      J(1, 6) = fy * (r2 + Scalar(2) * y * y);
      J(0, 7) = fx * (r2 + Scalar(2) * x * x);
      J(1, 7) = fy * two_xy;
      J(0, 8) = fx * x * r4 * r2;
      J(1, 8) = fy * y * r4 * r2;
    }
    return true;
  }

  /// Unit bearing (camera frame, z > 0) of a pixel. Newton's method on the distortion, from the
  /// distorted point, with backtracking that keeps every iterate inside the valid disc and makes
  /// the residual decrease. Returns false when it does not converge to kUnprojectTolerance within
  /// kMaxUnprojectIterations, which is what happens for a pixel outside the image of the valid
  /// region (its preimage, if any, lies beyond the fold).
  bool Unproject(const Vec2<Scalar>& pixel, Vec3<Scalar>* bearing) const {
    using camera_internal::ScalarPart;
    using std::sqrt;
    const Vec2<Scalar> target((pixel.x() - params_[2]) / params_[0],
                              (pixel.y() - params_[3]) / params_[1]);
    const double tolerance = kUnprojectTolerance * (1.0 + ScalarPart(target.norm()));
    Vec2<Scalar> normalized = target;
    const double start_r2 = ScalarPart(normalized.squaredNorm());
    if (!(start_r2 < max_valid_radius_squared_)) {
      if (!std::isfinite(start_r2)) return false;
      normalized *= Scalar(sqrt(0.5 * max_valid_radius_squared_ / start_r2));
    }
    Eigen::Matrix<Scalar, 2, 2> jacobian;
    Vec2<Scalar> residual = Distort(normalized, &jacobian) - target;
    double residual_norm = ScalarPart(residual.norm());
    for (int iteration = 0; iteration < kMaxUnprojectIterations; ++iteration) {
      if (residual_norm <= tolerance) {
        *bearing = Vec3<Scalar>(normalized.x(), normalized.y(), Scalar(1)).normalized();
        return true;
      }
      const Scalar det = jacobian.determinant();
      if (!(ScalarPart(det) > 0.0)) return false;  // cannot happen inside the disc
      Eigen::Matrix<Scalar, 2, 2> inverse;
      inverse << jacobian(1, 1), -jacobian(0, 1), -jacobian(1, 0), jacobian(0, 0);
      const Vec2<Scalar> step = -(inverse * residual) / det;
      bool accepted = false;
      Scalar step_scale(1);
      for (int halving = 0; halving < 40 && !accepted; ++halving, step_scale *= Scalar(0.5)) {
        const Vec2<Scalar> candidate = normalized + step_scale * step;
        if (!(ScalarPart(candidate.squaredNorm()) < max_valid_radius_squared_)) continue;
        Eigen::Matrix<Scalar, 2, 2> candidate_jacobian;
        const Vec2<Scalar> candidate_residual = Distort(candidate, &candidate_jacobian) - target;
        const double candidate_norm = ScalarPart(candidate_residual.norm());
        if (candidate_norm < residual_norm) {
          normalized = candidate;
          jacobian = candidate_jacobian;
          residual = candidate_residual;
          residual_norm = candidate_norm;
          accepted = true;
        }
      }
      if (!accepted) return false;
    }
    return false;
  }

 private:
  /// (x_d, y_d) of the normalised point and its Jacobian (symmetric).
  Vec2<Scalar> Distort(const Vec2<Scalar>& normalized,
                       Eigen::Matrix<Scalar, 2, 2>* jacobian) const {
    const Scalar& k1 = params_[4];
    const Scalar& k2 = params_[5];
    const Scalar& p1 = params_[6];
    const Scalar& p2 = params_[7];
    const Scalar& k3 = params_[8];
    const Scalar& x = normalized.x();
    const Scalar& y = normalized.y();
    const Scalar xx = x * x;
    const Scalar yy = y * y;
    const Scalar xy = x * y;
    const Scalar r2 = xx + yy;
    const Scalar radial = Scalar(1) + r2 * (k1 + r2 * (k2 + r2 * k3));
    const Vec2<Scalar> distorted(x * radial + Scalar(2) * p1 * xy + p2 * (r2 + Scalar(2) * xx),
                                 y * radial + p1 * (r2 + Scalar(2) * yy) + Scalar(2) * p2 * xy);
    if (jacobian) {
      // d(radial)/d(r^2), so that d(radial)/dx = 2 x radial_slope.
      const Scalar radial_slope = k1 + r2 * (Scalar(2) * k2 + Scalar(3) * r2 * k3);
      const Scalar two_slope = Scalar(2) * radial_slope;
      const Scalar off_diagonal = two_slope * xy + Scalar(2) * (p1 * x + p2 * y);
      (*jacobian) << radial + two_slope * xx + Scalar(2) * p1 * y + Scalar(6) * p2 * x,
          off_diagonal, off_diagonal,
          radial + two_slope * yy + Scalar(6) * p1 * y + Scalar(2) * p2 * x;
    }
    return distorted;
  }

  /// The validity limit (see the class comment), cached per thread: a Ceres functor builds the
  /// model from the same intrinsics for every residual.
  static double MaxValidRadiusSquared(double k1, double k2, double k3, double p1, double p2) {
    static thread_local camera_internal::ResultCache<5, double> cache;
    return cache.Get({k1, k2, k3, p1, p2},
                     [&] { return ComputeMaxValidRadiusSquared(k1, k2, k3, p1, p2); });
  }

  /// The radial condition d(r_d)/dr = 1 + 3 k1 s + 5 k2 s^2 + 7 k3 s^3 > 0 (s = r^2) is solved
  /// exactly. With tangential terms, in the basis (u, v) of the radial and the tangential
  /// direction the Jacobian is [f' + 6 r a, 2 r b; 2 r b, radial + 2 r a], where f' = d(r_d)/dr,
  /// (a, b) are the components of (p2, p1) along (u, v) and |(a, b)| = |(p2, p1)| = P. Its
  /// determinant minimised over the direction (a in [-P, P]) is a closed form in r, sampled and
  /// then refined (Illinois false position) for its first zero.
  static double ComputeMaxValidRadiusSquared(double k1, double k2, double k3, double p1,
                                             double p2) {
    const camera_internal::Polynomial<4> radial_derivative = {1.0, 3.0 * k1, 5.0 * k2, 7.0 * k3};
    const double radial_limit = camera_internal::FirstNonPositive(
        radial_derivative, kMaxNormalizedRadius * kMaxNormalizedRadius);
    const double tangential = std::hypot(p1, p2);
    if (tangential == 0.0) return radial_limit;

    const auto min_determinant = [&](double s) {
      const double r = std::sqrt(s);
      const double radial = 1.0 + s * (k1 + s * (k2 + s * k3));
      const double slope = camera_internal::Evaluate(radial_derivative, s);
      const double c = slope + 3.0 * radial;  // det = slope radial - 4 s P^2 + 2 r c a + 16 s a^2
      const double a_vertex = -c / (16.0 * r);
      const double tangential_part =
          std::abs(a_vertex) <= tangential
              ? -c * c / 16.0
              : 16.0 * s * tangential * tangential - 2.0 * r * std::abs(c) * tangential;
      return slope * radial - 4.0 * s * tangential * tangential + tangential_part;
    };
    // Samples uniform in r, 32 per interval between the critical points of the radial
    // derivative: the determinant dips where f' is smallest, i.e. at those points.
    std::array<double, 3> critical{};
    const int num_critical = camera_internal::RootsInInterval(
        camera_internal::Derivative(radial_derivative), 0.0, radial_limit, &critical);
    constexpr int kSamplesPerInterval = 32;
    double lo = 0.0;
    double lo_value = 1.0;  // the determinant at s = 0
    double interval_start = 0.0;
    for (int i = 0; i <= num_critical; ++i) {
      const double r_start = std::sqrt(interval_start);
      const double r_end = std::sqrt(i < num_critical ? critical[i] : radial_limit);
      for (int sample = 1; sample <= kSamplesPerInterval; ++sample) {
        const double r = r_start + (r_end - r_start) * sample / kSamplesPerInterval;
        double hi = r * r;
        double hi_value = min_determinant(hi);
        if (hi_value > 0.0) {
          lo = hi;
          lo_value = hi_value;
          continue;
        }
        // Illinois false position; lo stays on the positive side, so every s < lo is valid.
        int last_moved = 0;
        for (int iteration = 0; iteration < 100 && hi - lo > 1e-15 * hi; ++iteration) {
          double mid = hi - hi_value * (hi - lo) / (hi_value - lo_value);
          if (!(mid > lo && mid < hi)) mid = 0.5 * (lo + hi);
          const double mid_value = min_determinant(mid);
          if (mid_value > 0.0) {
            lo = mid;
            lo_value = mid_value;
            if (last_moved == 1) hi_value *= 0.5;
            last_moved = 1;
          } else {
            hi = mid;
            hi_value = mid_value;
            if (last_moved == -1) lo_value *= 0.5;
            last_moved = -1;
          }
        }
        return lo;
      }
      interval_start = r_end * r_end;
    }
    return radial_limit;
  }

  ParamVector params_;
  double max_valid_radius_squared_ = 0.0;
};

}  // namespace dualspec
