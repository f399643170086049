// Camera models: one typed test over every templated model (basalt-headers style), each run on
// several realistic lenses, plus tests of the runtime Camera and the rig checks.
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/angles.h"

#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

namespace dualspec {
namespace {

struct Lens {
  std::string name;
  std::vector<double> params;  ///< the model's kNumParams values
  int width = 0;
  int height = 0;
  int opencv_coefficients = 4;  ///< distortion coefficients passed to OpenCV
};

// --- Per-model traits: the lenses and an independent reference implementation. -------------

struct RadtanTraits {
  template <typename T>
  using Model = PinholeRadtan<T>;
  /// Widest sample angle: at 70 degrees the strong lenses already reach 1e5 px, and beyond,
  /// double round-off of the pixel (1e7 px) dominates any difference quotient.
  static constexpr double kWidestSampleAngle = 70.0 * kDegToRad;

  static std::vector<Lens> Lenses() {
    return {
        // A mild visible lens, 4 coefficients.
        {"visible_mild_640x480",
         {521.3, 519.8, 322.1, 238.4, -0.08, 0.021, 2e-4, -3e-4, 0.0},
         640,
         480,
         4},
        // The demo's visible camera: k3 < 0 makes the distortion fold at r = 1.86 (62 deg).
        {"visible_demo_640x480",
         {520.0, 518.5, 319.6, 241.3, -0.28, 0.09, 0.0004, -0.0006, -0.012},
         640,
         480,
         5},
        // OpenCV's sample left camera (samples/data/left_intrinsics.yml): strong distortion.
        {"visible_opencv_left_640x480",
         {535.9157, 535.9157, 342.2832, 235.5708, -0.26637, -0.03859, 0.00178, -0.00028, 0.23839},
         640,
         480,
         5},
        // Wide strong barrel lens: image corners 58 degrees off the axis.
        {"wide_strong_1280x960",
         {560.0, 560.0, 639.5, 479.5, -0.32, 0.11, 6e-4, -4e-4, 0.005},
         1280,
         960,
         5},
        // The demo's LWIR camera, 4 coefficients.
        {"thermal_160x120",
         {180.2, 180.9, 79.4, 60.6, -0.21, 0.05, 0.0008, 0.0003, 0.0},
         160,
         120,
         4},
    };
  }

  /// OpenCV's projection (no validity check); z > 0.
  static Eigen::Vector2d OpenCvProject(const Lens& lens, const Eigen::Vector3d& p_C) {
    const std::vector<double>& p = lens.params;
    const cv::Matx33d K(p[0], 0, p[2], 0, p[1], p[3], 0, 0, 1);
    std::vector<double> dist = {p[4], p[5], p[6], p[7]};
    if (lens.opencv_coefficients == 5) dist.push_back(p[8]);
    const std::vector<cv::Point3d> object = {cv::Point3d(p_C.x(), p_C.y(), p_C.z())};
    std::vector<cv::Point2d> image;
    cv::projectPoints(object, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, dist, image);
    return Eigen::Vector2d(image[0].x, image[0].y);
  }

  /// The formula without validity check, for points beyond the fold (z > 0 only).
  static std::optional<Eigen::Vector2d> UncheckedProject(const Lens& lens,
                                                         const Eigen::Vector3d& p_C) {
    if (p_C.z() <= 0.0) return std::nullopt;
    return OpenCvProject(lens, p_C);
  }

  /// Normalised image radius no valid ray reaches, found by brute force (independent of the
  /// model's root finder); these lenses see their whole image, so infinity means "every pixel of
  /// the image must unproject".
  static double ReferenceMaxDistortedRadius(const Lens&) {
    return std::numeric_limits<double>::infinity();
  }
};

struct EquidistantTraits {
  template <typename T>
  using Model = PinholeEquidistant<T>;
  static constexpr double kWidestSampleAngle = kPi;

  static std::vector<Lens> Lenses() {
    return {
        // A normal visible lens described with Kannala-Brandt.
        {"visible_kb_640x480",
         {461.6, 460.3, 318.9, 241.7, -0.012, 0.038, -0.052, 0.021},
         640,
         480},
        // TUM-VI cam0 (published calibration): 195 degree fisheye, valid up to theta = pi.
        {"fisheye_tumvi_512x512",
         {190.978, 190.973, 254.932, 256.897, 0.00348238, 0.000715034, -0.00205323, 0.000202936},
         512,
         512},
        // Strong fisheye whose image circle is inside the sensor: the corners are beyond the
        // validity limit (theta_max = 2.25 rad), so they must fail to unproject.
        {"fisheye_strong_1280x1024",
         {300.0, 300.5, 640.3, 512.2, -0.045, 0.012, -0.004, 0.0003},
         1280,
         1024},
        // LWIR lens.
        {"thermal_kb_160x120", {121.4, 121.0, 79.2, 60.3, -0.03, 0.012, -0.006, 0.001}, 160, 120},
    };
  }

  static Eigen::Vector2d OpenCvProject(const Lens& lens, const Eigen::Vector3d& p_C) {
    const std::vector<double>& p = lens.params;
    const cv::Matx33d K(p[0], 0, p[2], 0, p[1], p[3], 0, 0, 1);
    const cv::Vec4d dist(p[4], p[5], p[6], p[7]);
    const std::vector<cv::Point3d> object = {cv::Point3d(p_C.x(), p_C.y(), p_C.z())};
    std::vector<cv::Point2d> image;
    cv::fisheye::projectPoints(object, image, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), K, dist);
    return Eigen::Vector2d(image[0].x, image[0].y);
  }

  static double DistortedAngle(const Lens& lens, double theta) {
    const std::vector<double>& p = lens.params;
    return theta * (1 + p[4] * std::pow(theta, 2) + p[5] * std::pow(theta, 4) +
                    p[6] * std::pow(theta, 6) + p[7] * std::pow(theta, 8));
  }

  /// The formula without validity check, any theta (OpenCV's covers z > 0 only).
  static std::optional<Eigen::Vector2d> UncheckedProject(const Lens& lens,
                                                         const Eigen::Vector3d& p_C) {
    const double rho = p_C.head<2>().norm();
    if (rho == 0.0) return std::nullopt;
    const double theta_d = DistortedAngle(lens, std::atan2(rho, p_C.z()));
    const std::vector<double>& p = lens.params;
    return Eigen::Vector2d(p[0] * theta_d * p_C.x() / rho + p[2],
                           p[1] * theta_d * p_C.y() / rho + p[3]);
  }

  /// theta_d at the first sample of 10^6 in [0, pi] where theta_d stops increasing.
  static double ReferenceMaxDistortedRadius(const Lens& lens) {
    constexpr int kSamples = 1000000;
    double previous = 0.0;
    for (int i = 1; i <= kSamples; ++i) {
      const double value = DistortedAngle(lens, kPi * i / kSamples);
      if (value <= previous) return previous;
      previous = value;
    }
    return previous;
  }
};

// --- Helpers. --------------------------------------------------------------------------------

template <typename Traits>
using ModelOf = typename Traits::template Model<double>;

template <typename Traits>
ModelOf<Traits> MakeModel(const Lens& lens) {
  using Model = ModelOf<Traits>;
  EXPECT_EQ(lens.params.size(), static_cast<size_t>(Model::kNumParams)) << lens.name;
  return Model(Eigen::Map<const Eigen::Matrix<double, Model::kNumParams, 1>>(lens.params.data()));
}

Eigen::Vector2d PrincipalPoint(const Lens& lens) {
  return Eigen::Vector2d(lens.params[2], lens.params[3]);
}

/// Unit direction at `angle` from the optical axis and `azimuth` around it.
Eigen::Vector3d Direction(double angle, double azimuth) {
  return Eigen::Vector3d(std::sin(angle) * std::cos(azimuth), std::sin(angle) * std::sin(azimuth),
                         std::cos(angle));
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

/// Half points that project into the image (from random pixels), half wider valid points up to
/// 95% of the validity angle and at most Traits::kWidestSampleAngle (and 85 degrees when
/// `front_only`, for OpenCV, which divides by z).
template <typename Traits>
std::vector<Eigen::Vector3d> SamplePoints(const Lens& lens, int count, bool front_only,
                                          std::mt19937* rng) {
  const ModelOf<Traits> model = MakeModel<Traits>(lens);
  std::uniform_real_distribution<double> u(-0.5, lens.width - 0.5);
  std::uniform_real_distribution<double> v(-0.5, lens.height - 0.5);
  std::uniform_real_distribution<double> distance(0.2, 20.0);
  std::uniform_real_distribution<double> azimuth(-kPi, kPi);
  const double max_angle = std::min({0.95 * model.max_valid_angle(), Traits::kWidestSampleAngle,
                                     front_only ? 85.0 * kDegToRad : kPi});
  std::uniform_real_distribution<double> angle(0.0, max_angle);
  std::vector<Eigen::Vector3d> points;
  while (static_cast<int>(points.size()) < count) {
    Eigen::Vector3d bearing;
    if (points.size() % 2 == 0) {
      if (!model.Unproject(Eigen::Vector2d(u(*rng), v(*rng)), &bearing)) continue;
      if (front_only && bearing.z() <= 0.0) continue;
    } else {
      bearing = Direction(angle(*rng), azimuth(*rng));
    }
    points.push_back(distance(*rng) * bearing);
  }
  return points;
}

/// Per-entry comparison: |actual - expected| <= relative * max(1, |expected|).
template <typename MatrixA, typename MatrixB>
::testing::AssertionResult MatricesNear(const MatrixA& actual, const MatrixB& expected,
                                        double relative, double* max_error) {
  for (int r = 0; r < expected.rows(); ++r) {
    for (int c = 0; c < expected.cols(); ++c) {
      const double error = std::abs(actual(r, c) - expected(r, c));
      const double scaled = error / std::max(1.0, std::abs(expected(r, c)));
      *max_error = std::max(*max_error, scaled);
      if (!(scaled <= relative)) {
        return ::testing::AssertionFailure() << "entry (" << r << ", " << c << "): " << actual(r, c)
                                             << " vs " << expected(r, c) << "\nactual:\n"
                                             << actual << "\nexpected:\n"
                                             << expected;
      }
    }
  }
  return ::testing::AssertionSuccess();
}

/// 1e-9 px for pixels within 1e4 px of the origin; beyond (points far outside the image) 1e-13
/// relative, a few hundred ulps, since doubles there are spaced more than 1e-12 px apart.
double PixelTolerance(const Eigen::Vector2d& pixel) { return std::max(1e-9, 1e-13 * pixel.norm()); }

void Report(const std::string& what, double value) {
  std::cout << "[ measured ] " << what << ": " << value << std::endl;
}

template <typename Traits>
class CameraModelTest : public ::testing::Test {};

using ModelTraits = ::testing::Types<RadtanTraits, EquidistantTraits>;

class TraitsName {
 public:
  template <typename T>
  static std::string GetName(int) {
    return std::is_same_v<T, RadtanTraits> ? "PinholeRadtan" : "PinholeEquidistant";
  }
};
TYPED_TEST_SUITE(CameraModelTest, ModelTraits, TraitsName);

// --- Typed tests. ----------------------------------------------------------------------------

// Every pixel of a dense grid over the whole sensor (edges included) unprojects to a unit
// bearing that projects back onto it; a pixel may fail only if no valid ray reaches it.
TYPED_TEST(CameraModelTest, PixelGridRoundTrip) {
  constexpr int kColumns = 97;
  constexpr int kRows = 73;
  double worst_pixel_error = 0.0;
  double worst_norm_error = 0.0;
  for (const Lens& lens : TypeParam::Lenses()) {
    const auto model = MakeModel<TypeParam>(lens);
    const double reference_limit = TypeParam::ReferenceMaxDistortedRadius(lens);
    const auto normalized_radius = [&](const Eigen::Vector2d& pixel) {
      return Eigen::Vector2d((pixel.x() - lens.params[2]) / lens.params[0],
                             (pixel.y() - lens.params[3]) / lens.params[1])
          .norm();
    };
    double corner_radius = 0.0;
    for (const double u : {-0.5, lens.width - 0.5}) {
      for (const double v : {-0.5, lens.height - 0.5}) {
        corner_radius = std::max(corner_radius, normalized_radius(Eigen::Vector2d(u, v)));
      }
    }
    int failures = 0;
    for (int row = 0; row < kRows; ++row) {
      for (int col = 0; col < kColumns; ++col) {
        const Eigen::Vector2d pixel(-0.5 + lens.width * col / (kColumns - 1.0),
                                    -0.5 + lens.height * row / (kRows - 1.0));
        Eigen::Vector3d bearing;
        if (!model.Unproject(pixel, &bearing)) {
          ++failures;
          EXPECT_GE(normalized_radius(pixel), reference_limit * (1 - 1e-6))
              << lens.name << ": pixel " << pixel.transpose() << " is inside the valid region";
          continue;
        }
        EXPECT_LT(normalized_radius(pixel), reference_limit * (1 + 1e-6))
            << lens.name << ": pixel " << pixel.transpose() << " is beyond the valid region";
        worst_norm_error = std::max(worst_norm_error, std::abs(bearing.norm() - 1.0));
        Eigen::Vector2d reprojected;
        ASSERT_TRUE(model.Project(bearing, &reprojected)) << lens.name << " " << pixel.transpose();
        const double error = (reprojected - pixel).norm();
        worst_pixel_error = std::max(worst_pixel_error, error);
        EXPECT_LE(error, 1e-9) << lens.name << " pixel " << pixel.transpose();
      }
    }
    if (corner_radius < reference_limit) {
      EXPECT_EQ(failures, 0) << lens.name;
    } else {
      EXPECT_GT(failures, 0) << lens.name << ": the corners lie beyond the validity limit";
    }
  }
  EXPECT_LE(worst_norm_error, 1e-15);
  Report("pixel grid round trip, max |pixel error| (px)", worst_pixel_error);
  Report("pixel grid round trip, max ||bearing| - 1|", worst_norm_error);
}

// Valid points project and unproject back to their own direction.
TYPED_TEST(CameraModelTest, PointRoundTrip) {
  std::mt19937 rng(7);
  double worst_angle = 0.0;
  for (const Lens& lens : TypeParam::Lenses()) {
    const auto model = MakeModel<TypeParam>(lens);
    for (const Eigen::Vector3d& p : SamplePoints<TypeParam>(lens, 400, false, &rng)) {
      Eigen::Vector2d pixel;
      ASSERT_TRUE(model.Project(p, &pixel)) << lens.name << " " << p.transpose();
      Eigen::Vector3d bearing;
      ASSERT_TRUE(model.Unproject(pixel, &bearing)) << lens.name << " " << p.transpose();
      const double angle = AngleBetween(bearing, p);
      worst_angle = std::max(worst_angle, angle);
      EXPECT_LE(angle, 1e-12) << lens.name << " " << p.transpose();
    }
  }
  Report("point round trip, max angle (rad)", worst_angle);
}

// Analytic Jacobians against central differences. The pixel is linear in each single parameter,
// so parameter differences are exact up to round-off; point steps of 1e-5 |p| leave a truncation
// error near 1e-10 relative.
TYPED_TEST(CameraModelTest, JacobiansMatchCentralDifferences) {
  using Model = ModelOf<TypeParam>;
  constexpr int N = Model::kNumParams;
  std::mt19937 rng(11);
  double worst_point = 0.0;
  double worst_params = 0.0;
  for (const Lens& lens : TypeParam::Lenses()) {
    const Model model = MakeModel<TypeParam>(lens);
    const Eigen::Matrix<double, N, 1> params = model.params();
    for (const Eigen::Vector3d& p : SamplePoints<TypeParam>(lens, 200, false, &rng)) {
      Eigen::Vector2d pixel;
      Eigen::Matrix<double, 2, 3> d_point;
      Eigen::Matrix<double, 2, N> d_params;
      ASSERT_TRUE(model.Project(p, &pixel, &d_point, &d_params));

      Eigen::Matrix<double, 2, 3> numeric_point;
      const double h_point = 1e-5 * p.norm();
      for (int j = 0; j < 3; ++j) {
        Eigen::Vector3d plus = p, minus = p;
        plus[j] += h_point;
        minus[j] -= h_point;
        Eigen::Vector2d pixel_plus, pixel_minus;
        ASSERT_TRUE(model.Project(plus, &pixel_plus) && model.Project(minus, &pixel_minus));
        numeric_point.col(j) = (pixel_plus - pixel_minus) / (2 * h_point);
      }
      EXPECT_TRUE(MatricesNear(d_point, numeric_point, 1e-6, &worst_point))
          << lens.name << " point " << p.transpose();

      Eigen::Matrix<double, 2, N> numeric_params;
      for (int j = 0; j < N; ++j) {
        // Large steps keep round-off small; a smaller one where a perturbed distortion would
        // move its validity limit past the point.
        double h = 1e-3 * std::max(1.0, std::abs(params[j]));
        Eigen::Vector2d pixel_plus, pixel_minus;
        for (;; h *= 0.1) {
          ASSERT_GT(h, 1e-7) << lens.name << " parameter " << j;
          Eigen::Matrix<double, N, 1> plus = params, minus = params;
          plus[j] += h;
          minus[j] -= h;
          if (Model(plus).Project(p, &pixel_plus) && Model(minus).Project(p, &pixel_minus)) break;
        }
        numeric_params.col(j) = (pixel_plus - pixel_minus) / (2 * h);
      }
      EXPECT_TRUE(MatricesNear(d_params, numeric_params, 1e-6, &worst_params))
          << lens.name << " point " << p.transpose();
    }
  }
  Report("d pixel / d point vs central differences, max relative error", worst_point);
  Report("d pixel / d params vs central differences, max relative error", worst_params);
}

// The analytic Jacobians equal what ceres::Jet computes through the same templated code, with
// the model built from a Map over a Jet parameter block as a Ceres functor would.
TYPED_TEST(CameraModelTest, JacobiansMatchCeresJets) {
  using Model = ModelOf<TypeParam>;
  constexpr int N = Model::kNumParams;
  using Jet = ceres::Jet<double, 3 + N>;
  std::mt19937 rng(13);
  double worst = 0.0;
  std::vector<Eigen::Vector3d> extra_points = {Eigen::Vector3d(0, 0, 2),  // on the axis
                                               Eigen::Vector3d(1e-10, -2e-10, 1.5)};
  for (const Lens& lens : TypeParam::Lenses()) {
    const Model model = MakeModel<TypeParam>(lens);
    Jet params_jet[N];
    for (int i = 0; i < N; ++i) params_jet[i] = Jet(lens.params[i], 3 + i);
    const typename TypeParam::template Model<Jet> model_jet{
        Eigen::Map<const Eigen::Matrix<Jet, N, 1>>(params_jet)};
    EXPECT_EQ(model_jet.max_valid_angle(), model.max_valid_angle()) << lens.name;
    const typename TypeParam::template Model<Jet> model_from_pointer(params_jet);
    EXPECT_EQ(model_from_pointer.max_valid_angle(), model.max_valid_angle()) << lens.name;

    std::vector<Eigen::Vector3d> points = SamplePoints<TypeParam>(lens, 200, false, &rng);
    points.insert(points.end(), extra_points.begin(), extra_points.end());
    for (const Eigen::Vector3d& p : points) {
      Eigen::Vector2d pixel;
      Eigen::Matrix<double, 2, 3> d_point;
      Eigen::Matrix<double, 2, N> d_params;
      ASSERT_TRUE(model.Project(p, &pixel, &d_point, &d_params));
      Jet p_jet[3];  // a point parameter block, as Ceres passes it
      for (int i = 0; i < 3; ++i) p_jet[i] = Jet(p[i], i);
      Vec2<Jet> pixel_jet;
      ASSERT_TRUE(ProjectWithParams<TypeParam::template Model>(
          params_jet, Eigen::Map<const Vec3<Jet>>(p_jet), &pixel_jet));
      Eigen::Matrix<double, 2, 3> jet_point;
      Eigen::Matrix<double, 2, N> jet_params;
      for (int r = 0; r < 2; ++r) {
        EXPECT_NEAR(pixel_jet[r].a, pixel[r], 1e-9);
        jet_point.row(r) = pixel_jet[r].v.template head<3>().transpose();
        jet_params.row(r) = pixel_jet[r].v.template tail<N>().transpose();
      }
      ASSERT_TRUE(jet_point.allFinite() && jet_params.allFinite()) << p.transpose();
      EXPECT_TRUE(MatricesNear(d_point, jet_point, 1e-12, &worst)) << lens.name << p.transpose();
      EXPECT_TRUE(MatricesNear(d_params, jet_params, 1e-12, &worst)) << lens.name << p.transpose();
    }
  }
  Report("analytic vs ceres::Jet Jacobians, max relative difference", worst);
}

// On and next to the optical axis the Jacobians stay finite and agree with differences.
TYPED_TEST(CameraModelTest, OpticalAxisIsRegular) {
  using Model = ModelOf<TypeParam>;
  for (const Lens& lens : TypeParam::Lenses()) {
    const Model model = MakeModel<TypeParam>(lens);
    for (const Eigen::Vector3d& p : {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(3e-9, -1e-9, 1),
                                     Eigen::Vector3d(2e-5, 1e-5, 0.5)}) {
      Eigen::Vector2d pixel;
      Eigen::Matrix<double, 2, 3> d_point;
      Eigen::Matrix<double, 2, Model::kNumParams> d_params;
      ASSERT_TRUE(model.Project(p, &pixel, &d_point, &d_params));
      EXPECT_TRUE(d_point.allFinite() && d_params.allFinite());
      Eigen::Matrix<double, 2, 3> numeric;
      for (int j = 0; j < 3; ++j) {
        constexpr double h = 1e-6;
        Eigen::Vector3d plus = p, minus = p;
        plus[j] += h;
        minus[j] -= h;
        Eigen::Vector2d pixel_plus, pixel_minus;
        ASSERT_TRUE(model.Project(plus, &pixel_plus) && model.Project(minus, &pixel_minus));
        numeric.col(j) = (pixel_plus - pixel_minus) / (2 * h);
      }
      double worst = 0.0;
      EXPECT_TRUE(MatricesNear(d_point, numeric, 1e-6, &worst)) << lens.name << p.transpose();
      Eigen::Vector3d bearing;
      ASSERT_TRUE(model.Unproject(pixel, &bearing));
      EXPECT_LE(AngleBetween(bearing, p), 1e-12) << lens.name << p.transpose();
    }
    Eigen::Vector3d bearing;
    ASSERT_TRUE(model.Unproject(PrincipalPoint(lens), &bearing));
    EXPECT_EQ(bearing, Eigen::Vector3d(0, 0, 1));
  }
}

// Project succeeds just inside the validity angle and fails just beyond it, behind the camera,
// at the camera centre and for non-finite input.
TYPED_TEST(CameraModelTest, ProjectRespectsValidityLimit) {
  for (const Lens& lens : TypeParam::Lenses()) {
    const auto model = MakeModel<TypeParam>(lens);
    const double limit = model.max_valid_angle();
    ASSERT_GT(limit, 0.5) << lens.name;
    ASSERT_LE(limit, kPi) << lens.name;
    for (double azimuth = -kPi; azimuth < kPi; azimuth += 0.1) {
      Eigen::Vector2d pixel;
      EXPECT_TRUE(model.Project(3.0 * Direction(limit * (1 - 1e-7), azimuth), &pixel))
          << lens.name << " azimuth " << azimuth;
      if (limit * (1 + 1e-7) < kPi) {
        EXPECT_FALSE(model.Project(3.0 * Direction(limit * (1 + 1e-7), azimuth), &pixel))
            << lens.name << " azimuth " << azimuth;
      }
      // A point anywhere behind the camera is valid only below the limit angle.
      const Eigen::Vector3d behind = Direction(kPi - 0.3, azimuth);
      EXPECT_EQ(model.Project(behind, &pixel), kPi - 0.3 < limit) << lens.name;
    }
    Eigen::Vector2d in_plane_pixel;
    EXPECT_EQ(model.Project(Eigen::Vector3d(0.2, 0.1, 0.0), &in_plane_pixel), kPi / 2 < limit)
        << lens.name;
    Eigen::Vector2d pixel(-1, -1);
    EXPECT_FALSE(model.Project(Eigen::Vector3d(0, 0, -1), &pixel)) << lens.name;
    EXPECT_FALSE(model.Project(Eigen::Vector3d(1e-12, 0, 1e-12), &pixel)) << lens.name;
    EXPECT_FALSE(model.Project(Eigen::Vector3d(0, 0, 0), &pixel)) << lens.name;
    EXPECT_FALSE(model.Project(Eigen::Vector3d(std::nan(""), 0, 1), &pixel)) << lens.name;
    EXPECT_FALSE(model.Project(Eigen::Vector3d(0, 0, std::nan("")), &pixel)) << lens.name;
    EXPECT_EQ(pixel, Eigen::Vector2d(-1, -1)) << "outputs must be left alone on failure";
  }
}

// Pixels no valid ray reaches fail to unproject; pixels of points just inside the limit succeed.
TYPED_TEST(CameraModelTest, UnprojectRespectsValidityLimit) {
  double worst_near_limit = 0.0;
  for (const Lens& lens : TypeParam::Lenses()) {
    const auto model = MakeModel<TypeParam>(lens);
    const double limit = model.max_valid_angle();
    const Eigen::Vector2d centre = PrincipalPoint(lens);
    for (double azimuth = -kPi; azimuth < kPi; azimuth += 0.25) {
      Eigen::Vector2d pixel_at_limit;
      ASSERT_TRUE(model.Project(Direction(limit * (1 - 1e-7), azimuth), &pixel_at_limit));
      Eigen::Vector3d bearing;
      EXPECT_FALSE(model.Unproject(centre + 1.05 * (pixel_at_limit - centre), &bearing))
          << lens.name << " azimuth " << azimuth;
      EXPECT_FALSE(model.Unproject(centre + 1e6 * (pixel_at_limit - centre), &bearing));

      const Eigen::Vector3d near_limit = Direction(limit * (1 - 1e-3), azimuth);
      Eigen::Vector2d pixel;
      ASSERT_TRUE(model.Project(near_limit, &pixel));
      ASSERT_TRUE(model.Unproject(pixel, &bearing)) << lens.name << " azimuth " << azimuth;
      Eigen::Vector2d reprojected;
      ASSERT_TRUE(model.Project(bearing, &reprojected));
      worst_near_limit =
          std::max(worst_near_limit, (reprojected - pixel).norm() / PixelTolerance(pixel));
      EXPECT_LE((reprojected - pixel).norm(), PixelTolerance(pixel))
          << lens.name << " azimuth " << azimuth << " pixel " << pixel.transpose();
    }
    Eigen::Vector3d bearing;
    EXPECT_FALSE(model.Unproject(Eigen::Vector2d(std::nan(""), 10), &bearing));
    EXPECT_FALSE(
        model.Unproject(Eigen::Vector2d(std::numeric_limits<double>::infinity(), 10), &bearing));
  }
  Report("round trip at 0.999 of the validity angle, max error / PixelTolerance", worst_near_limit);
}

// Beyond a fold the polynomial maps points back onto pixels that also have a valid preimage:
// Unproject must return the valid one (or fail), never the folded one.
TYPED_TEST(CameraModelTest, UnprojectNeverReturnsAFoldedPreimage) {
  int folded_pixels_with_a_valid_preimage = 0;
  for (const Lens& lens : TypeParam::Lenses()) {
    const auto model = MakeModel<TypeParam>(lens);
    const double limit = model.max_valid_angle();
    for (double fraction = 1.01; fraction < 1.5 && limit * fraction < kPi; fraction += 0.02) {
      for (double azimuth = -kPi; azimuth < kPi; azimuth += 0.5) {
        const Eigen::Vector3d beyond = Direction(limit * fraction, azimuth);
        const std::optional<Eigen::Vector2d> pixel = TypeParam::UncheckedProject(lens, beyond);
        if (!pixel || !pixel->allFinite()) continue;
        Eigen::Vector3d bearing;
        if (!model.Unproject(*pixel, &bearing)) continue;
        ++folded_pixels_with_a_valid_preimage;
        EXPECT_LT(AngleBetween(bearing, Eigen::Vector3d::UnitZ()), limit) << lens.name;
        EXPECT_GT(AngleBetween(bearing, beyond), 1e-3) << lens.name;
        Eigen::Vector2d reprojected;
        ASSERT_TRUE(model.Project(bearing, &reprojected));
        EXPECT_LE((reprojected - *pixel).norm(), PixelTolerance(*pixel)) << lens.name;
      }
    }
  }
  EXPECT_GT(folded_pixels_with_a_valid_preimage, 0) << "no lens exercises a fold";
}

// Values equal OpenCV's (cv::projectPoints with 4 or 5 coefficients, cv::fisheye::projectPoints)
// inside the valid region.
TYPED_TEST(CameraModelTest, MatchesOpenCv) {
  std::mt19937 rng(17);
  double worst = 0.0;
  double worst_scaled = 0.0;
  for (const Lens& lens : TypeParam::Lenses()) {
    const auto model = MakeModel<TypeParam>(lens);
    for (const Eigen::Vector3d& p : SamplePoints<TypeParam>(lens, 500, true, &rng)) {
      Eigen::Vector2d pixel;
      ASSERT_TRUE(model.Project(p, &pixel));
      const double error = (pixel - TypeParam::OpenCvProject(lens, p)).norm();
      if (pixel.norm() < 1e4) worst = std::max(worst, error);
      worst_scaled = std::max(worst_scaled, error / PixelTolerance(pixel));
      EXPECT_LE(error, PixelTolerance(pixel)) << lens.name << " " << p.transpose();
    }
  }
  Report("difference to OpenCV for pixels within 1e4 px, max (px)", worst);
  Report("difference to OpenCV, max error / PixelTolerance", worst_scaled);
}

// --- Validity limits against closed forms and brute force. -----------------------------------

TEST(CameraInternalTest, FirstNonPositiveFindsNarrowDips) {
  using camera_internal::FirstNonPositive;
  // (x - 1)^2 - 1e-8 dips below zero only on [1 - 1e-4, 1 + 1e-4].
  EXPECT_NEAR(FirstNonPositive<3>({1.0 - 1e-8, -2.0, 1.0}, 10.0), 1.0 - 1e-4, 1e-12);
  EXPECT_EQ(FirstNonPositive<3>({1.0 + 1e-8, -2.0, 1.0}, 10.0), 10.0);
  EXPECT_NEAR(FirstNonPositive<3>({1.0, -2.0, 1.0}, 10.0), 1.0, 1e-7);  // touches zero
  // (x - 2)(x - 3)(x - 5) / -30 = 1 at 0, first zero at 2.
  EXPECT_NEAR(FirstNonPositive<4>({1.0, -31.0 / 30, 10.0 / 30, -1.0 / 30}, 10.0), 2.0, 1e-14);
  EXPECT_EQ(FirstNonPositive<1>({1.0}, 4.0), 4.0);
}

TEST(PinholeRadtanTest, ValidityLimitMatchesClosedForms) {
  using Params = Eigen::Matrix<double, 9, 1>;
  Params params;
  params << 500, 500, 320, 240, -0.5, 0, 0, 0, 0;  // 1 + 3 k1 s = 0
  EXPECT_NEAR(PinholeRadtan<double>(params).max_valid_radius_squared(), 2.0 / 3.0, 1e-15);
  params << 500, 500, 320, 240, -0.6, 0.05, 0, 0, 0;  // 1 - 1.8 s + 0.25 s^2 = 0
  EXPECT_NEAR(PinholeRadtan<double>(params).max_valid_radius_squared(),
              (1.8 - std::sqrt(1.8 * 1.8 - 1.0)) / 0.5, 1e-14);
  params << 500, 500, 320, 240, 0, 0, 0, 0, 0;  // no distortion: only the cap
  EXPECT_EQ(PinholeRadtan<double>(params).max_valid_radius_squared(), 100.0);
}

// With tangential terms the limit is where the 2x2 distortion Jacobian first becomes singular in
// some direction: checked by brute force with OpenCV's formula and central differences.
TEST(PinholeRadtanTest, ValidityLimitIsWhereTheDistortionJacobianDegenerates) {
  for (const Eigen::Matrix<double, 5, 1>& k :
       {(Eigen::Matrix<double, 5, 1>() << -0.28, 0.09, 0.0004, -0.0006, -0.012).finished(),
        (Eigen::Matrix<double, 5, 1>() << -0.4, 0.05, 0.02, 0.03, 0.0).finished(),
        (Eigen::Matrix<double, 5, 1>() << 0.0, 0.0, 0.05, -0.04, 0.0)
            .finished(),  // tangential only
        (Eigen::Matrix<double, 5, 1>() << 0.1, 0.0, 0.05, -0.04, 0.0).finished()}) {  // no fold
    Eigen::Matrix<double, 9, 1> params;
    params << 1, 1, 0, 0, k[0], k[1], k[2], k[3], k[4];
    const double r_max = std::sqrt(PinholeRadtan<double>(params).max_valid_radius_squared());
    const Lens lens{"unit", {1, 1, 0, 0, k[0], k[1], k[2], k[3], k[4]}, 1, 1, 5};
    const auto min_determinant = [&](double r) {
      double min_det = std::numeric_limits<double>::infinity();
      for (int i = 0; i < 3600; ++i) {
        const double phi = 2 * kPi * i / 3600;
        const Eigen::Vector2d x(r * std::cos(phi), r * std::sin(phi));
        constexpr double h = 1e-6;
        Eigen::Matrix2d J;
        for (int j = 0; j < 2; ++j) {
          Eigen::Vector3d plus(x.x(), x.y(), 1), minus = plus;
          plus[j] += h;
          minus[j] -= h;
          J.col(j) =
              (RadtanTraits::OpenCvProject(lens, plus) - RadtanTraits::OpenCvProject(lens, minus)) /
              (2 * h);
        }
        min_det = std::min(min_det, J.determinant());
      }
      return min_det;
    };
    for (const double fraction : {0.25, 0.5, 0.75, 0.9, 0.999}) {
      EXPECT_GT(min_determinant(fraction * r_max), 0.0) << k.transpose() << " at " << fraction;
    }
    if (k[0] == 0.1) {
      EXPECT_EQ(r_max, PinholeRadtan<double>::kMaxNormalizedRadius);  // det > 0 up to the cap
    } else {
      EXPECT_LT(r_max, 3.0) << k.transpose();
      EXPECT_LT(min_determinant(r_max * 1.001), 0.0) << k.transpose();
    }
  }
}

// The per-thread cache of validity limits returns each parameter set's own limit, also when
// more sets than cache entries alternate: compared with limits computed each in a new thread
// (whose cache starts empty).
TYPED_TEST(CameraModelTest, ValidityLimitCacheKeepsParameterSetsApart) {
  using Model = ModelOf<TypeParam>;
  // Each lens followed by a variant with the same k1 and the other coefficients scaled, so that
  // a cache comparing only part of its key would hand out the previous lens's limit.
  std::vector<Lens> lenses;
  for (const Lens& lens : TypeParam::Lenses()) {
    lenses.push_back(lens);
    Lens variant = lens;
    for (size_t i = 5; i < variant.params.size(); ++i) variant.params[i] *= 1.5;
    lenses.push_back(variant);
  }
  std::vector<double> fresh_limits(lenses.size());
  for (size_t i = 0; i < lenses.size(); ++i) {  // one new thread, hence an empty cache, each
    std::thread([&] {
      fresh_limits[i] = MakeModel<TypeParam>(lenses[i]).max_valid_angle();
    }).join();
  }
  for (int round = 0; round < 3; ++round) {
    for (size_t i = 0; i < lenses.size(); ++i) {
      const Model model = MakeModel<TypeParam>(lenses[i]);
      EXPECT_EQ(model.max_valid_angle(), fresh_limits[i]) << lenses[i].name;
    }
  }
}

TEST(PinholeEquidistantTest, ValidityLimitMatchesClosedForms) {
  Eigen::Matrix<double, 8, 1> params;
  params << 300, 300, 320, 240, -0.1, 0, 0, 0;  // 1 - 0.3 theta^2 = 0
  EXPECT_NEAR(PinholeEquidistant<double>(params).max_valid_angle(), std::sqrt(1 / 0.3), 1e-14);
  params << 300, 300, 320, 240, 0, 0, 0, 0;
  EXPECT_NEAR(PinholeEquidistant<double>(params).max_valid_angle(), kPi, 1e-15);
  EXPECT_NEAR(PinholeEquidistant<double>(params).max_valid_distorted_angle(), kPi, 1e-15);
}

// --- Runtime Camera and rig. ------------------------------------------------------------------

CameraIntrinsics DemoVisible() {
  CameraIntrinsics intrinsics;
  intrinsics.model = CameraModelType::kPinholeRadtan;
  intrinsics.params.resize(9);
  intrinsics.params << 520.0, 518.5, 319.6, 241.3, -0.28, 0.09, 0.0004, -0.0006, -0.012;
  intrinsics.width = 640;
  intrinsics.height = 480;
  return intrinsics;
}

CameraIntrinsics DemoThermal() {
  CameraIntrinsics intrinsics;
  intrinsics.model = CameraModelType::kPinholeRadtan;
  intrinsics.params.resize(8);
  intrinsics.params << 180.2, 180.9, 79.4, 60.6, -0.21, 0.05, 0.0008, 0.0003;
  intrinsics.width = 160;
  intrinsics.height = 120;
  return intrinsics;
}

CameraIntrinsics Fisheye() {
  CameraIntrinsics intrinsics;
  intrinsics.model = CameraModelType::kPinholeEquidistant;
  intrinsics.params.resize(8);
  intrinsics.params << 190.978, 190.973, 254.932, 256.897, 0.00348238, 0.000715034, -0.00205323,
      0.000202936;
  intrinsics.width = 512;
  intrinsics.height = 512;
  return intrinsics;
}

TEST(CameraTest, CreateRejectsBadIntrinsicsWithAMessage) {
  struct BadCase {
    std::string what;
    CameraIntrinsics intrinsics;
    std::string expected_message;
  };
  std::vector<BadCase> cases;
  const auto with = [](CameraIntrinsics intrinsics, auto change) {
    change(&intrinsics);
    return intrinsics;
  };
  cases.push_back(
      {"7 radtan parameters",
       with(DemoVisible(), [](CameraIntrinsics* c) { c->params.conservativeResize(7); }),
       "8 or 9 parameters"});
  cases.push_back({"10 radtan parameters",
                   with(DemoVisible(),
                        [](CameraIntrinsics* c) {
                          c->params.conservativeResize(10);
                          c->params[9] = 0.0;
                        }),
                   "got 10"});
  cases.push_back({"no parameters",
                   with(DemoVisible(), [](CameraIntrinsics* c) { c->params.resize(0); }), "got 0"});
  cases.push_back({"9 equidistant parameters",
                   with(Fisheye(),
                        [](CameraIntrinsics* c) {
                          c->params.conservativeResize(9);
                          c->params[8] = 0.0;
                        }),
                   "needs 8 parameters"});
  cases.push_back({"NaN k2",
                   with(DemoVisible(), [](CameraIntrinsics* c) { c->params[5] = std::nan(""); }),
                   "parameter 5 is not finite"});
  cases.push_back(
      {"infinite cx",
       with(Fisheye(),
            [](CameraIntrinsics* c) { c->params[2] = std::numeric_limits<double>::infinity(); }),
       "parameter 2 is not finite"});
  cases.push_back({"zero fx", with(DemoVisible(), [](CameraIntrinsics* c) { c->params[0] = 0; }),
                   "focal lengths must be positive"});
  cases.push_back({"negative fy", with(Fisheye(), [](CameraIntrinsics* c) { c->params[1] = -5; }),
                   "focal lengths must be positive"});
  cases.push_back({"zero width", with(DemoVisible(), [](CameraIntrinsics* c) { c->width = 0; }),
                   "resolution must be positive"});
  cases.push_back({"negative height",
                   with(DemoThermal(), [](CameraIntrinsics* c) { c->height = -120; }),
                   "resolution must be positive"});
  cases.push_back(
      {"unknown model",
       with(DemoVisible(), [](CameraIntrinsics* c) { c->model = static_cast<CameraModelType>(7); }),
       "unknown camera model"});
  for (const BadCase& bad : cases) {
    std::string error;
    EXPECT_FALSE(Camera::Create(bad.intrinsics, &error).has_value()) << bad.what;
    EXPECT_NE(error.find(bad.expected_message), std::string::npos)
        << bad.what << ": message was \"" << error << "\"";
    EXPECT_EQ(ValidateCameraIntrinsics(bad.intrinsics), error) << bad.what;
    EXPECT_FALSE(Camera::Create(bad.intrinsics, nullptr).has_value()) << bad.what;
  }
}

TEST(CameraTest, DispatchesToTheTemplatedModels) {
  std::string error;
  for (const CameraIntrinsics& intrinsics : {DemoVisible(), DemoThermal(), Fisheye()}) {
    const std::optional<Camera> camera = Camera::Create(intrinsics, &error);
    ASSERT_TRUE(camera.has_value()) << error;
    EXPECT_EQ(camera->width(), intrinsics.width);
    EXPECT_EQ(camera->height(), intrinsics.height);
    EXPECT_EQ(camera->num_params(), intrinsics.params.size());
    EXPECT_EQ(camera->intrinsics().params, intrinsics.params);
    EXPECT_EQ(camera->model_type(), intrinsics.model);

    const Eigen::Vector3d p(0.3, -0.2, 1.7);
    Eigen::Vector2d pixel;
    Eigen::Matrix<double, 2, 3> d_point;
    Eigen::Matrix<double, 2, Eigen::Dynamic> d_params;
    ASSERT_TRUE(camera->Project(p, &pixel, &d_point, &d_params));
    ASSERT_EQ(d_params.cols(), intrinsics.params.size());
    std::visit(
        [&](const auto& model) {
          constexpr int N = std::decay_t<decltype(model)>::kNumParams;
          Eigen::Vector2d model_pixel;
          Eigen::Matrix<double, 2, 3> model_d_point;
          Eigen::Matrix<double, 2, N> model_d_params;
          ASSERT_TRUE(model.Project(p, &model_pixel, &model_d_point, &model_d_params));
          EXPECT_EQ(pixel, model_pixel);
          EXPECT_EQ(d_point, model_d_point);
          EXPECT_EQ(d_params, model_d_params.leftCols(intrinsics.params.size()));
          EXPECT_EQ(camera->max_valid_angle(), model.max_valid_angle());
        },
        camera->model());
    Eigen::Vector3d bearing;
    ASSERT_TRUE(camera->Unproject(pixel, &bearing));
    EXPECT_LE(AngleBetween(bearing, p), 1e-12);
  }
}

TEST(CameraTest, FourCoefficientRadtanHasZeroK3) {
  CameraIntrinsics five = DemoThermal();
  five.params.conservativeResize(9);
  five.params[8] = 0.0;
  const Camera camera4 = *Camera::Create(DemoThermal());
  const Camera camera5 = *Camera::Create(five);
  const Eigen::Vector3d p(0.1, 0.05, 0.8);
  Eigen::Vector2d pixel4, pixel5;
  ASSERT_TRUE(camera4.Project(p, &pixel4) && camera5.Project(p, &pixel5));
  EXPECT_EQ(pixel4, pixel5);
}

TEST(CameraTest, IsInImageCoversPixelCentresFromMinusHalf) {
  const Camera camera = *Camera::Create(DemoThermal());
  EXPECT_TRUE(camera.IsInImage(Eigen::Vector2d(-0.5, -0.5)));
  EXPECT_TRUE(camera.IsInImage(Eigen::Vector2d(159.5, 119.5)));
  EXPECT_TRUE(camera.IsInImage(Eigen::Vector2d(0, 0)));
  EXPECT_FALSE(camera.IsInImage(Eigen::Vector2d(-0.51, 10)));
  EXPECT_FALSE(camera.IsInImage(Eigen::Vector2d(10, 119.51)));
  EXPECT_FALSE(camera.IsInImage(Eigen::Vector2d(159.6, 10)));
  EXPECT_FALSE(camera.IsInImage(Eigen::Vector2d(std::nan(""), 10)));
  EXPECT_TRUE(camera.IsInImage(Eigen::Vector2d(2.5, 2.5), 3.0));
  EXPECT_FALSE(camera.IsInImage(Eigen::Vector2d(2.4, 50), 3.0));
}

TEST(CameraTest, RigValidation) {
  CameraRig rig;
  rig.names = {"cam0", "cam1"};
  rig.cameras = {DemoVisible(), DemoThermal()};
  rig.T_Ci_C0 = {SE3d::Identity(), SE3d(ExpSO3(Eigen::Vector3d(0, 0.01745, 0)),
                                        Eigen::Vector3d(-0.06, 0.002, 0.001))};
  EXPECT_EQ(ValidateCameraRig(rig), "");
  std::string error;
  const auto cameras = CreateRigCameras(rig, &error);
  ASSERT_TRUE(cameras.has_value()) << error;
  EXPECT_EQ(cameras->size(), 2u);
  EXPECT_EQ((*cameras)[1].width(), 160);

  CameraRig bad = rig;
  bad.T_Ci_C0[0] = rig.T_Ci_C0[1];
  EXPECT_NE(ValidateCameraRig(bad).find("T_Ci_C0[0] must be the identity"), std::string::npos);
  bad = rig;
  bad.names.pop_back();
  EXPECT_NE(ValidateCameraRig(bad).find("2 cameras but 1 names"), std::string::npos);
  bad = rig;
  bad.cameras[1].params[1] = 0;
  EXPECT_NE(ValidateCameraRig(bad).find("cam1: focal lengths"), std::string::npos);
  EXPECT_FALSE(CreateRigCameras(bad, &error).has_value());
  EXPECT_NE(error.find("cam1"), std::string::npos);
  EXPECT_NE(ValidateCameraRig(CameraRig()).find("no cameras"), std::string::npos);
}

}  // namespace
}  // namespace dualspec
