// Sub-pixel checkerboard corners by fitting an intensity model of a blurred checker corner to the
// original pixels (docs/detection.md). The model is exact for two straight edges through the
// corner with their own directions (so perspective and shear are modelled) blurred by a Gaussian
// PSF: the image of the "saddle" sign(d1) sign(d2) convolved with an isotropic Gaussian is
// 4 Phi2(a, b; rho) - 2 Phi(a) - 2 Phi(b) + 1 with a = d1/sigma, b = d2/sigma and rho the cosine
// of the angle between the edge normals (Phi2 the bivariate normal CDF). It is integrated over
// each pixel's area (Gauss-Legendre), and sits on a mean level with a linear gradient and a
// contrast with a linear gradient (vignetting, uneven heating). Because the model has no
// systematic error, the least-squares corner has no bias, unlike gradient-orthogonality methods
// (cv::cornerSubPix) under blur and perspective.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <string>

namespace dualspec::calib {

struct CornerModelOptions {
  /// Gauss-Legendre points per pixel side (1..5); 0: 2, or 4 when the blur is below 0.45 px.
  int pixel_quadrature = 0;
  int max_iterations = 30;
  bool fit_level_gradient = true;     ///< linear gradient of the mean level
  bool fit_contrast_gradient = true;  ///< linear gradient of the checker contrast
  /// Windows with fewer pixels fit without the contrast gradient / the level gradient.
  int min_pixels_for_contrast_gradient = 30;
  int min_pixels_for_level_gradient = 20;
  /// Fit each edge's curvature (lens distortion bends straight edges) in windows of this many
  /// pixels. Off by default: it costs ~30% of precision, because a parabola also moves the
  /// edge's mean position; the detector instead measures the curvature from the corner grid and
  /// passes it in CornerWindow.
  bool fit_edge_curvature = false;
  int min_pixels_for_edge_curvature = 40;
  /// > 0: blur sigma fixed to this (px) instead of fitted.
  double fixed_blur_sigma = 0.0;
  double initial_blur_sigma = 0.8;
  /// Huber threshold in robust (MAD) noise sigmas; 0 = plain least squares. Cracks, debris and
  /// dead pixels in a window then cannot drag the corner.
  double huber_threshold = 3.0;
  /// A fit whose corner moved further than this from the start (px) failed.
  double max_shift_px = 2.0;
  /// Refit with the window re-centred when the corner moved more than this (px).
  double recenter_shift_px = 0.15;
};

/// The fitting window in the original image: pixels whose centres p satisfy
/// |n1 . (p - centre)| <= half_width1 and |n2 . (p - centre)| <= half_width2, with n1, n2 the
/// unit normals of the two edges. A parallelogram aligned with the edges holds the most pixels
/// that see only this corner's two edges.
struct CornerWindow {
  Eigen::Vector2d centre;
  Eigen::Vector2d edge1;     ///< direction of the first edge (e.g. along the board's x axis)
  Eigen::Vector2d edge2;     ///< direction of the second edge (along the board's y axis)
  double half_width1 = 3.0;  ///< along n1 (perpendicular to edge1), px
  double half_width2 = 3.0;  ///< along n2, px
  /// Known curvatures of the edges (1/px; e.g. measured from the corner grid), used unless
  /// CornerModelOptions::fit_edge_curvature: edge i is the parabola v = curvature_i u^2 / 2 with
  /// v = n_i . (p - corner), u = (-n_i.y, n_i.x) . (p - corner), n_i = Normal(edge_i).
  double curvature1 = 0.0;
  double curvature2 = 0.0;
};

struct CornerModelFit {
  bool ok = false;
  std::string failure;  ///< why not ok
  Eigen::Vector2d corner = Eigen::Vector2d::Zero();
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();  ///< of corner, px^2
  double sigma_px = 0.0;        ///< sqrt(trace(covariance) / 2): 1-sigma per axis
  double blur_sigma = 0.0;      ///< fitted PSF sigma, px
  double contrast = 0.0;        ///< |difference| between the two square colours at the corner
  double noise_rms = 0.0;       ///< residual RMS, image units
  double edge_angle_deg = 0.0;  ///< angle between the two edges
  int num_pixels = 0;
  int iterations = 0;
};

/// Fits the model in `window` of `image` (single channel, CV_32F or CV_64F; any linear scale).
/// Never throws; a fit that does not converge, leaves the window, loses its contrast or degenerates
/// returns ok = false with a reason.
CornerModelFit FitCornerModel(const cv::Mat& image, const CornerWindow& window,
                              const CornerModelOptions& options = {});

/// The model's value at offset (a, b) = (d1, d2) / sigma from the corner, edges with normals at
/// cos(angle) = rho: E[sign(a - Z1) sign(b - Z2)] for (Z1, Z2) standard bivariate normal with
/// correlation rho. Exposed for tests.
double BlurredSaddle(double a, double b, double rho);

}  // namespace dualspec::calib
