// The blurred-corner model fit (calib/detect/corner_model.h) against corners rendered
// independently of the model: a supersampled ideal checker corner, blurred with OpenCV's Gaussian
// filter and averaged over each pixel's area.
#include "calib/detect/corner_model.h"
#include "estimation/models/geometry/angles.h"

#include <gtest/gtest.h>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <random>
#include <vector>

namespace dualspec::calib {
namespace {

struct RenderedCorner {
  Eigen::Vector2d corner;  ///< pixel coordinates, pixel centres at integers
  Eigen::Vector2d edge1;
  Eigen::Vector2d edge2;
  double blur_sigma_px = 0.8;
  double level = 120.0;
  double contrast = 100.0;
  double level_gradient_x = 0.0;  ///< level change per pixel in x (vignetting, uneven heating)
};

constexpr int kSuper = 16;

// The mean sign over one sample's square at signed distance d from an edge (exact for an edge
// along a sample row, to second order otherwise): without it the rendered edge would snap to the
// sample grid (up to 1 / (2 kSuper) px).
double SoftSign(double d) { return std::clamp(2.0 * d * kSuper, -1.0, 1.0); }

// Renders at `kSuper` samples per pixel side, blurs there, then averages each pixel's samples:
// area integration and blur done by other means than the model's quadrature and Phi2.
cv::Mat Render(const RenderedCorner& c, int size_px) {
  const int n = size_px * kSuper;
  cv::Mat fine(n, n, CV_64F);
  const Eigen::Vector2d n1(-c.edge1.y(), c.edge1.x());
  const Eigen::Vector2d n2(-c.edge2.y(), c.edge2.x());
  for (int r = 0; r < n; ++r) {
    for (int col = 0; col < n; ++col) {
      // Sample centre in pixel coordinates (pixel i covers [i - 0.5, i + 0.5]).
      const Eigen::Vector2d p((col + 0.5) / kSuper - 0.5, (r + 0.5) / kSuper - 0.5);
      const Eigen::Vector2d d = p - c.corner;
      fine.at<double>(r, col) = 0.5 * c.contrast * SoftSign(n1.dot(d)) * SoftSign(n2.dot(d));
    }
  }
  cv::Mat blurred;
  const double sigma = c.blur_sigma_px * kSuper;
  const int ksize = 2 * static_cast<int>(std::ceil(4.0 * sigma)) + 1;
  cv::GaussianBlur(fine, blurred, cv::Size(ksize, ksize), sigma, sigma, cv::BORDER_REFLECT);
  cv::Mat image(size_px, size_px, CV_64F);
  for (int r = 0; r < size_px; ++r) {
    for (int col = 0; col < size_px; ++col) {
      const double mean = cv::mean(blurred(cv::Rect(col * kSuper, r * kSuper, kSuper, kSuper)))[0];
      image.at<double>(r, col) = c.level + c.level_gradient_x * (col - c.corner.x()) + mean;
    }
  }
  return image;
}

CornerWindow WindowAround(const RenderedCorner& c, const Eigen::Vector2d& start) {
  CornerWindow window;
  window.centre = start;
  window.edge1 = c.edge1;
  window.edge2 = c.edge2;
  window.half_width1 = 4.0;
  window.half_width2 = 4.0;
  return window;
}

RenderedCorner SquareCorner() {
  RenderedCorner c;
  c.corner = Eigen::Vector2d(15.31, 14.77);
  c.edge1 = Eigen::Vector2d(1.0, 0.0);
  c.edge2 = Eigen::Vector2d(0.0, 1.0);
  return c;
}

// Perspective: edges at 68 degrees, rotated, with a level gradient.
RenderedCorner SkewedCorner() {
  RenderedCorner c;
  c.corner = Eigen::Vector2d(14.62, 15.43);
  const double a1 = 0.35, a2 = a1 + 68.0 * kDegToRad;
  c.edge1 = Eigen::Vector2d(std::cos(a1), std::sin(a1));
  c.edge2 = Eigen::Vector2d(std::cos(a2), std::sin(a2));
  c.blur_sigma_px = 1.1;
  c.level_gradient_x = 1.5;
  return c;
}

TEST(BlurredSaddle, MatchesTheBivariateNormalAtItsKnownValues) {
  // E[sign(Z1) sign(Z2)] = (2 / pi) asin(rho) at the corner itself (Sheppard's formula).
  for (double rho : {-0.6, -0.2, 0.0, 0.3, 0.7}) {
    EXPECT_NEAR(BlurredSaddle(0.0, 0.0, rho), 2.0 / kPi * std::asin(rho), 1e-9) << rho;
  }
  // Far along one edge's positive side only the other edge's blur remains: 2 Phi(b) - 1.
  for (double b : {-1.5, -0.3, 0.0, 0.8, 2.0}) {
    EXPECT_NEAR(BlurredSaddle(12.0, b, 0.4), std::erf(b / std::sqrt(2.0)), 1e-9) << b;
  }
  EXPECT_NEAR(BlurredSaddle(10.0, 10.0, 0.2), 1.0, 1e-12);
  EXPECT_NEAR(BlurredSaddle(-10.0, 10.0, 0.2), -1.0, 1e-12);
}

TEST(BlurredSaddle, HasTheSymmetriesOfTheSaddle) {
  for (double a : {-1.2, 0.1, 0.9}) {
    for (double b : {-0.7, 0.4, 1.6}) {
      for (double rho : {-0.5, 0.0, 0.45}) {
        EXPECT_NEAR(BlurredSaddle(a, b, rho), BlurredSaddle(b, a, rho), 1e-10);
        EXPECT_NEAR(BlurredSaddle(a, b, rho), BlurredSaddle(-a, -b, rho), 1e-10);
        // Flipping one edge's side flips the sign and the correlation.
        EXPECT_NEAR(BlurredSaddle(-a, b, rho), -BlurredSaddle(a, b, -rho), 1e-10);
      }
    }
  }
}

TEST(BlurredSaddle, AgreesWithMonteCarlo) {
  std::mt19937 rng(5);
  std::normal_distribution<double> normal;
  constexpr int kSamples = 400000;
  const double a = 0.6, b = -0.4, rho = 0.35;
  double sum = 0.0;
  for (int i = 0; i < kSamples; ++i) {
    const double z1 = normal(rng);
    const double z2 = rho * z1 + std::sqrt(1.0 - rho * rho) * normal(rng);
    sum += (a - z1 >= 0 ? 1.0 : -1.0) * (b - z2 >= 0 ? 1.0 : -1.0);
  }
  // The samples are +-1: standard error <= 1 / sqrt(N); 4 of them.
  EXPECT_NEAR(BlurredSaddle(a, b, rho), sum / kSamples, 4.0 / std::sqrt(kSamples));
}

TEST(FitCornerModel, RecoversANoiselessRenderedCorner) {
  for (const RenderedCorner& c : {SquareCorner(), SkewedCorner()}) {
    const cv::Mat image = Render(c, 31);
    const Eigen::Vector2d start = c.corner + Eigen::Vector2d(0.6, -0.5);
    const CornerModelFit fit = FitCornerModel(image, WindowAround(c, start));
    ASSERT_TRUE(fit.ok) << fit.failure;
    // Only the renderer's 16x16 sampling separates the image from the model.
    EXPECT_LT((fit.corner - c.corner).norm(), 0.005)
        << fit.corner.transpose() << " blur " << fit.blur_sigma << " px " << fit.num_pixels
        << " it " << fit.iterations;
    EXPECT_NEAR(fit.blur_sigma, c.blur_sigma_px, 0.03);
    EXPECT_NEAR(fit.contrast, c.contrast, 1.0);
    const double angle =
        std::acos(std::abs(c.edge1.normalized().dot(c.edge2.normalized()))) * kRadToDeg;
    EXPECT_NEAR(fit.edge_angle_deg, angle, 0.3);
  }
}

// Monte Carlo over image noise: the corner is unbiased and the reported covariance is the scatter.
TEST(FitCornerModel, ReportedSigmaMatchesTheScatterUnderNoise) {
  constexpr int kTrials = 150;
  constexpr double kNoise = 3.0;  // image units; contrast 100
  for (const RenderedCorner& c : {SquareCorner(), SkewedCorner()}) {
    const cv::Mat clean = Render(c, 31);
    std::mt19937 rng(17);
    std::normal_distribution<double> noise(0.0, kNoise);
    Eigen::Vector2d mean_error = Eigen::Vector2d::Zero();
    double sum_normalised = 0.0, sum_sigma = 0.0;
    int fitted = 0;
    for (int trial = 0; trial < kTrials; ++trial) {
      cv::Mat image = clean.clone();
      for (int r = 0; r < image.rows; ++r) {
        for (int col = 0; col < image.cols; ++col) image.at<double>(r, col) += noise(rng);
      }
      const CornerModelFit fit =
          FitCornerModel(image, WindowAround(c, c.corner + Eigen::Vector2d(0.4, 0.3)));
      if (!fit.ok) continue;
      ++fitted;
      const Eigen::Vector2d error = fit.corner - c.corner;
      mean_error += error;
      // Squared Mahalanobis distance: chi-square with 2 dof, mean 2.
      sum_normalised += error.dot(fit.covariance.inverse() * error);
      sum_sigma += fit.sigma_px;
    }
    ASSERT_EQ(fitted, kTrials);
    mean_error /= fitted;
    const double mean_sigma = sum_sigma / fitted;
    // Bias below 4 standard errors of the mean.
    EXPECT_LT(mean_error.norm(), 4.0 * mean_sigma / std::sqrt(fitted)) << mean_error.transpose();
    // Mean of 150 chi2(2) values: sd 2 / sqrt(150) = 0.16; allow 3 of them and the noise
    // estimate's own scatter.
    EXPECT_NEAR(sum_normalised / fitted / 2.0, 1.0, 0.3);
    // A contrast-100 corner in noise 3 sits to a few hundredths of a pixel.
    EXPECT_LT(mean_sigma, 0.06);
    EXPECT_GT(mean_sigma, 0.005);
  }
}

TEST(FitCornerModel, ReportsWhyItCannotFit) {
  const RenderedCorner c = SquareCorner();
  const cv::Mat image = Render(c, 31);
  const CornerWindow window = WindowAround(c, c.corner);

  cv::Mat bytes;
  image.convertTo(bytes, CV_8U);
  CornerModelFit fit = FitCornerModel(bytes, window);
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.failure, "needs a single-channel float image");

  CornerWindow parallel = window;
  parallel.edge2 = Eigen::Vector2d(1.0, 0.001);
  fit = FitCornerModel(image, parallel);
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.failure, "edges nearly parallel");

  CornerWindow nan_window = window;
  nan_window.centre.x() = std::nan("");
  fit = FitCornerModel(image, nan_window);
  EXPECT_FALSE(fit.ok);
  EXPECT_EQ(fit.failure, "bad window");

  // A uniform patch has no corner: the fit must fail, not report one.
  const cv::Mat flat(31, 31, CV_64F, cv::Scalar(80.0));
  fit = FitCornerModel(flat, window);
  EXPECT_FALSE(fit.ok);
  EXPECT_FALSE(fit.failure.empty());

  // A corner 3 px from where the detector saw it is not that detection's corner.
  fit = FitCornerModel(image, WindowAround(c, c.corner + Eigen::Vector2d(2.6, 1.8)));
  EXPECT_FALSE(fit.ok) << fit.corner.transpose();
  EXPECT_FALSE(fit.failure.empty());
}

}  // namespace
}  // namespace dualspec::calib
