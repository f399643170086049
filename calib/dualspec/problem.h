// The dual-spectrum checkerboard calibration: both cameras' intrinsics, one board pose per instant
// and the extrinsic T_C1_C0 in one Ceres problem over all corner observations, with robust loss,
// k-sigma outlier rejection, 180-degree resolution for symmetric boards, and the covariance of the
// result (docs/calibration.md).
#pragma once

#include <Eigen/Core>
#include <array>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "calib/detect/board_observation.h"
#include "estimation/models/board/checkerboard.h"
#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

/// Calibration input that cannot give a trustworthy answer (too few usable views or pairs, no
/// detections, wrong board): the message says what is wrong and what to do.
class CalibrationInputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
  /// What the calibration had warned of before it failed (e.g. an assumed thermal polarity,
  /// often the reason): Calibrate() fills it; the command prints it with the error.
  std::vector<std::string> warnings;
};

enum class IntrinsicsModel {
  kRadtan5,      ///< pinhole + radtan k1 k2 p1 p2 k3
  kRadtan4,      ///< pinhole + radtan k1 k2 p1 p2 (k3 held at 0)
  kEquidistant,  ///< pinhole + equidistant k1..k4
};
/// "radtan5", "radtan4", "equidistant".
std::string ToString(IntrinsicsModel model);
/// "radtan5" when both cameras use one model, else "radtan5 (visible), radtan4 (thermal)".
std::string ToString(const std::array<IntrinsicsModel, 2>& models);
/// False for an unknown name.
bool ParseIntrinsicsModel(const std::string& name, IntrinsicsModel* model);

enum class RobustLoss { kNone, kHuber, kCauchy };
std::string ToString(RobustLoss loss);
bool ParseRobustLoss(const std::string& name, RobustLoss* loss);

struct CalibrationOptions {
  /// Intrinsics model per camera (visible, thermal): a low-resolution thermal camera is often
  /// better served by fewer distortion terms (radtan4) than the visible one.
  std::array<IntrinsicsModel, 2> models = {IntrinsicsModel::kRadtan5, IntrinsicsModel::kRadtan5};
  RobustLoss robust_loss = RobustLoss::kHuber;
  /// Scale of the robust loss in pixels: residuals below it count quadratically.
  double robust_loss_px = 1.0;
  /// A corner is an outlier when its residual is as unlikely as a k-sigma deviation of a 1-D
  /// Gaussian (see docs/calibration.md); <= 0 disables the rejection.
  double outlier_k = 3.0;
  int max_outlier_rounds = 8;
  /// An image with a larger fraction of outlier corners is dropped as a whole.
  double max_image_outlier_fraction = 0.25;
  /// Images whose board covers less than this fraction of the frame are dropped (coverage as
  /// detection measures it: MeasureCoverage in calib/detect/image_set.h).
  double min_coverage = 0.4;
  int min_views_per_camera = 3;
  /// With both cameras present, fewer usable pairs than this is an error.
  int min_pairs = 3;
  /// Corner 1-sigma when detection reports none (px). Only the relative weights matter: the noise
  /// level of each camera is estimated from its residuals (estimate_noise).
  double default_corner_sigma_px = 0.1;
  /// Re-estimate each camera's noise scale from its residuals (variance components), so that the
  /// two cameras are weighted by their actual noise and the covariance is honest per camera.
  bool estimate_noise = true;
  /// Range of the point whose projection uncertainty the maps report (m).
  double uncertainty_range_m = 2.0;
  /// Grid of the uncertainty and coverage maps: this many cells along the image width.
  int map_cols = 32;
  int max_iterations = 200;
  int num_threads = 1;
  /// Log progress (rounds, rejections) with glog.
  bool verbose = false;
};

/// What happened to one input image.
struct ImageReport {
  std::string stem;
  std::string image_path;
  int camera = 0;
  int image_width = 0;
  int image_height = 0;
  bool found = false;
  bool used = false;
  /// Why it was not used (empty when used).
  std::string reason;
  /// MeasureCoverage(...).coverage of the detection (0 when not found).
  double coverage = 0.0;
  /// The corner order was turned by 180 degrees to match its pair (symmetric boards).
  bool flipped_180 = false;
  /// Corners in board order after any flip (empty when not found); NaN entries are missing.
  std::vector<Eigen::Vector2d> corners;
  int num_corners = 0;  ///< finite corners
  int num_inliers = 0;  ///< corners used in the final solve
  double rms_px = 0.0;  ///< RMS residual of the inlier corners (px); 0 when unused
};

/// Residual of one corner of a used image in the final solution.
struct CornerResidual {
  int image = 0;                                          ///< index into CalibrationResult::images
  int corner = 0;                                         ///< index in board order
  Eigen::Vector2d residual_px = Eigen::Vector2d::Zero();  ///< projected - observed
  bool inlier = true;
};

/// A value per cell of a grid over the image; cell (row, col) has its centre at
/// (x[col], y[row]) in pixels. NaN where undefined.
struct ImageGridMap {
  std::vector<double> x;
  std::vector<double> y;
  Eigen::MatrixXd values;  ///< rows = y.size(), cols = x.size()
};

struct CameraResult {
  bool calibrated = false;
  int camera = 0;  ///< 0 visible, 1 thermal
  /// params as the camchain stores them: radtan4 has 8 values, radtan5 9, equidistant 8.
  CameraIntrinsics intrinsics;
  Eigen::VectorXd sigma;       ///< 1-sigma of each entry of intrinsics.params
  Eigen::MatrixXd covariance;  ///< of intrinsics.params, scaled by the residual variance
  int num_views_found = 0;
  int num_views_used = 0;
  int num_corners_used = 0;
  int num_outliers = 0;
  double rms_px = 0.0;          ///< RMS reprojection error of the inlier corners
  double noise_sigma_px = 0.0;  ///< estimated per-axis corner noise (px)
  ImageGridMap coverage;        ///< number of used boards covering each cell
  /// sigma (px, worst direction) of the projection of a point at uncertainty_range_m along each
  /// cell's ray, from this camera's intrinsics covariance.
  ImageGridMap projection_sigma;
  /// Camera 1 only: the same for a point held fixed in C0, projected through T_C1_C0, from the
  /// joint covariance of the intrinsics and the extrinsic (what overlaying C0 data on C1 sees).
  ImageGridMap projection_sigma_via_extrinsic;
};

struct CalibrationResult {
  CheckerboardSpec board;
  CalibrationOptions options;
  std::array<CameraResult, 2> cameras;
  /// Both cameras calibrated together: T_C1_C0 and its uncertainty are set.
  bool has_extrinsic = false;
  SE3d T_C1_C0;
  /// Covariance of [phi; p] of T_C1_C0 with R_true = R_est Exp(phi) (C0 axes) and p the
  /// translation, scaled by the residual variance.
  Eigen::Matrix<double, 6, 6> extrinsic_covariance = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Vector3d rotation_sigma_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d translation_sigma_mm = Eigen::Vector3d::Zero();
  /// Both cameras: the covariance of [cam0 intrinsics; cam1 intrinsics; T_C1_C0 as [phi; p]]
  /// (camchain layouts), i.e. the blocks above with their cross-covariances; else empty.
  Eigen::MatrixXd joint_covariance;
  /// Board pose per used stem, T_Cref_K with Cref = C0 (C1 when only camera 1 was calibrated).
  std::map<std::string, SE3d> board_poses;
  std::vector<ImageReport> images;  ///< every input observation, in input order
  std::vector<CornerResidual> residuals;
  int num_pairs_used = 0;
  int num_flipped = 0;  ///< camera-1 images whose corner order was turned (symmetric boards)
  /// sigma_hat^2 = 2 cost / (N - p): the residual variance of the whitened residuals, by which the
  /// covariance is scaled (about 1 when the per-camera noise is estimated).
  double residual_variance = 1.0;
  /// The largest factor applied to a sigma of cam0's intrinsics, cam1's, T_C1_C0's rotation and
  /// its translation for errors shared by the corners of a view (>= 1; the sandwich covariance
  /// clustered by stem, docs/calibration.md); 1 with fewer than 3 stems.
  std::array<double, 4> sigma_inflation = {1.0, 1.0, 1.0, 1.0};
  int sigma_inflation_clusters = 0;  ///< stems the factors were estimated from (0: not)
  int num_residuals = 0;             ///< N: scalar residuals (2 per inlier corner)
  int num_parameters = 0;            ///< p: free parameters (tangent space)
  double final_cost = 0.0;
  int outlier_rounds = 0;
  std::vector<std::string> warnings;
  double solve_seconds = 0.0;
};

/// Calibrates from detections. Observations of camera 0 (visible) and 1 (thermal) pair by stem;
/// a stem seen by one camera informs that camera only; with one camera only, that camera is
/// calibrated alone. Throws CalibrationInputError for degenerate input.
CalibrationResult Calibrate(const std::vector<BoardObservation>& observations,
                            const CheckerboardSpec& board, const CalibrationOptions& options);

/// Intrinsics in the camchain layout from the shared model's parameter vector (9 values for
/// radtan, 8 for equidistant; radtan4 drops k3).
CameraIntrinsics FromModelParams(IntrinsicsModel model, const Eigen::VectorXd& params, int width,
                                 int height);

}  // namespace dualspec::calib
