#include "calib/handeye/problem.h"

#include <ceres/ceres.h>
#include <ceres/covariance.h>
#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/SparseCore>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <optional>
#include <set>
#include <sstream>

#include "calib/dualspec/residuals.h"
#include "calib/handeye/fit_check.h"
#include "calib/handeye/residuals.h"
#include "calib/handeye/turned_views.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/models/sparse_jacobian.h"

namespace dualspec::calib {
namespace {

constexpr int kNumCameras = 2;
// A median thermal view RMS above both of these (px; times the visible one) is warned about.
constexpr double kThermalMisfitFloorPx = 1.0;
constexpr double kThermalMisfitRatio = 5.0;
// The thermal views are judged on their own (median fit, misfit warning) from this many: with
// fewer, one bad view would be the median.
constexpr int kMinThermalViewsJudged = 3;
const char* const kCameraNames[kNumCameras] = {"camera 0 (visible)", "camera 1 (thermal)"};

using Block = std::array<double, kPoseBlockSize>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

Block ToBlock(const SE3d& pose) {
  Block b;
  PoseToBlock(pose, b.data());
  return b;
}

/// Board pose in the camera by PnP on the camera's normalised coordinates (the shared model's
/// Unproject undistorts, so any camchain model works). False when it fails.
bool SolvePnP(const Camera& camera, const HandEyeView& view, SE3d* T_C_K) {
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> normalized;
  bool planar = true;
  for (size_t k = 0; k < view.pixels.size(); ++k) {
    Eigen::Vector3d bearing;
    if (!camera.Unproject(view.pixels[k], &bearing) || !(bearing.z() > 1e-6)) continue;
    object.emplace_back(view.points_K[k].x(), view.points_K[k].y(), view.points_K[k].z());
    normalized.emplace_back(bearing.x() / bearing.z(), bearing.y() / bearing.z());
    planar = planar && std::abs(view.points_K[k].z()) < 1e-12;
  }
  if (object.size() < 4) return false;
  const cv::Mat K = cv::Mat::eye(3, 3, CV_64F);
  cv::Mat rvec, tvec;
  try {
    if (!cv::solvePnP(object, normalized, K, cv::noArray(), rvec, tvec, false,
                      planar ? cv::SOLVEPNP_IPPE : cv::SOLVEPNP_ITERATIVE))
      return false;
    cv::solvePnPRefineLM(object, normalized, K, cv::noArray(), rvec, tvec);
  } catch (const cv::Exception&) {
    return false;
  }
  cv::Mat R_cv;
  cv::Rodrigues(rvec, R_cv);
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
  cv::cv2eigen(R_cv, R);
  cv::cv2eigen(tvec, t);
  if (!R.allFinite() || !t.allFinite() || !(t.z() > 0)) return false;
  *T_C_K = SE3d(Eigen::Matrix3d(ProjectToSO3(R)), t);
  return true;
}

/// [phi; p] difference of b from a: R_b = R_a Exp(phi), p_b = p_a + p.
Eigen::Matrix<double, 6, 1> Difference(const SE3d& a, const SE3d& b) {
  Eigen::Matrix<double, 6, 1> d;
  d.head<3>() = LogQuaternion(Eigen::Quaterniond(a.rotation().conjugate() * b.rotation()));
  d.tail<3>() = b.translation() - a.translation();
  return d;
}

SE3d Perturb(const SE3d& a, const Eigen::Matrix<double, 6, 1>& d) {
  return SE3d(a.rotation() * ExpQuaternion(Eigen::Vector3d(d.head<3>())),
              Eigen::Vector3d(a.translation() + d.tail<3>()));
}

struct ViewState {
  int input = 0;  ///< index into input.views
  int camera = 0;
  int stem = 0;
  std::vector<Eigen::Vector3d> points_K;
  std::vector<Eigen::Vector2d> pixels;
  std::vector<double> sigma_px;
  SE3d T_C_K;  ///< PnP
};

struct StemState {
  std::string name;
  SE3d T_B_E_reported;
  std::vector<int> views;
  SE3d T_C0_K;  ///< initial, from PnP
  Block P{};    ///< estimated T_B_E
};

class HandEyeProblem {
 public:
  HandEyeProblem(const HandEyeInput& input, const HandEyeOptions& options)
      : input_(input), options_(options), eye_in_hand_(input.setup == HandEyeSetup::kEyeInHand) {
    result_.setup = input.setup;
  }

  void Prepare() {
    ValidateOptions();
    SetUpCameras();
    SelectViews();
    if (input_.board_centre_K) TurnBackTurnedViews();
    InitializeBoardPoses();
  }

  HandEyeResult Run() {
    const auto start = std::chrono::steady_clock::now();
    try {
      Prepare();
      Initialize();
      SolveWithNoiseEstimation();
      CheckFit();
      ComputeCovariance();
      FillResult();
    } catch (HandEyeInputError& e) {
      e.warnings = result_.warnings;
      throw;
    }
    result_.solve_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return std::move(result_);
  }

  HandEyeFit QuickFit() {
    Prepare();
    Initialize();
    SolveOnce();
    return MeasureFit();
  }

  std::map<std::string, SE3d> BoardPoses() const {
    std::map<std::string, SE3d> poses;
    for (const StemState& stem : stems_) poses[stem.name] = stem.T_C0_K;
    return poses;
  }

 private:
  void ValidateOptions() const {
    if (!(options_.robot_rotation_sigma_deg > 0) || !(options_.robot_translation_sigma_mm > 0))
      throw HandEyeInputError("the robot pose sigmas must be positive (deg, mm)");
    if (!(options_.default_corner_sigma_px > 0))
      throw HandEyeInputError("the default corner sigma must be positive (px)");
    if (options_.robust_loss != RobustLoss::kNone && !(options_.robust_loss_px > 0))
      throw HandEyeInputError("the robust loss scale must be positive (px)");
  }

  void SetUpCameras() {
    const std::string problem = ValidateCameraRig(input_.rig);
    if (!problem.empty()) throw HandEyeInputError("camera rig: " + problem);
    if (input_.rig.cameras.size() > 2)
      throw HandEyeInputError("the camchain has " + std::to_string(input_.rig.cameras.size()) +
                              " cameras; hand-eye uses cam0 (visible) and cam1 (thermal)");
    for (size_t c = 0; c < input_.rig.cameras.size(); ++c) {
      std::string error;
      std::optional<Camera> camera = Camera::Create(input_.rig.cameras[c], &error);
      if (!camera) throw HandEyeInputError(std::string(kCameraNames[c]) + ": " + error);
      cameras_[c] = std::move(camera);
      const CameraIntrinsics& intrinsics = input_.rig.cameras[c];
      const int n = intrinsics.model == CameraModelType::kPinholeRadtan
                        ? PinholeRadtan<double>::kNumParams
                        : PinholeEquidistant<double>::kNumParams;
      intrinsics_[c].assign(n, 0.0);
      for (Eigen::Index k = 0; k < intrinsics.params.size(); ++k)
        intrinsics_[c][k] = intrinsics.params[k];
    }
    const CalibrationUncertainty& u = input_.calibration_uncertainty;
    for (int c = 0; c < kNumCameras; ++c) {
      if (u.intrinsics[c].size() == 0) continue;
      const Eigen::Index n = cameras_[c] ? input_.rig.cameras[c].params.size() : 0;
      if (u.intrinsics[c].rows() != n || u.intrinsics[c].cols() != n)
        throw HandEyeInputError(std::string(kCameraNames[c]) +
                                ": the intrinsics covariance does not match the camera's " +
                                std::to_string(n) + " parameters");
    }
    if (u.T_C1_C0 && !cameras_[1])
      throw HandEyeInputError("a T_C1_C0 covariance was given for a rig without camera 1");
    if (cameras_[1]) E_ = ToBlock(input_.rig.T_Ci_C0[1]);
    result_.has_camera1 = cameras_[1].has_value();
    result_.T_C1_C0 = cameras_[1] ? input_.rig.T_Ci_C0[1] : SE3d();
  }

  void SelectViews() {
    std::map<std::string, int> pose_of_stem;
    for (size_t i = 0; i < input_.robot_poses.size(); ++i) {
      const io::RobotPose& pose = input_.robot_poses[i];
      if (!pose_of_stem.emplace(pose.stem, static_cast<int>(i)).second)
        throw HandEyeInputError("robot pose stem '" + pose.stem + "' appears twice");
    }
    std::map<std::string, int> stem_index;
    std::set<std::pair<std::string, int>> seen;
    int unmatched = 0, wrong_size = 0;
    std::array<int, kNumCameras> pnp_failed = {0, 0}, pnp_solved = {0, 0};
    std::string example_unmatched, example_wrong_size;
    for (size_t v = 0; v < input_.views.size(); ++v) {
      const HandEyeView& in = input_.views[v];
      HandEyeViewReport report;
      report.stem = in.stem;
      report.camera = in.camera;
      report.image_path = in.image_path;
      report.num_points = static_cast<int>(in.pixels.size());
      const auto reject = [&](const std::string& why) {
        report.reason = why;
        if (options_.verbose) LOG(INFO) << in.stem << " (camera " << in.camera << "): " << why;
      };
      if (in.camera < 0 || in.camera >= kNumCameras) {
        throw HandEyeInputError("view '" + in.stem + "' has camera index " +
                                std::to_string(in.camera) + " (0 visible, 1 thermal)");
      }
      if (!seen.insert({in.stem, in.camera}).second) {
        throw HandEyeInputError("two images of " + std::string(kCameraNames[in.camera]) +
                                " have the stem '" + in.stem + "'");
      }
      if (in.points_K.size() != in.pixels.size() ||
          (!in.sigma_px.empty() && in.sigma_px.size() != in.pixels.size())) {
        throw HandEyeInputError("view '" + in.stem +
                                "': points, pixels and sigmas differ in count");
      }
      const auto pose = pose_of_stem.find(in.stem);
      if (!in.reason.empty()) {
        reject(in.reason);
      } else if (!cameras_[in.camera]) {
        reject("the camchain has no cam" + std::to_string(in.camera));
      } else if (in.image_width > 0 && (in.image_width != input_.rig.cameras[in.camera].width ||
                                        in.image_height != input_.rig.cameras[in.camera].height)) {
        const std::string why = "the image is " + std::to_string(in.image_width) + "x" +
                                std::to_string(in.image_height) + ", the camchain's cam" +
                                std::to_string(in.camera) + " " +
                                std::to_string(input_.rig.cameras[in.camera].width) + "x" +
                                std::to_string(input_.rig.cameras[in.camera].height) +
                                ": a different camera, or the wrong camchain";
        if (wrong_size++ == 0) example_wrong_size = in.image_path + ": " + why;
        reject(why);
      } else if (in.camera == 1 && !options_.use_thermal) {
        reject("thermal views not used (--handeye_thermal=false)");
      } else if (pose == pose_of_stem.end()) {
        ++unmatched;
        if (example_unmatched.empty()) example_unmatched = in.stem;
        reject("no robot pose with this stem in robot_poses.csv");
      } else if (static_cast<int>(in.pixels.size()) < options_.min_points_per_view) {
        reject("only " + std::to_string(in.pixels.size()) + " board points");
      } else {
        ViewState view;
        view.input = static_cast<int>(v);
        view.camera = in.camera;
        view.points_K = in.points_K;
        view.pixels = in.pixels;
        for (size_t k = 0; k < in.pixels.size(); ++k) {
          double sigma = options_.default_corner_sigma_px;
          if (!in.sigma_px.empty() && std::isfinite(in.sigma_px[k]) && in.sigma_px[k] > 0)
            sigma = in.sigma_px[k];
          view.sigma_px.push_back(sigma);
        }
        if (!SolvePnP(*cameras_[in.camera], in, &view.T_C_K)) {
          ++pnp_failed[in.camera];
          reject("the board pose cannot be found from these points (PnP failed)");
        } else {
          ++pnp_solved[in.camera];
          auto [it, inserted] = stem_index.emplace(in.stem, static_cast<int>(stems_.size()));
          if (inserted) {
            StemState stem;
            stem.name = in.stem;
            stem.T_B_E_reported = input_.robot_poses[pose->second].T_B_E;
            stems_.push_back(stem);
          }
          view.stem = it->second;
          report.used = true;
          stems_[view.stem].views.push_back(static_cast<int>(views_.size()));
          view_report_index_.push_back(static_cast<int>(result_.views.size()));
          views_.push_back(std::move(view));
        }
      }
      result_.views.push_back(report);
    }
    if (wrong_size > 0) {
      result_.warnings.push_back(std::to_string(wrong_size) +
                                 " image(s) skipped, not of the size the camchain gives their "
                                 "camera; the first: " +
                                 example_wrong_size);
    }
    // A camera whose boards were all found but give no board pose through the camchain's model
    // (e.g. distortion coefficients that fold the image) would drop out of the solve unseen.
    for (int c = 0; c < kNumCameras; ++c) {
      if (pnp_failed[c] == 0) continue;
      const std::string cam = "cam" + std::to_string(c);
      result_.warnings.push_back(
          std::to_string(pnp_failed[c]) + " of the " +
          std::to_string(pnp_failed[c] + pnp_solved[c]) + " " + kCameraNames[c] +
          " views give no board pose through the camchain's " + cam + " model (PnP failed)" +
          (pnp_solved[c] == 0 ? ", so " + std::string(kCameraNames[c]) + " is not in the solve"
                              : "") +
          ": check " + cam + "'s intrinsics and distortion_coeffs against these images");
    }
    if (unmatched > 0 && stems_.empty()) {
      std::string example_pose =
          input_.robot_poses.empty() ? std::string("(none)") : input_.robot_poses.front().stem;
      throw HandEyeInputError("no image stem matches a robot pose (images e.g. '" +
                              example_unmatched + "', robot_poses.csv e.g. '" + example_pose +
                              "'): name each image after the stem of its robot pose row");
    }
    if (unmatched > 0) {
      result_.warnings.push_back(std::to_string(unmatched) +
                                 " image(s) have no robot pose (e.g. '" + example_unmatched +
                                 "') and were not used");
    }
    // Robot poses in file order, with or without views.
    std::map<std::string, int> stem_of_name;
    for (size_t s = 0; s < stems_.size(); ++s) stem_of_name[stems_[s].name] = static_cast<int>(s);
    std::vector<StemState> ordered;
    std::vector<int> remap(stems_.size(), -1);
    for (const io::RobotPose& pose : input_.robot_poses) {
      HandEyePoseReport report;
      report.stem = pose.stem;
      const auto it = stem_of_name.find(pose.stem);
      if (it == stem_of_name.end()) {
        report.reason = "no usable board view";
      } else {
        report.used = true;
        report.num_views = static_cast<int>(stems_[it->second].views.size());
        remap[it->second] = static_cast<int>(ordered.size());
        ordered.push_back(stems_[it->second]);
      }
      result_.poses.push_back(report);
    }
    stems_ = std::move(ordered);
    for (ViewState& view : views_) view.stem = remap[view.stem];
    if (stems_.size() < 3) {
      std::ostringstream why;
      why << stems_.size() << " robot pose" << (stems_.size() == 1 ? "" : "s")
          << " with a usable board view (" << input_.robot_poses.size() << " poses, "
          << input_.views.size() << " images); at least 3 are needed (better 10-20)";
      for (const HandEyeViewReport& r : result_.views)
        if (!r.used && !options_.quiet)
          LOG(WARNING) << (r.image_path.empty() ? r.stem : r.image_path) << ": " << r.reason;
      if (wrong_size > 0) {
        why << "; " << wrong_size << " image(s) are not of the camchain's size, e.g. "
            << example_wrong_size;
        throw HandEyeInputError(why.str());
      }
      why << ": add poses that turn the " << (eye_in_hand_ ? "flange" : "board") << " by 15-45 "
          << "degrees about at least two different axes, with the board in view";
      throw HandEyeInputError(why.str());
    }
  }

  /// A symmetric board's views numbered from the other end get the other order (their points
  /// turned by F, so that every view's K is the same frame).
  void TurnBackTurnedViews() {
    std::vector<bool> may_turn;
    for (const ViewState& view : views_) may_turn.push_back(input_.views[view.input].may_be_turned);
    if (std::find(may_turn.begin(), may_turn.end(), true) == may_turn.end()) return;
    const SE3d F = HalfTurnAboutBoardCentre(*input_.board_centre_K);
    std::vector<SE3d> T_W_H, T_C0_K;
    for (const ViewState& view : views_) {
      const SE3d& T_B_E = stems_[view.stem].T_B_E_reported;
      T_W_H.push_back(eye_in_hand_ ? T_B_E : T_B_E.inverse());
      T_C0_K.push_back(view.camera == 0 ? view.T_C_K
                                        : input_.rig.T_Ci_C0[1].inverse() * view.T_C_K);
    }
    const TurnedViews turned = FindTurnedViews(T_W_H, T_C0_K, F, may_turn);
    if (turned.too_many_views) {
      result_.warnings.push_back(
          "the corner order of the views was not checked against the robot motion (more than " +
          std::to_string(kMaxViews) +
          " views); use a 9x6-like board and give the thermal polarity");
      return;
    }
    std::string undecided, turned_names;
    for (size_t v = 0; v < views_.size(); ++v) {
      ViewState& view = views_[v];
      HandEyeViewReport& report = result_.views[view_report_index_[v]];
      if (turned.turned[v]) {
        for (Eigen::Vector3d& p : view.points_K) p = F * p;
        view.T_C_K = view.T_C_K * F;
        report.turned_180 = true;
        turned_names += (turned_names.empty() ? "" : ", ") + report.stem + " (" +
                        (view.camera == 0 ? "visible" : "thermal") + ")";
      }
      if (turned.undecided[v])
        undecided += (undecided.empty() ? "" : ", ") + report.stem + " (" +
                     (view.camera == 0 ? "visible" : "thermal") + ")";
    }
    result_.num_turned_views = turned.num_turned;
    if (turned.num_turned > 0) {
      result_.warnings.push_back(
          std::to_string(turned.num_turned) + " of " + std::to_string(views_.size()) +
          " views had the board's corners numbered from the other end and were turned back to "
          "agree with the robot motion: " +
          turned_names);
    }
    if (!undecided.empty()) {
      result_.warnings.push_back(
          "the corner order of " + undecided +
          " could not be told from the robot motion; check their residuals, or use a board with "
          "an odd number of inner corners along exactly one side and give the thermal polarity");
    }
  }

  /// Initial board pose in camera 0 and robot pose block per stem.
  void InitializeBoardPoses() {
    for (StemState& stem : stems_) {
      // Camera 0's own view when there is one, else camera 1's through T_C1_C0.
      std::optional<SE3d> T_C0_K;
      for (int v : stem.views) {
        const ViewState& view = views_[v];
        if (view.camera == 0) T_C0_K = view.T_C_K;
      }
      if (!T_C0_K) T_C0_K = input_.rig.T_Ci_C0[1].inverse() * views_[stem.views.front()].T_C_K;
      stem.T_C0_K = *T_C0_K;
      stem.P = ToBlock(stem.T_B_E_reported);
    }
  }

  void Initialize() {
    std::vector<SE3d> T_W_H, T_C_K;
    for (const StemState& stem : stems_) {
      T_W_H.push_back(eye_in_hand_ ? stem.T_B_E_reported : stem.T_B_E_reported.inverse());
      T_C_K.push_back(stem.T_C0_K);
    }
    const std::string hand = eye_in_hand_ ? "flange (E)" : "flange (E, holding the board)";
    // Eye-to-hand: the "hand" is B seen from E; its relative rotations are the flange's.
    const std::vector<std::pair<int, int>> pairs =
        SelectMotionPairs(T_W_H, options_.pairs, hand, &result_.pairs);
    result_.X_park = SolveAxXbParkMartin(T_W_H, T_C_K, pairs);
    const AxZbSolution shah = SolveAxZbShah(T_W_H, T_C_K);
    result_.X_shah = shah.X;
    result_.Z_shah = shah.Z;
    X_ = ToBlock(result_.X_park);
    Z_ = ToBlock(BoardInWorld(T_W_H, T_C_K, result_.X_park));
    if (options_.verbose) LOG(INFO) << result_.pairs.Summary();
  }

  SE3d BoardInCamera(const StemState& stem, int camera) const {
    const SE3d T_C0_K = HandEyeBoardInCamera0(eye_in_hand_, X_.data(), stem.P.data(), Z_.data());
    return camera == 0 ? T_C0_K : PoseFromBlock(E_.data()) * T_C0_K;
  }

  /// Pixel residuals of a view at the current estimate; NaN where not projectable.
  std::vector<Eigen::Vector2d> ViewResiduals(const ViewState& view) const {
    const SE3d T_C_K = BoardInCamera(stems_[view.stem], view.camera);
    std::vector<Eigen::Vector2d> r(view.pixels.size(), Eigen::Vector2d::Constant(std::nan("")));
    for (size_t k = 0; k < view.pixels.size(); ++k) {
      Eigen::Vector2d pixel;
      if (cameras_[view.camera]->Project(T_C_K * view.points_K[k], &pixel))
        r[k] = pixel - view.pixels[k];
    }
    return r;
  }

  void BuildProblem() {
    problem_ = std::make_unique<ceres::Problem>();
    num_residuals_ = 0;
    thermal_in_problem_ = false;
    const double sigma_rotation = RobotRotationSigmaDeg() * kDegToRad;
    const double sigma_translation = RobotTranslationSigmaMm() * 1e-3;
    for (StemState& stem : stems_) {
      problem_->AddResidualBlock(
          RobotPosePrior::Create(stem.T_B_E_reported, sigma_rotation, sigma_translation), nullptr,
          stem.P.data());
      num_residuals_ += 6;
    }
    for (const ViewState& view : views_) {
      const std::vector<Eigen::Vector2d> current = ViewResiduals(view);
      const bool through = view.camera == 1;
      const bool radtan = cameras_[view.camera]->model_type() == CameraModelType::kPinholeRadtan;
      double* intrinsics = intrinsics_[view.camera].data();
      StemState& stem = stems_[view.stem];
      for (size_t k = 0; k < view.pixels.size(); ++k) {
        if (!current[k].allFinite()) continue;  // not projectable at the start
        const double sigma = view.sigma_px[k] * noise_scale_[view.camera];
        ceres::CostFunction* cost;
        if (radtan) {
          using R = HandEyeCornerReprojection<PinholeRadtan>;
          cost = through ? R::CreateThroughExtrinsic(eye_in_hand_, view.points_K[k], view.pixels[k],
                                                     sigma)
                         : R::Create(eye_in_hand_, view.points_K[k], view.pixels[k], sigma);
        } else {
          using R = HandEyeCornerReprojection<PinholeEquidistant>;
          cost = through ? R::CreateThroughExtrinsic(eye_in_hand_, view.points_K[k], view.pixels[k],
                                                     sigma)
                         : R::Create(eye_in_hand_, view.points_K[k], view.pixels[k], sigma);
        }
        ceres::LossFunction* loss =
            NewRobustLoss(options_.robust_loss, options_.robust_loss_px / sigma);
        if (through) {
          problem_->AddResidualBlock(cost, loss, intrinsics, X_.data(), stem.P.data(), Z_.data(),
                                     E_.data());
          thermal_in_problem_ = true;
        } else {
          problem_->AddResidualBlock(cost, loss, intrinsics, X_.data(), stem.P.data(), Z_.data());
        }
        num_residuals_ += 2;
      }
    }
    if (!problem_->HasParameterBlock(X_.data()))
      throw HandEyeInputError(
          "no board corner projects into its camera at the closed-form solution: the robot poses "
          "and the images do not describe one rig (check the stems, the units and --setup)");
    for (int c = 0; c < kNumCameras; ++c)
      if (cameras_[c] && problem_->HasParameterBlock(intrinsics_[c].data()))
        problem_->SetParameterBlockConstant(intrinsics_[c].data());
    problem_->SetManifold(X_.data(), NewPoseManifold());
    problem_->SetManifold(Z_.data(), NewPoseManifold());
    num_parameters_ = 12;
    for (StemState& stem : stems_) {
      problem_->SetManifold(stem.P.data(), NewPoseManifold());
      num_parameters_ += 6;
    }
    if (thermal_in_problem_) {
      problem_->SetManifold(E_.data(), NewPoseManifold());
      if (options_.refine_extrinsic) {
        num_parameters_ += 6;
      } else {
        problem_->SetParameterBlockConstant(E_.data());
      }
    }
  }

  void SolveOnce() {
    BuildProblem();
    ceres::Solver::Options solver_options;
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;  // robot poses are eliminated
    solver_options.max_num_iterations = options_.max_iterations;
    solver_options.function_tolerance = 1e-12;
    solver_options.gradient_tolerance = 1e-12;
    solver_options.parameter_tolerance = 1e-12;
    solver_options.num_threads = options_.num_threads;
    if (options_.quiet) solver_options.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, problem_.get(), &summary);
    if (summary.termination_type == ceres::FAILURE)
      throw HandEyeInputError("the hand-eye solve failed: " + summary.message);
    if (options_.verbose) LOG(INFO) << summary.BriefReport();
    final_cost_ = summary.final_cost;
  }

  void SolveWithNoiseEstimation() {
    // Robot and pixel weights trade off against each other: give them more rounds to settle.
    const int rounds = options_.estimate_robot_noise ? std::max(20, options_.max_noise_rounds)
                                                     : std::max(1, options_.max_noise_rounds);
    for (int round = 0; round < rounds; ++round) {
      SolveOnce();
      // Re-weighting cannot bring a misfit by several times the limit back (CheckFit).
      if (round == 0 && options_.max_median_view_rms_px > 0 &&
          MeasureFit().median_view_rms_px > 4 * options_.max_median_view_rms_px)
        return;
      if (!options_.estimate_noise) return;
      std::array<double, kNumCameras> sum = {0.0, 0.0};
      std::array<int, kNumCameras> count = {0, 0};
      for (const ViewState& view : views_) {
        if (view.camera == 1 && !thermal_in_problem_) continue;
        const auto r = ViewResiduals(view);
        for (size_t k = 0; k < r.size(); ++k) {
          if (!r[k].allFinite()) continue;
          sum[view.camera] += (r[k] / (view.sigma_px[k] * noise_scale_[view.camera])).squaredNorm();
          count[view.camera] += 2;
        }
      }
      double redundancy =
          std::max(1e-6, static_cast<double>(num_residuals_ - num_parameters_) / num_residuals_);
      bool changed = false;
      if (options_.estimate_robot_noise) {
        const RobotVariance robot = EstimateRobotVariance();
        // The rest of the total redundancy (residuals - parameters) is the pixels'.
        const int pixel_residuals = count[0] + count[1];
        const double pixel_redundancy =
            num_residuals_ - num_parameters_ - robot.redundancy[0] - robot.redundancy[1];
        if (pixel_residuals > 0 && pixel_redundancy > 0)
          redundancy = pixel_redundancy / pixel_residuals;
        // Up from the given sigmas only: they are what the robot does at best. Where the
        // images fix a pose component no better than the robot (the translation along the
        // optical axes, typically), its redundancy is small and a downward estimate can run
        // away to zero, each smaller sigma absorbing more of its own residual.
        for (int g = 0; g < 2; ++g) {
          if (!(robot.factor[g] > 0) || !std::isfinite(robot.factor[g])) continue;
          const double scale = std::max(1.0, robot_noise_scale_[g] * robot.factor[g]);
          if (std::abs(scale / robot_noise_scale_[g] - 1.0) > 0.02) changed = true;
          robot_noise_scale_[g] = scale;
        }
      }
      for (int c = 0; c < kNumCameras; ++c) {
        if (count[c] == 0) continue;
        const double factor = std::sqrt(sum[c] / (count[c] * redundancy));
        if (!(factor > 0) || !std::isfinite(factor)) continue;
        if (std::abs(factor - 1.0) > 0.02) changed = true;
        noise_scale_[c] *= factor;
      }
      if (!changed) return;
    }
    // The rounds ran out with the weights still moving: solve once more with the last ones, so
    // that the solution, its covariance and the reported sigmas agree, and say so.
    if (options_.estimate_noise && rounds > 1) {
      SolveOnce();
      noise_unsettled_rounds_ = rounds;
    }
  }

  double RobotRotationSigmaDeg() const {
    return options_.robot_rotation_sigma_deg * robot_noise_scale_[0];
  }
  double RobotTranslationSigmaMm() const {
    return options_.robot_translation_sigma_mm * robot_noise_scale_[1];
  }

  /// For the robot-prior rows, rotation and translation: factor = sqrt(sum of their squared
  /// whitened residuals / their redundancy), 1 when the robot sigmas match how far the solution
  /// moves the reported poses. The redundancy of pose i's rows is 3 - tr(H) over them, H = J
  /// Cov(P_i) J^T its leverage (how much of the rows the parameters absorb), so the estimate is
  /// unbiased whether the images or the robot fix the poses (variance components, Foerstner
  /// 1979). NaN when the covariance of the poses cannot be computed.
  struct RobotVariance {
    std::array<double, 2> factor;
    std::array<double, 2> redundancy;
  };
  RobotVariance EstimateRobotVariance() const {
    constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
    const RobotVariance unknown{{kNaN, kNaN}, {0.0, 0.0}};
    ceres::Covariance::Options covariance_options;
    covariance_options.num_threads = options_.num_threads;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (const StemState& stem : stems_) blocks.emplace_back(stem.P.data(), stem.P.data());
    if (!covariance.Compute(blocks, problem_.get())) return unknown;
    const double sigma_rotation = RobotRotationSigmaDeg() * kDegToRad;
    const double sigma_translation = RobotTranslationSigmaMm() * 1e-3;
    std::array<double, 2> sum = {0.0, 0.0};
    RobotVariance v{{0.0, 0.0}, {0.0, 0.0}};
    for (const StemState& stem : stems_) {
      std::unique_ptr<ceres::CostFunction> prior(
          RobotPosePrior::Create(stem.T_B_E_reported, sigma_rotation, sigma_translation));
      Eigen::Matrix<double, 6, 1> r;
      Eigen::Matrix<double, 6, kPoseBlockSize, Eigen::RowMajor> J;
      const double* parameters[] = {stem.P.data()};
      double* jacobians[] = {J.data()};
      if (!prior->Evaluate(parameters, r.data(), jacobians)) return unknown;
      Eigen::Matrix<double, kPoseBlockSize, kPoseBlockSize, Eigen::RowMajor> C;
      covariance.GetCovarianceBlock(stem.P.data(), stem.P.data(), C.data());
      const Eigen::Matrix<double, 6, 6> H = J * C * J.transpose();
      for (int g = 0; g < 2; ++g) {
        sum[g] += r.segment<3>(3 * g).squaredNorm();
        v.redundancy[g] += 3.0 - H.diagonal().segment<3>(3 * g).sum();
      }
    }
    for (int g = 0; g < 2; ++g)
      v.factor[g] = v.redundancy[g] > 0.5 ? std::sqrt(sum[g] / v.redundancy[g]) : kNaN;
    return v;
  }

  static double Median(std::vector<double> values) {
    if (values.empty()) return 0.0;
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    return values[values.size() / 2];
  }

  /// Thermal views given to the solve (in it or not: their corners may not project).
  int NumThermalViews() const {
    return static_cast<int>(std::count_if(views_.begin(), views_.end(),
                                          [](const ViewState& v) { return v.camera == 1; }));
  }

  /// The thermal views' own median fits within `limit` px, or there are too few to judge.
  bool ThermalViewsFit(const HandEyeFit& fit, double limit) const {
    return !thermal_in_problem_ || fit.num_camera_views[1] < kMinThermalViewsJudged ||
           fit.median_camera_view_rms_px[1] <= limit;
  }

  HandEyeFit MeasureFit() const {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    std::vector<double> all, rotation_deg, translation_mm;
    std::array<std::vector<double>, kNumCameras> by_camera;
    for (const ViewState& view : views_) {
      if (view.camera == 1 && !thermal_in_problem_) continue;
      double sum = 0.0;
      size_t n = 0;
      for (const Eigen::Vector2d& e : ViewResiduals(view)) {
        if (!e.allFinite()) continue;
        sum += e.squaredNorm();
        ++n;
      }
      const double rms = n > 0 && 10 * n >= 9 * view.pixels.size() ? std::sqrt(sum / n) : kInf;
      all.push_back(rms);
      by_camera[view.camera].push_back(rms);
    }
    for (const StemState& stem : stems_) {
      const auto [angle, distance] =
          PoseDistance(stem.T_B_E_reported, PoseFromBlock(stem.P.data()));
      rotation_deg.push_back(angle * kRadToDeg);
      translation_mm.push_back(distance * 1e3);
    }
    HandEyeFit fit;
    fit.median_view_rms_px = all.empty() ? kInf : Median(all);
    for (int c = 0; c < kNumCameras; ++c)
      fit.median_camera_view_rms_px[c] = by_camera[c].empty() ? 0.0 : Median(by_camera[c]);
    fit.num_camera_views = {static_cast<int>(by_camera[0].size()),
                            static_cast<int>(by_camera[1].size())};
    fit.median_robot_correction_deg = Median(rotation_deg);
    fit.median_robot_correction_mm = Median(translation_mm);
    return fit;
  }

  /// The median view rather than the RMS: a few bad poses are the robust loss's and the
  /// per-pose report's business; a misfit of most views is a misread input. The robot
  /// corrections too: with loose robot sigmas the solver moves the poses instead of the pixels.
  void CheckFit() const {
    if (!(options_.max_median_view_rms_px > 0)) return;
    const int thermal_views = NumThermalViews();
    const HandEyeFit fit = MeasureFit();
    const bool thermal_fits = ThermalViewsFit(fit, options_.max_median_view_rms_px);
    if (fit.Fits(options_) && thermal_fits) {
      if (thermal_views > 0 && !thermal_in_problem_) {
        // Not one thermal corner lands in the thermal image through T_C1_C0: without this check
        // the thermal views would silently drop out and T_H_C1 be X T_C1_C0^-1 of a wrong T_C1_C0.
        const SE3d E = PoseFromBlock(E_.data());
        throw HandEyeFitError(
            "none of the " + std::to_string(thermal_views) +
            " thermal views' corners projects into the thermal image through the camchain's "
            "T_C1_C0 (translation " +
            io::FormatFixed(E.translation().norm(), 3) +
            " m; a rig's cameras are centimetres apart) while the visible views place the board: "
            "T_C1_C0 or the thermal intrinsics do not belong to this rig (translations in "
            "millimetres, or T_C0_C1 given for T_C1_C0?). Recalibrate the pair, or leave the "
            "thermal views out with --handeye_thermal=false. (--handeye_max_rms_px 0 writes the "
            "solution anyway.)");
      }
      return;
    }
    if (thermal_in_problem_) {
      // The visible views alone fit: the thermal camera's calibration is what does not.
      HandEyeOptions visible = options_;
      visible.use_thermal = false;
      visible.estimate_noise = false;
      visible.quiet = true;
      visible.max_median_view_rms_px = 0.0;
      bool visible_fits = false;
      try {
        visible_fits = HandEyeProblem(input_, visible).QuickFit().Fits(options_);
      } catch (const HandEyeInputError&) {
      }
      if (visible_fits) {
        throw HandEyeFitError(
            "the thermal views do not fit: the median thermal view is off by " +
            io::FormatFixed(fit.median_camera_view_rms_px[1], 2) + " px" +
            (fit.median_view_rms_px > options_.max_median_view_rms_px
                 ? " (the median of all views " + io::FormatFixed(fit.median_view_rms_px, 2) +
                       " px)"
                 : std::string()) +
            ", while the visible views alone fit. The camchain's T_C1_C0 or thermal "
            "intrinsics do not match this rig: recalibrate the pair" +
            std::string(options_.refine_extrinsic
                            ? ""
                            : ", or refine T_C1_C0 here with --handeye_refine_extrinsic") +
            " (or leave the thermal views out with --handeye_thermal=false). "
            "(--handeye_max_rms_px 0 writes the solution anyway.)");
      }
    }
    throw HandEyeFitError(ExplainHandEyeMisfit(input_, options_, fit));
  }

  void ComputeCovariance() {
    ceres::Covariance::Options covariance_options;
    covariance_options.num_threads = options_.num_threads;
    ceres::Covariance covariance(covariance_options);
    const bool refined = thermal_in_problem_ && options_.refine_extrinsic;
    std::vector<std::pair<const double*, const double*>> blocks = {
        {X_.data(), X_.data()}, {Z_.data(), Z_.data()}, {X_.data(), Z_.data()}};
    if (refined) {
      blocks.emplace_back(E_.data(), E_.data());
      blocks.emplace_back(X_.data(), E_.data());
    }
    if (!covariance.Compute(blocks, problem_.get())) {
      throw HandEyeInputError(
          "the hand-eye covariance is singular: the poses do not determine every parameter. Add "
          "poses that turn the flange by 15-45 degrees about two or three different axes");
    }
    const auto get = [&](const double* a, const double* b) {
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> C;
      covariance.GetCovarianceBlockInTangentSpace(a, b, C.data());
      return Mat6(C);
    };
    // The pose tangent is [phi; p] (pose_block.h): the covariances need no conversion.
    C_xx_ = get(X_.data(), X_.data());
    C_zz_ = get(Z_.data(), Z_.data());
    if (refined) {
      C_ee_ = get(E_.data(), E_.data());
      C_xe_ = get(X_.data(), E_.data());
    }
    result_.extrinsic_refined = refined;
    if (options_.consider_calibration_uncertainty) AddCalibrationUncertainty();
  }

  /// A held parameter block with a known covariance (in its tangent space) and where it sits in
  /// the joint covariance: rows [joint_offset, +to_tangent.cols()), mapped by to_tangent.
  struct ConsideredBlock {
    double* block;
    Eigen::MatrixXd covariance;
    std::string name;
    Eigen::Index joint_offset = 0;
    Eigen::MatrixXd to_tangent;
  };

  /// Consider covariance: the held intrinsics and T_C1_C0 are not estimated, but an error dc in
  /// them moves the estimate x (every estimated block, robot poses included) by
  /// dx = -A^-1 B dc, with A = J_x^T J_x and B = J_x^T J_c at the solution; so
  /// Cov(x) = A^-1 + G C_c G^T and Cov(x, c) = G C_c, G = -A^-1 B. With the camchain's joint
  /// covariance C_c has the cross-covariances of its cameras' intrinsics and T_C1_C0 (they are
  /// estimated together and correlated); without, the blocks are taken as independent.
  void AddCalibrationUncertainty() {
    const CalibrationUncertainty& u = input_.calibration_uncertainty;
    // The joint covariance is laid out over both cameras' intrinsics and T_C1_C0.
    const bool joint = u.joint.size() > 0 && u.intrinsics[0].size() > 0 &&
                       u.intrinsics[1].size() > 0 && u.T_C1_C0 &&
                       u.joint.rows() == u.intrinsics[0].rows() + u.intrinsics[1].rows() + 6 &&
                       u.joint.cols() == u.joint.rows();
    std::vector<ConsideredBlock> considered;
    for (int c = 0; c < kNumCameras; ++c) {
      if (u.intrinsics[c].size() == 0 || !problem_->HasParameterBlock(intrinsics_[c].data()))
        continue;  // not known, or the camera's views are not in the problem
      const Eigen::Index n = u.intrinsics[c].rows();
      // A radtan4 camera's k3 stays exact (0): the tangent pads the camchain's entries.
      Eigen::MatrixXd T = Eigen::MatrixXd::Zero(intrinsics_[c].size(), n);
      T.topRows(n).setIdentity();
      considered.push_back({intrinsics_[c].data(), T * u.intrinsics[c] * T.transpose(),
                            "cam" + std::to_string(c) + " intrinsics",
                            c == 0 ? 0 : u.intrinsics[0].rows(), T});
    }
    const Eigen::Index joint_extrinsic = joint ? u.joint.rows() - 6 : 0;
    // No thermal view in the solve: T_H_C1 = X T_C1_C0^-1, correlated only through the joint
    // covariance (below).
    const bool unlinked_extrinsic = result_.has_camera1 && !thermal_in_problem_ && u.T_C1_C0;
    if (unlinked_extrinsic) {
      C_ee_ = *u.T_C1_C0;
      C_xe_.setZero();
    }
    const bool held_extrinsic = thermal_in_problem_ && !options_.refine_extrinsic && u.T_C1_C0;
    if (held_extrinsic) {
      considered.push_back(
          {E_.data(), *u.T_C1_C0, "T_C1_C0", joint_extrinsic, Eigen::MatrixXd::Identity(6, 6)});
    }
    if (considered.empty()) {
      if (unlinked_extrinsic) result_.considered.push_back("T_C1_C0");
      return;
    }

    // Jacobian over the estimated blocks, then the considered ones (made variable for it).
    ceres::Problem::EvaluateOptions eo;
    eo.apply_loss_function = true;
    eo.num_threads = options_.num_threads;
    eo.parameter_blocks = {X_.data(), Z_.data()};
    const bool refined = thermal_in_problem_ && options_.refine_extrinsic;
    if (refined) eo.parameter_blocks.push_back(E_.data());
    for (StemState& stem : stems_) eo.parameter_blocks.push_back(stem.P.data());
    const int num_estimated = 12 + (refined ? 6 : 0) + 6 * static_cast<int>(stems_.size());
    int num_considered = 0;
    for (const ConsideredBlock& b : considered) {
      eo.parameter_blocks.push_back(b.block);
      problem_->SetParameterBlockVariable(b.block);
      num_considered += static_cast<int>(b.covariance.rows());
    }
    ceres::CRSMatrix crs;
    const bool evaluated = problem_->Evaluate(eo, nullptr, nullptr, nullptr, &crs);
    for (const ConsideredBlock& b : considered) problem_->SetParameterBlockConstant(b.block);
    if (!evaluated || crs.num_cols != num_estimated + num_considered) {
      result_.warnings.push_back(
          "the calibration's uncertainty could not be added to the covariances");
      return;
    }
    // Sparse: a large set (100 poses x 2 cameras x 500 corners) has 200k rows.
    const Eigen::SparseMatrix<double> J = SparseFromCrs(crs);
    const Eigen::SparseMatrix<double> Jx = J.leftCols(num_estimated);
    const Eigen::SparseMatrix<double> Jc = J.rightCols(num_considered);
    const Eigen::MatrixXd A = Eigen::MatrixXd(Jx.transpose() * Jx);
    const Eigen::MatrixXd B = Eigen::MatrixXd(Jx.transpose() * Jc);
    const Eigen::MatrixXd G = -A.ldlt().solve(B);
    Eigen::MatrixXd Cc = Eigen::MatrixXd::Zero(num_considered, num_considered);
    Eigen::MatrixXd C_c_e = Eigen::MatrixXd::Zero(num_considered, 6);  // Cov(c, T_C1_C0 [phi; p])
    for (size_t a = 0, row = 0; a < considered.size(); ++a) {
      const ConsideredBlock& ba = considered[a];
      const Eigen::Index na = ba.covariance.rows();
      for (size_t b = 0, col = 0; b < considered.size(); ++b) {
        const ConsideredBlock& bb = considered[b];
        const Eigen::Index nb = bb.covariance.rows();
        if (a == b) {
          Cc.block(row, col, na, nb) = ba.covariance;
        } else if (joint) {
          Cc.block(row, col, na, nb) = ba.to_tangent *
                                       u.joint.block(ba.joint_offset, bb.joint_offset,
                                                     ba.to_tangent.cols(), bb.to_tangent.cols()) *
                                       bb.to_tangent.transpose();
        }
        col += nb;
      }
      if (joint)
        C_c_e.middleRows(row, na) = ba.to_tangent * u.joint.block(ba.joint_offset, joint_extrinsic,
                                                                  ba.to_tangent.cols(), 6);
      row += na;
    }
    const Eigen::MatrixXd GC = G * Cc;
    const Eigen::MatrixXd added = GC * G.transpose();
    C_xx_ += added.block<6, 6>(0, 0);
    C_zz_ += added.block<6, 6>(6, 6);
    if (refined) {
      C_ee_ += added.block<6, 6>(12, 12);
      C_xe_ += added.block<6, 6>(0, 12);
    }
    if (held_extrinsic) {
      // The held T_C1_C0 is the last considered block: its own covariance, and its correlation
      // with X through the thermal views, enter the chained T_H_C1.
      C_ee_ = *u.T_C1_C0;
      C_xe_ = GC.block<6, 6>(0, num_considered - 6);
    } else if (unlinked_extrinsic && joint) {
      // X moves with the considered intrinsics, which are correlated with T_C1_C0.
      C_xe_ = G.topRows<6>() * C_c_e;
    }
    C_xx_ = 0.5 * (C_xx_ + C_xx_.transpose());
    C_zz_ = 0.5 * (C_zz_ + C_zz_.transpose());
    C_ee_ = 0.5 * (C_ee_ + C_ee_.transpose());
    for (const ConsideredBlock& b : considered) result_.considered.push_back(b.name);
    if (unlinked_extrinsic) result_.considered.push_back("T_C1_C0");
    if (joint && result_.considered.size() > 1) result_.considered.push_back("their correlations");
  }

  /// Covariance of T_H_C1 = X * E^-1 by a numerical Jacobian of the composition.
  Mat6 ChainedCovariance(const SE3d& X, const SE3d& E) const {
    const SE3d out = X * E.inverse();
    Eigen::Matrix<double, 6, 12> J;
    constexpr double h = 1e-6;
    for (int k = 0; k < 12; ++k) {
      Eigen::Matrix<double, 6, 1> d = Eigen::Matrix<double, 6, 1>::Zero();
      d[k % 6] = h;
      const SE3d plus = k < 6 ? Perturb(X, d) * E.inverse() : X * Perturb(E, d).inverse();
      const SE3d minus = k < 6 ? Perturb(X, -d) * E.inverse() : X * Perturb(E, -d).inverse();
      J.col(k) = (Difference(out, plus) - Difference(out, minus)) / (2 * h);
    }
    Eigen::Matrix<double, 12, 12> C = Eigen::Matrix<double, 12, 12>::Zero();
    C.topLeftCorner<6, 6>() = C_xx_;
    C.bottomRightCorner<6, 6>() = C_ee_;
    C.topRightCorner<6, 6>() = C_xe_;
    C.bottomLeftCorner<6, 6>() = C_xe_.transpose();
    return J * C * J.transpose();
  }

  void FillResult() {
    const SE3d X = PoseFromBlock(X_.data());
    const SE3d E = PoseFromBlock(E_.data());
    result_.camera0.T = X;
    result_.camera0.SetCovariance(C_xx_);
    result_.board.T = PoseFromBlock(Z_.data());
    result_.board.SetCovariance(C_zz_);
    result_.thermal_used = thermal_in_problem_;
    if (result_.has_camera1) {
      result_.T_C1_C0 = E;
      result_.extrinsic.T = E;
      result_.extrinsic.SetCovariance(C_ee_);
      result_.camera1.T = X * E.inverse();
      result_.camera1.SetCovariance(ChainedCovariance(X, E));
    }
    result_.num_residuals = num_residuals_;
    result_.num_parameters = num_parameters_;
    result_.final_cost = final_cost_;
    std::array<double, kNumCameras> sum = {0.0, 0.0};
    std::vector<double> stem_sum(stems_.size(), 0.0);
    std::vector<int> stem_count(stems_.size(), 0);
    for (size_t v = 0; v < views_.size(); ++v) {
      const ViewState& view = views_[v];
      HandEyeViewReport& report = result_.views[view_report_index_[v]];
      const auto r = ViewResiduals(view);
      double s = 0.0, worst = 0.0;
      int n = 0;
      for (const Eigen::Vector2d& e : r) {
        if (!e.allFinite()) continue;
        s += e.squaredNorm();
        worst = std::max(worst, e.norm());
        ++n;
      }
      report.rms_px = n > 0 ? std::sqrt(s / n) : 0.0;
      report.max_px = worst;
      if (view.camera == 1 && !thermal_in_problem_) continue;
      sum[view.camera] += s;
      result_.num_points[view.camera] += n;
      stem_sum[view.stem] += s;
      stem_count[view.stem] += n;
    }
    const double redundancy =
        std::max(1e-6, static_cast<double>(num_residuals_ - num_parameters_) / num_residuals_);
    for (int c = 0; c < kNumCameras; ++c) {
      if (result_.num_points[c] == 0) continue;
      result_.rms_px[c] = std::sqrt(sum[c] / result_.num_points[c]);
      result_.noise_sigma_px[c] = std::sqrt(sum[c] / (2.0 * result_.num_points[c] * redundancy));
    }
    std::map<std::string, int> stem_of_name;
    double sum_rotation = 0.0, sum_translation = 0.0;
    for (size_t s = 0; s < stems_.size(); ++s) {
      const StemState& stem = stems_[s];
      const SE3d estimated = PoseFromBlock(stem.P.data());
      result_.robot_poses[stem.name] = estimated;
      stem_of_name[stem.name] = static_cast<int>(s);
      const auto [angle, distance] = PoseDistance(stem.T_B_E_reported, estimated);
      sum_rotation += std::pow(angle * kRadToDeg, 2);
      sum_translation += std::pow(distance * 1e3, 2);
    }
    result_.num_poses_used = static_cast<int>(stems_.size());
    result_.robot_rotation_rms_deg = std::sqrt(sum_rotation / stems_.size());
    result_.robot_translation_rms_mm = std::sqrt(sum_translation / stems_.size());
    result_.robot_rotation_sigma_deg = RobotRotationSigmaDeg();
    result_.robot_translation_sigma_mm = RobotTranslationSigmaMm();
    result_.robot_sigmas_estimated = options_.estimate_noise && options_.estimate_robot_noise;
    result_.robot_variance_factor = EstimateRobotVariance().factor;
    if (noise_unsettled_rounds_ > 0)
      result_.warnings.push_back(
          std::string(result_.robot_sigmas_estimated ? "the pixel and robot noise estimates"
                                                     : "the pixel noise estimates") +
          " had not settled (to 2%) after " + std::to_string(noise_unsettled_rounds_) +
          " rounds: the sigmas are those of the last round; few poses, or robot sigmas far off, "
          "can cause it");
    // The thermal views fit within the check's limit but far worse than the visible ones (median
    // views: one bad view is the robust loss's business): the held T_C1_C0 or thermal intrinsics
    // are off, and T_H_C1's sigma, which takes them as given (or as the camchain's sigmas say),
    // does not show it. Real pairs fit within a few times.
    const HandEyeFit fit = MeasureFit();
    if (thermal_in_problem_ && !options_.refine_extrinsic &&
        fit.num_camera_views[0] >= kMinThermalViewsJudged &&
        fit.num_camera_views[1] >= kMinThermalViewsJudged &&
        fit.median_camera_view_rms_px[1] >
            std::max(kThermalMisfitFloorPx, kThermalMisfitRatio * fit.median_camera_view_rms_px[0]))
      result_.warnings.push_back(
          "the thermal views fit to " + io::FormatFixed(fit.median_camera_view_rms_px[1], 2) +
          " px (median view), the visible ones to " +
          io::FormatFixed(fit.median_camera_view_rms_px[0], 2) +
          " px: the camchain's T_C1_C0 or thermal intrinsics do not match this rig well, and "
          "T_H_C1 and its sigma inherit that. Recalibrate the pair, or refine T_C1_C0 here with "
          "--handeye_refine_extrinsic");
    // The fit check off (--handeye_max_rms_px 0): written anyway, but not without saying so.
    HandEyeOptions default_limits = options_;
    default_limits.max_median_view_rms_px = HandEyeOptions{}.max_median_view_rms_px;
    if (!(options_.max_median_view_rms_px > 0) &&
        !(fit.Fits(default_limits) && ThermalViewsFit(fit, default_limits.max_median_view_rms_px)))
      result_.warnings.push_back(
          "the solution does not fit the images (median view off by " +
          io::FormatFixed(fit.median_view_rms_px, 2) + " px" +
          (thermal_in_problem_ ? ", median thermal view " +
                                     io::FormatFixed(fit.median_camera_view_rms_px[1], 2) + " px"
                               : std::string()) +
          ", robot corrections " + io::FormatFixed(fit.median_robot_correction_deg, 2) + " deg / " +
          io::FormatFixed(fit.median_robot_correction_mm, 1) +
          " mm at the median): the default check would have refused it; --handeye_max_rms_px 0 "
          "wrote it anyway");
    // Thermal views none of which entered the solve (only with the fit check off: it refuses
    // that): T_H_C1 is X T_C1_C0^-1 of a T_C1_C0 the images did not confirm.
    const int thermal_views = NumThermalViews();
    if (thermal_views > 0 && !thermal_in_problem_)
      result_.warnings.push_back(
          "none of the " + std::to_string(thermal_views) +
          " thermal views' corners projects through the camchain's T_C1_C0: the thermal views "
          "are left out, and T_H_C1 is X T_C1_C0^-1 of a T_C1_C0 they do not confirm");
    // Held sigmas the robot does not meet: its error goes into the camera chain and the
    // covariance, scaled by the pixels' noise alone, is too small. sqrt(chi2/dof) stays below
    // 2.4 at 99.9% from 3 dof up, so 3 is a misfit, not chance.
    if (!result_.robot_sigmas_estimated) {
      const std::array<double, 2>& f = result_.robot_variance_factor;
      const auto factor = [](double x) {
        return std::isfinite(x) ? io::FormatFixed(x, 1) + "x" : std::string("(not computable)");
      };
      if (f[0] > 3 || f[1] > 3)
        result_.warnings.push_back(
            "the solution moves the robot's poses by " + factor(f[0]) + " / " + factor(f[1]) +
            " what --handeye_robot_sigma_deg " + io::FormatFixed(RobotRotationSigmaDeg(), 3) +
            " / --handeye_robot_sigma_mm " + io::FormatFixed(RobotTranslationSigmaMm(), 2) +
            " allow: the robot is less accurate than that, its error is forced into the "
            "camera chain, and the sigmas of this result are too small. Leave both flags out "
            "to estimate the robot's sigmas from the data, or give larger ones");
    }
    for (HandEyePoseReport& report : result_.poses) {
      const auto it = stem_of_name.find(report.stem);
      if (it == stem_of_name.end()) continue;
      const int s = it->second;
      const auto [angle, distance] =
          PoseDistance(stems_[s].T_B_E_reported, PoseFromBlock(stems_[s].P.data()));
      report.robot_correction_deg = angle * kRadToDeg;
      report.robot_correction_mm = distance * 1e3;
      report.rms_px = stem_count[s] > 0 ? std::sqrt(stem_sum[s] / stem_count[s]) : 0.0;
    }
    if (stems_.size() < 5)
      result_.warnings.push_back(
          "only " + std::to_string(stems_.size()) +
          " poses: a wrong --setup or inverted robot poses can fit so few as well as the right "
          "ones; 10-20 poses turning the flange about different axes tell them apart");
    // Poses whose robot correction is far beyond the prior: the robot report (or the stem) is
    // suspect.
    for (const HandEyePoseReport& report : result_.poses) {
      if (!report.used) continue;
      if (report.robot_correction_deg > 5 * std::sqrt(3.0) * RobotRotationSigmaDeg() ||
          report.robot_correction_mm > 5 * std::sqrt(3.0) * RobotTranslationSigmaMm()) {
        result_.warnings.push_back(
            "pose '" + report.stem + "': the solution moves the robot's pose by " +
            io::FormatFixed(report.robot_correction_deg, 3) + " deg / " +
            io::FormatFixed(report.robot_correction_mm, 2) +
            " mm, far beyond its sigmas: check this pose (or raise --handeye_robot_sigma_*)");
      }
    }
  }

  const HandEyeInput& input_;
  const HandEyeOptions options_;
  const bool eye_in_hand_;
  HandEyeResult result_;
  std::array<std::optional<Camera>, kNumCameras> cameras_;
  std::array<std::vector<double>, kNumCameras> intrinsics_;
  std::vector<ViewState> views_;
  std::vector<int> view_report_index_;
  std::vector<StemState> stems_;
  Block X_{}, Z_{}, E_ = ToBlock(SE3d());
  std::array<double, kNumCameras> noise_scale_ = {1.0, 1.0};
  /// Scale of the robot sigmas (rotation, translation) from HandEyeOptions::estimate_robot_noise.
  std::array<double, 2> robot_noise_scale_ = {1.0, 1.0};
  /// The noise weights had not settled (2%) after this many rounds; 0 when they had.
  int noise_unsettled_rounds_ = 0;
  std::unique_ptr<ceres::Problem> problem_;
  bool thermal_in_problem_ = false;
  int num_residuals_ = 0;
  int num_parameters_ = 0;
  double final_cost_ = 0.0;
  Mat6 C_xx_ = Mat6::Zero(), C_zz_ = Mat6::Zero(), C_ee_ = Mat6::Zero(), C_xe_ = Mat6::Zero();
};

}  // namespace

namespace {

/// An n x n covariance from a camchain list key (row-major), checked.
Eigen::MatrixXd CovarianceFromList(const std::vector<double>& values, Eigen::Index n,
                                   const std::string& key, const std::filesystem::path& file) {
  const auto fail = [&](const std::string& problem) {
    throw io::InputError(file, 0, key + ": " + problem,
                         "write the covariance `dualspec calibrate` gives, or remove the key to "
                         "take the calibration as exact");
  };
  if (static_cast<Eigen::Index>(values.size()) != n * n)
    fail("expected " + std::to_string(n * n) + " values (" + std::to_string(n) + " x " +
         std::to_string(n) + ", row-major), found " + std::to_string(values.size()));
  Eigen::MatrixXd C(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) C(i, j) = values[static_cast<size_t>(i * n + j)];
  if (!C.allFinite()) fail("non-finite values");
  const double scale = std::max(C.diagonal().cwiseAbs().maxCoeff(), 1e-300);
  if ((C - C.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) fail("not symmetric");
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(C);
  if (eig.eigenvalues().minCoeff() < -1e-9 * scale) fail("not positive semi-definite");
  return 0.5 * (C + C.transpose());
}

}  // namespace

CalibrationUncertainty CalibrationUncertaintyFromCamchain(const io::Camchain& camchain,
                                                          const std::filesystem::path& file) {
  CalibrationUncertainty u;
  const size_t cameras = std::min<size_t>(camchain.rig.cameras.size(), kNumCameras);
  for (size_t c = 0; c < cameras && c < camchain.extras.size(); ++c) {
    const auto& lists = camchain.extras[c].lists;
    const std::string cam = "cam" + std::to_string(c);
    if (const auto it = lists.find("intrinsics_covariance"); it != lists.end())
      u.intrinsics[c] = CovarianceFromList(it->second, camchain.rig.cameras[c].params.size(),
                                           cam + ".intrinsics_covariance", file);
    if (c == 1) {
      if (const auto it = lists.find("T_cn_cnm1_covariance"); it != lists.end())
        u.T_C1_C0 = Mat6(CovarianceFromList(it->second, 6, cam + ".T_cn_cnm1_covariance", file));
      const auto it = lists.find("joint_covariance");
      if (it != lists.end() && u.intrinsics[0].size() > 0 && u.intrinsics[1].size() > 0 &&
          u.T_C1_C0) {
        const Eigen::Index n = u.intrinsics[0].rows() + u.intrinsics[1].rows() + 6;
        u.joint = CovarianceFromList(it->second, n, cam + ".joint_covariance", file);
      }
    }
  }
  return u;
}

void TransformEstimate::SetCovariance(const Eigen::Matrix<double, 6, 6>& c) {
  covariance = c;
  const Eigen::Matrix<double, 6, 1> sigma = c.diagonal().cwiseMax(0.0).cwiseSqrt();
  rotation_sigma_deg = sigma.head<3>() * kRadToDeg;
  translation_sigma_mm = sigma.tail<3>() * 1e3;
}

std::string ToString(HandEyeSetup setup) {
  return setup == HandEyeSetup::kEyeInHand ? "eye_in_hand" : "eye_to_hand";
}

bool ParseHandEyeSetup(const std::string& name, HandEyeSetup* setup) {
  if (name == "eye_in_hand") {
    *setup = HandEyeSetup::kEyeInHand;
  } else if (name == "eye_to_hand") {
    *setup = HandEyeSetup::kEyeToHand;
  } else {
    return false;
  }
  return true;
}

Eigen::Vector3d BoardCentre(const CheckerboardSpec& board) {
  const std::vector<Eigen::Vector3d> corners = board.CornersInBoard();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& c : corners) sum += c;
  return sum / static_cast<double>(corners.size());
}

std::vector<HandEyeView> ViewsFromDetections(const std::vector<BoardObservation>& observations,
                                             const CheckerboardSpec& board) {
  const std::vector<Eigen::Vector3d> corners_K = board.CornersInBoard();
  std::vector<HandEyeView> views;
  for (const BoardObservation& obs : observations) {
    HandEyeView view;
    view.stem = obs.stem;
    view.camera = obs.camera;
    view.image_path = obs.image_path;
    view.image_width = obs.image_width;
    view.image_height = obs.image_height;
    if (!obs.found) {
      view.reason = obs.reason.empty() ? "board not found" : obs.reason;
    } else if (obs.corners.size() != corners_K.size()) {
      view.reason = std::to_string(obs.corners.size()) + " corners, the board has " +
                    std::to_string(corners_K.size()) + ": wrong board size?";
    } else {
      view.may_be_turned = obs.ambiguous_180;
      for (size_t k = 0; k < obs.corners.size(); ++k) {
        if (!obs.corners[k].allFinite()) continue;
        view.points_K.push_back(corners_K[k]);
        view.pixels.push_back(obs.corners[k]);
        if (obs.corner_sigma_px.size() == obs.corners.size())
          view.sigma_px.push_back(obs.corner_sigma_px[k]);
      }
    }
    views.push_back(std::move(view));
  }
  return views;
}

HandEyeResult SolveHandEye(const HandEyeInput& input, const HandEyeOptions& options) {
  return HandEyeProblem(input, options).Run();
}

HandEyeFit QuickHandEyeFit(const HandEyeInput& input, const HandEyeOptions& options) {
  return HandEyeProblem(input, options).QuickFit();
}

double HandEyeFit::MaxRobotCorrectionDeg(const HandEyeOptions& options) {
  return std::max(1.0, 10 * options.robot_rotation_sigma_deg);
}

double HandEyeFit::MaxRobotCorrectionMm(const HandEyeOptions& options) {
  return std::max(10.0, 10 * options.robot_translation_sigma_mm);
}

bool HandEyeFit::Fits(const HandEyeOptions& options) const {
  return median_view_rms_px <= options.max_median_view_rms_px &&
         median_robot_correction_deg <= MaxRobotCorrectionDeg(options) &&
         median_robot_correction_mm <= MaxRobotCorrectionMm(options);
}

std::map<std::string, SE3d> EstimateBoardPoses(const HandEyeInput& input,
                                               const HandEyeOptions& options) {
  HandEyeProblem problem(input, options);
  problem.Prepare();
  return problem.BoardPoses();
}

std::string SummarizeHandEye(const HandEyeResult& r) {
  std::ostringstream s;
  const std::string H = r.hand_frame(), W = r.world_frame();
  const auto line = [&](const std::string& name, const TransformEstimate& t) {
    const Eigen::Vector3d p = t.T.translation() * 1e3;
    s << "  " << name << ": p = [" << io::FormatFixed(p.x(), 2) << ", " << io::FormatFixed(p.y(), 2)
      << ", " << io::FormatFixed(p.z(), 2) << "] mm, rotation "
      << io::FormatFixed(LogQuaternion(t.T.rotation()).norm() * kRadToDeg, 3)
      << " deg; 1-sigma rotation [" << io::FormatFixed(t.rotation_sigma_deg.x(), 4) << ", "
      << io::FormatFixed(t.rotation_sigma_deg.y(), 4) << ", "
      << io::FormatFixed(t.rotation_sigma_deg.z(), 4) << "] deg, translation ["
      << io::FormatFixed(t.translation_sigma_mm.x(), 3) << ", "
      << io::FormatFixed(t.translation_sigma_mm.y(), 3) << ", "
      << io::FormatFixed(t.translation_sigma_mm.z(), 3) << "] mm\n";
  };
  s << "hand-eye (" << ToString(r.setup) << "): " << r.num_poses_used << " poses; "
    << r.pairs.Summary() << "\n";
  line("T_" + H + "_C0", r.camera0);
  if (r.has_camera1) line("T_" + H + "_C1", r.camera1);
  line("T_" + W + "_K", r.board);
  s << "  residual RMS:";
  for (int c = 0, listed = 0; c < 2; ++c) {
    if (r.num_points[c] == 0) continue;  // images of that camera not given or not used
    s << (listed++ ? ", camera " : " camera ") << c << " " << io::FormatFixed(r.rms_px[c], 3)
      << " px (" << r.num_points[c] << " points)";
  }
  s << "; robot corrections RMS " << io::FormatFixed(r.robot_rotation_rms_deg, 4) << " deg / "
    << io::FormatFixed(r.robot_translation_rms_mm, 3) << " mm\n";
  s << "  robot sigmas " << io::FormatFixed(r.robot_rotation_sigma_deg, 4) << " deg / "
    << io::FormatFixed(r.robot_translation_sigma_mm, 3) << " mm ("
    << (r.robot_sigmas_estimated ? "estimated from the data" : "as given") << ")\n";
  if (r.considered.empty()) {
    s << "  sigmas take the camchain's calibration as exact (no covariance for what is held)\n";
  } else {
    s << "  sigmas include the camchain's uncertainty of:";
    for (size_t k = 0; k < r.considered.size(); ++k) s << (k ? ", " : " ") << r.considered[k];
    s << "\n";
  }
  for (const std::string& w : r.warnings) s << "  warning: " << w << "\n";
  return s.str();
}

}  // namespace dualspec::calib
