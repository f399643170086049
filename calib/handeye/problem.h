// Hand-eye calibration (docs/handeye.md): closed-form AX=XB and AX=ZB initial values, then one
// Ceres problem over the reprojection of every board corner in every image through the robot
// chain, with the robot poses as noisy inputs (their own prior residual), optionally the thermal
// camera through T_C1_C0 (held or refined), robust loss, and the covariance of the result.
#pragma once

#include <Eigen/Core>
#include <array>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "calib/detect/board_observation.h"
#include "calib/dualspec/problem.h"
#include "calib/handeye/closed_form.h"
#include "estimation/io/camchain.h"
#include "estimation/io/robot_poses.h"
#include "estimation/models/board/checkerboard.h"
#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

enum class HandEyeSetup {
  kEyeInHand,  ///< cameras on the flange: solves T_E_C0 and T_B_K
  kEyeToHand,  ///< cameras fixed, board on the flange: solves T_B_C0 and T_E_K
};
/// "eye_in_hand", "eye_to_hand".
std::string ToString(HandEyeSetup setup);
bool ParseHandEyeSetup(const std::string& name, HandEyeSetup* setup);

/// One image: board points (in K) and where they were seen.
struct HandEyeView {
  std::string stem;
  int camera = 0;  ///< 0 visible, 1 thermal
  std::string image_path;
  /// Size of the image (0: not known); a view whose size differs from the camchain's resolution
  /// for its camera is skipped with the reason.
  int image_width = 0;
  int image_height = 0;
  std::vector<Eigen::Vector3d> points_K;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<double> sigma_px;  ///< per point; empty: HandEyeOptions::default_corner_sigma_px
  /// Why the image cannot be used (from detection); non-empty views are reported and skipped.
  std::string reason;
  /// Its corner order may be the 180-degree-turned one (BoardObservation::ambiguous_180: a
  /// symmetric board, or a colour order that rests on an assumed polarity).
  bool may_be_turned = false;
};

/// Views from checkerboard detections (missing corners left out; not-found images keep their
/// reason).
std::vector<HandEyeView> ViewsFromDetections(const std::vector<BoardObservation>& observations,
                                             const CheckerboardSpec& board);

/// Uncertainty of the camchain's calibration, as `dualspec calibrate` writes it
/// (intrinsics_covariance per camera, T_cn_cnm1_covariance on cam1). The hand-eye solve holds
/// the intrinsics (and T_C1_C0 unless refined) at the camchain's values; with
/// HandEyeOptions::consider_calibration_uncertainty their uncertainty is added to the reported
/// covariances (a consider covariance, docs/handeye.md): the estimates do not change.
struct CalibrationUncertainty {
  /// Per camera: covariance of [fx, fy, cx, cy, distortion...] in the camchain's order (n x n,
  /// n = 4 + the camera's distortion coefficients); empty = not known.
  std::array<Eigen::MatrixXd, 2> intrinsics;
  /// Covariance of T_C1_C0 as [phi; p] with R_true = R Exp(phi), p_true = p + dp.
  std::optional<Eigen::Matrix<double, 6, 6>> T_C1_C0;
  /// Covariance of [cam0 intrinsics; cam1 intrinsics; T_C1_C0 as [phi; p]] (the camchain's
  /// joint_covariance on cam1): the cross-covariances of the blocks above; empty = not known
  /// (the blocks are then taken as independent).
  Eigen::MatrixXd joint;
  bool empty() const { return intrinsics[0].size() == 0 && intrinsics[1].size() == 0 && !T_C1_C0; }
};

/// The calibration uncertainty in a camchain's extra keys (absent keys: not known; the joint
/// covariance is read only with both cameras' intrinsics covariances and T_C1_C0's).
/// io::InputError naming `file` and the key for a wrong size, non-finite values, or a matrix
/// that is not symmetric positive semi-definite.
CalibrationUncertainty CalibrationUncertaintyFromCamchain(const io::Camchain& camchain,
                                                          const std::filesystem::path& file);

struct HandEyeInput {
  HandEyeSetup setup = HandEyeSetup::kEyeInHand;
  /// cam0 visible, optionally cam1 thermal with T_Ci_C0[1] = T_C1_C0 (from the camchain).
  CameraRig rig;
  std::vector<io::RobotPose> robot_poses;  ///< T_B_E per stem, as the robot reports it
  std::vector<HandEyeView> views;
  /// The centre of the board's corner lattice in K (BoardCentre). With it, SolveHandEye finds
  /// the views (HandEyeView::may_be_turned) whose corners were numbered from the other end from
  /// the robot motion and turns them back (turned_views.h); without, orders are taken as given.
  std::optional<Eigen::Vector3d> board_centre_K;
  /// What is known of the camchain's own uncertainty (see CalibrationUncertainty).
  CalibrationUncertainty calibration_uncertainty;
};

/// The centre of the board's inner-corner lattice, about which a half turn maps it onto itself.
Eigen::Vector3d BoardCentre(const CheckerboardSpec& board);

struct HandEyeOptions {
  /// 1-sigma of the robot's pose reports (isotropic rotation, per-axis translation).
  double robot_rotation_sigma_deg = 0.02;
  double robot_translation_sigma_mm = 0.1;
  bool use_thermal = true;        ///< use camera-1 views (through T_C1_C0) when there are any
  bool refine_extrinsic = false;  ///< free T_C1_C0 (else held at the camchain's value)
  /// Add the uncertainty of the held intrinsics and T_C1_C0 (HandEyeInput::calibration_uncertainty)
  /// to the reported covariances.
  bool consider_calibration_uncertainty = true;
  RobustLoss robust_loss = RobustLoss::kHuber;
  double robust_loss_px = 1.0;
  /// Corner 1-sigma when a view gives none (px); with estimate_noise only relative weights matter.
  double default_corner_sigma_px = 0.2;
  /// Re-estimate each camera's corner noise from its residuals (variance components), so that
  /// pixels and robot priors are weighted by their actual noise and the covariance is honest.
  bool estimate_noise = true;
  /// With estimate_noise: the robot's rotation and translation sigmas are re-estimated as well
  /// from how far the solution moves the reported poses (variance components), upwards from
  /// the two above (a lower bound: what the robot does at best). For a robot whose accuracy is
  /// not known: sigmas that are too tight force the robot's error into the camera chain, and
  /// the reported covariance is then far too small.
  bool estimate_robot_noise = false;
  int max_noise_rounds = 5;
  /// Views with fewer points are skipped.
  int min_points_per_view = 4;
  MotionPairOptions pairs;
  int max_iterations = 100;
  int num_threads = 1;
  bool verbose = false;
  /// A solution whose median view has a larger residual RMS (px), or whose median robot
  /// correction is implausible (HandEyeFit::Fits), does not fit its input: it is refused with
  /// HandEyeFitError, which names the misreading of the input that fits when one does
  /// (fit_check.h). Real sets fit to 0.1-0.5 px. 0: not checked.
  double max_median_view_rms_px = 5.0;
  /// No log output (the quick solves of fit_check.h).
  bool quiet = false;
};

/// How well a solution fits its input. Per view the RMS of its corners' residuals, a view with
/// fewer than 90% of its corners projectable counting as infinitely off (a "fit" that leaves views
/// out is none); medians over the views in the solve, over the visible ones, and of the robot
/// corrections (estimated minus reported T_B_E) over the poses.
struct HandEyeFit {
  double median_view_rms_px = 0.0;
  /// The same over each camera's views alone (0 for a camera without views in the solve).
  std::array<double, 2> median_camera_view_rms_px = {0.0, 0.0};
  std::array<int, 2> num_camera_views = {0, 0};  ///< views of each camera in the solve
  double median_robot_correction_deg = 0.0;
  double median_robot_correction_mm = 0.0;
  /// Views within max_median_view_rms_px, and robot corrections within the limits below.
  bool Fits(const HandEyeOptions& options) const;
  /// max(1 deg, 10 sigma) and max(10 mm, 10 sigma): no robot's report is off by that much.
  static double MaxRobotCorrectionDeg(const HandEyeOptions& options);
  static double MaxRobotCorrectionMm(const HandEyeOptions& options);
};

/// The solution does not fit the images (HandEyeOptions::max_median_view_rms_px); what() says
/// why and what to change.
class HandEyeFitError : public HandEyeInputError {
 public:
  using HandEyeInputError::HandEyeInputError;
};

/// What happened to one image.
struct HandEyeViewReport {
  std::string stem;
  int camera = 0;
  std::string image_path;
  bool used = false;
  std::string reason;  ///< why not used
  int num_points = 0;
  double rms_px = 0.0;  ///< of the final solution
  double max_px = 0.0;
  bool turned_180 = false;  ///< its corner order was the turned one (symmetric board)
};

/// What happened to one robot pose.
struct HandEyePoseReport {
  std::string stem;
  bool used = false;
  std::string reason;
  int num_views = 0;
  double rms_px = 0.0;  ///< over its views' points
  /// Estimated minus reported T_B_E: rotation angle (deg) and translation (mm).
  double robot_correction_deg = 0.0;
  double robot_correction_mm = 0.0;
};

/// A transform with the covariance of [phi; p], R_true = R Exp(phi) (phi in the transform's
/// source-frame axes) and p_true = p + dp, and the 1-sigmas of those in deg and mm.
struct TransformEstimate {
  SE3d T;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Vector3d rotation_sigma_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d translation_sigma_mm = Eigen::Vector3d::Zero();
  void SetCovariance(const Eigen::Matrix<double, 6, 6>& c);
};

struct HandEyeResult {
  HandEyeSetup setup = HandEyeSetup::kEyeInHand;
  /// X = T_H_C0: eye-in-hand T_E_C0, eye-to-hand T_B_C0.
  TransformEstimate camera0;
  /// T_H_C1 = X * T_C1_C0^-1 (chained), when the rig has a thermal camera.
  bool has_camera1 = false;
  TransformEstimate camera1;
  /// Z = T_W_K: eye-in-hand T_B_K, eye-to-hand T_E_K.
  TransformEstimate board;
  /// T_C1_C0 as used (held or refined) and whether it was refined.
  SE3d T_C1_C0;
  /// The same with its covariance (refined: the solve's; held: the camchain's when considered).
  TransformEstimate extrinsic;
  bool extrinsic_refined = false;
  bool thermal_used = false;
  /// The held calibration whose uncertainty the covariances include: "cam0 intrinsics",
  /// "cam1 intrinsics", "T_C1_C0" (empty: the covariances take the calibration as exact).
  std::vector<std::string> considered;

  /// Closed-form values (for comparison): AX=XB (Park-Martin) and AX=ZB (Shah).
  SE3d X_park;
  SE3d X_shah;
  SE3d Z_shah;
  MotionPairReport pairs;

  std::vector<HandEyeViewReport> views;  ///< every input view, in input order
  std::vector<HandEyePoseReport> poses;  ///< every robot pose and every stem without one
  /// Estimated T_B_E per used stem.
  std::map<std::string, SE3d> robot_poses;
  std::array<double, 2> rms_px = {0.0, 0.0};          ///< per camera, final residual RMS
  std::array<double, 2> noise_sigma_px = {0.0, 0.0};  ///< estimated per-axis corner noise
  std::array<int, 2> num_points = {0, 0};
  double robot_rotation_rms_deg = 0.0;  ///< RMS robot correction
  double robot_translation_rms_mm = 0.0;
  /// The robot sigmas the solution weights its poses with: the options', or estimated
  /// (HandEyeOptions::estimate_robot_noise).
  double robot_rotation_sigma_deg = 0.0;
  double robot_translation_sigma_mm = 0.0;
  bool robot_sigmas_estimated = false;
  /// How far the solution moves the reported poses, in units of those sigmas (rotation,
  /// translation; ~1 when they are right, NaN when not computable): docs/handeye.md.
  std::array<double, 2> robot_variance_factor = {0.0, 0.0};
  int num_poses_used = 0;
  int num_turned_views = 0;  ///< views turned back (symmetric board)
  int num_residuals = 0;
  int num_parameters = 0;
  double final_cost = 0.0;
  std::vector<std::string> warnings;
  double solve_seconds = 0.0;

  /// Frame names of the setup: "E"/"B" for the hand H and world W.
  std::string hand_frame() const { return setup == HandEyeSetup::kEyeInHand ? "E" : "B"; }
  std::string world_frame() const { return setup == HandEyeSetup::kEyeInHand ? "B" : "E"; }
};

/// Solves the hand-eye problem. Throws HandEyeInputError (nothing solved) for an invalid rig,
/// views that match no robot pose, fewer than 3 usable poses, degenerate motion (which motion to
/// add), or a solution whose covariance is singular; HandEyeFitError for a solution that does
/// not fit the images.
HandEyeResult SolveHandEye(const HandEyeInput& input, const HandEyeOptions& options);

/// The fit after the closed form and one solve (no noise estimation, no covariance, no fit
/// check): how well an input can fit at all. Throws HandEyeInputError as SolveHandEye.
HandEyeFit QuickHandEyeFit(const HandEyeInput& input, const HandEyeOptions& options);

/// The closed-form hand-eye step alone from board poses: PnP of every usable view (camera 0, or
/// camera 1 through T_C1_C0), then per stem T_C0_K. For tests and comparisons.
std::map<std::string, SE3d> EstimateBoardPoses(const HandEyeInput& input,
                                               const HandEyeOptions& options);

/// Text summary for the command line.
std::string SummarizeHandEye(const HandEyeResult& result);

}  // namespace dualspec::calib
