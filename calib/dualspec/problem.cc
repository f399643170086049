#include "calib/dualspec/problem.h"

#include <ceres/ceres.h>
#include <ceres/covariance.h>
#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <tuple>

#include "calib/detect/image_set.h"
#include "calib/dualspec/residuals.h"
#include "estimation/io/numbers.h"
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::calib {
namespace {

constexpr int kNumCameras = 2;
constexpr int kMaxModelParams = PinholeRadtan<double>::kNumParams;
const char* const kCameraNames[kNumCameras] = {"camera 0 (visible)", "camera 1 (thermal)"};
// Below this spread of board orientations over a camera's views its intrinsics are not observable
// (any real calibration set turns the board by tens of degrees).
constexpr double kMinOrientationSpreadDeg = 2.0;
/// Median of the norm of a 2-D standard Gaussian (Rayleigh median, sqrt(2 ln 2)).
constexpr double kRayleighMedian = 1.1774100225154747;

int NumModelParams(IntrinsicsModel model) {
  return model == IntrinsicsModel::kEquidistant ? PinholeEquidistant<double>::kNumParams
                                                : PinholeRadtan<double>::kNumParams;
}

/// Free parameters of an intrinsics block (radtan4 holds k3).
int NumFreeIntrinsics(IntrinsicsModel model) {
  return model == IntrinsicsModel::kRadtan4 ? 8 : NumModelParams(model);
}

CameraModelType ModelType(IntrinsicsModel model) {
  return model == IntrinsicsModel::kEquidistant ? CameraModelType::kPinholeEquidistant
                                                : CameraModelType::kPinholeRadtan;
}

/// One image taking part in the problem.
struct View {
  int image = 0;  ///< index into result.images
  int camera = 0;
  int stem = 0;  ///< index into Problem::stems
  std::vector<Eigen::Vector2d> corners;
  std::vector<double> sigma_px;
  std::vector<bool> inlier;
  bool active = true;
  SE3d T_C_K;  ///< initial board pose in this camera (closed form)
  /// RMS of the closed-form fit of this view alone over the camera's median: a wrong detection
  /// does not fit any pose.
  double relative_init_rms = 1.0;
};

struct Stem {
  std::string name;
  std::array<int, kNumCameras> view = {-1, -1};
  std::array<double, kPoseBlockSize> pose{};  ///< T_Cref_K
};

std::vector<Eigen::Vector2d> FiniteCorners(const std::vector<Eigen::Vector2d>& corners) {
  std::vector<Eigen::Vector2d> finite;
  for (const Eigen::Vector2d& c : corners)
    if (c.allFinite()) finite.push_back(c);
  return finite;
}

std::string Percent(double fraction) {
  std::ostringstream s;
  s << static_cast<int>(std::lround(100.0 * fraction)) << "%";
  return s.str();
}

/// The turn that maps the corner order of a symmetric board onto itself: corner (c, r) of the
/// flipped order is corner (cols-1-c, rows-1-r), i.e. x_K = F x_K' with F a half turn about z
/// through the board centre. F is its own inverse.
SE3d HalfTurn(const CheckerboardSpec& board) {
  const Eigen::Quaterniond q(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()));
  return SE3d(q, Eigen::Vector3d((board.cols - 1) * board.square_size,
                                 (board.rows - 1) * board.square_size, 0.0));
}

/// Distance between two relative poses in units of the consistency tolerances (5 degrees, and
/// 5 cm plus 20% of the baseline), generous for closed-form initial values yet far below the
/// difference a wrong corner order makes.
double ConsistencyDistance(const SE3d& a, const SE3d& b) {
  const double angle = PoseDistance(a, b).first;
  const double translation_tolerance =
      0.05 + 0.2 * std::max(a.translation().norm(), b.translation().norm());
  return angle / (5.0 * kDegToRad) +
         (a.translation() - b.translation()).norm() / translation_tolerance;
}

/// Robust consensus of relative poses: the rotation of the medoid (the pose with the smallest
/// summed truncated distance), then the component-wise median of the translations and the
/// normalised mean of the rotations of the poses within tolerance of it.
SE3d ConsensusPose(const std::vector<SE3d>& poses) {
  CHECK(!poses.empty());
  size_t best = 0;
  double best_cost = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < poses.size(); ++i) {
    double cost = 0.0;
    for (const SE3d& other : poses) cost += std::min(1.0, ConsistencyDistance(poses[i], other));
    if (cost < best_cost) {
      best_cost = cost;
      best = i;
    }
  }
  const Eigen::Quaterniond q_ref = poses[best].rotation();
  Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();
  std::array<std::vector<double>, 3> t;
  for (const SE3d& pose : poses) {
    if (ConsistencyDistance(poses[best], pose) > 1.0) continue;
    Eigen::Vector4d q = pose.rotation().coeffs();
    if (q.dot(q_ref.coeffs()) < 0.0) q = -q;
    q_sum += q;
    for (int k = 0; k < 3; ++k) t[k].push_back(pose.translation()[k]);
  }
  Eigen::Vector3d median;
  for (int k = 0; k < 3; ++k) {
    std::nth_element(t[k].begin(), t[k].begin() + t[k].size() / 2, t[k].end());
    median[k] = t[k][t[k].size() / 2];
  }
  Eigen::Quaterniond q_mean;
  q_mean.coeffs() = q_sum.normalized();
  return SE3d(q_mean, median);
}

SE3d PoseFromCv(const cv::Mat& rvec, const cv::Mat& tvec) {
  cv::Mat R_cv;
  cv::Rodrigues(rvec, R_cv);
  Eigen::Matrix3d R;
  cv::cv2eigen(R_cv, R);
  Eigen::Vector3d t;
  cv::cv2eigen(tvec, t);
  return SE3d(Eigen::Matrix3d(ProjectToSO3(R)), t);
}

ceres::CostFunction* NewCornerCost(IntrinsicsModel model, bool through_extrinsic,
                                   const Eigen::Vector3d& p_K, const Eigen::Vector2d& observed,
                                   double sigma_px) {
  if (model == IntrinsicsModel::kEquidistant) {
    using Residual = BoardCornerReprojection<PinholeEquidistant>;
    return through_extrinsic ? Residual::CreateThroughExtrinsic(p_K, observed, sigma_px)
                             : Residual::Create(p_K, observed, sigma_px);
  }
  using Residual = BoardCornerReprojection<PinholeRadtan>;
  return through_extrinsic ? Residual::CreateThroughExtrinsic(p_K, observed, sigma_px)
                           : Residual::Create(p_K, observed, sigma_px);
}

/// The threshold on |r| / sigma (2-D residual) that a 2-D Gaussian exceeds as rarely as a 1-D
/// Gaussian exceeds k sigma: P(|r| > t sigma) = exp(-t^2/2) = erfc(k / sqrt 2).
double OutlierThreshold(double k) {
  return std::sqrt(-2.0 * std::log(std::erfc(k / std::sqrt(2.0))));
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  return values[mid];
}

ImageGridMap MakeGrid(int width, int height, int cols) {
  ImageGridMap map;
  cols = std::max(1, cols);
  const int rows =
      std::max(1, static_cast<int>(std::lround(cols * static_cast<double>(height) / width)));
  for (int j = 0; j < cols; ++j) map.x.push_back((j + 0.5) * width / cols - 0.5);
  for (int i = 0; i < rows; ++i) map.y.push_back((i + 0.5) * height / rows - 0.5);
  map.values = Eigen::MatrixXd::Constant(rows, cols, std::numeric_limits<double>::quiet_NaN());
  return map;
}

/// The calibration in progress: views, parameters and the Ceres problem over them.
class DualProblem {
 public:
  DualProblem(const std::vector<BoardObservation>& observations, const CheckerboardSpec& board,
              const CalibrationOptions& options)
      : observations_(observations), board_(board), options_(options) {
    result_.board = board;
    result_.options = options;
    corners_K_ = board.CornersInBoard();
  }

  const std::vector<std::string>& warnings() const { return result_.warnings; }

  CalibrationResult Run() {
    const auto start = std::chrono::steady_clock::now();
    SelectImages();
    InitializeIntrinsicsAndViews();
    if (both_) ResolveCornerOrder();
    InitializeExtrinsicAndPoses();
    SolveWithOutlierRejection();
    ComputeCovariance();
    FillResult();
    result_.solve_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    return std::move(result_);
  }

 private:
  // ---- Image selection -------------------------------------------------------------------

  void Reject(ImageReport* image, const std::string& reason) {
    image->used = false;
    image->reason = reason;
    if (options_.verbose) LOG(INFO) << image->image_path << ": " << reason;
  }

  void SelectImages() {
    const std::string board_error = board_.Validate();
    if (!board_error.empty()) throw CalibrationInputError("invalid board: " + board_error);
    std::set<std::pair<std::string, int>> seen;
    std::array<bool, kNumCameras> present = {false, false};
    std::array<std::pair<int, int>, kNumCameras> size = {std::make_pair(0, 0),
                                                         std::make_pair(0, 0)};
    std::array<int, kNumCameras> wrong_count = {0, 0};
    for (const BoardObservation& obs : observations_) {
      if (obs.camera < 0 || obs.camera >= kNumCameras) {
        throw CalibrationInputError("observation '" + obs.stem + "' has camera index " +
                                    std::to_string(obs.camera) + " (0 visible, 1 thermal)");
      }
      if (!seen.insert({obs.stem, obs.camera}).second) {
        throw CalibrationInputError("two images of " + std::string(kCameraNames[obs.camera]) +
                                    " have the stem '" + obs.stem +
                                    "': give each instant one image per camera");
      }
      present[obs.camera] = true;
      ImageReport image;
      image.stem = obs.stem;
      image.image_path = obs.image_path;
      image.camera = obs.camera;
      image.image_width = obs.image_width;
      image.image_height = obs.image_height;
      image.found = obs.found;
      image.used = obs.found;
      image.reason = obs.found ? "" : (obs.reason.empty() ? "board not found" : obs.reason);
      if (obs.found) {
        image.corners = obs.corners;
        image.num_corners = static_cast<int>(FiniteCorners(obs.corners).size());
        auto& camera_size = size[obs.camera];
        if (camera_size.first == 0) camera_size = {obs.image_width, obs.image_height};
        if (obs.image_width <= 0 || obs.image_height <= 0) {
          Reject(&image, "image size unknown");
        } else if (static_cast<int>(obs.corners.size()) != board_.NumCorners()) {
          ++wrong_count[obs.camera];
          Reject(&image, std::to_string(obs.corners.size()) + " corners, the board has " +
                             std::to_string(board_.NumCorners()) + " (" +
                             std::to_string(board_.cols) + "x" + std::to_string(board_.rows) +
                             "): wrong board size?");
        } else if (std::make_pair(obs.image_width, obs.image_height) != camera_size) {
          Reject(&image, "image is " + std::to_string(obs.image_width) + "x" +
                             std::to_string(obs.image_height) + ", other images of this camera " +
                             std::to_string(camera_size.first) + "x" +
                             std::to_string(camera_size.second));
        } else if (image.num_corners < std::max(6, board_.NumCorners() / 2)) {
          Reject(&image, "only " + std::to_string(image.num_corners) + " of " +
                             std::to_string(board_.NumCorners()) + " corners detected");
        } else {
          image.coverage = MeasureCoverage(obs).coverage;
          const std::string too_small = CoverageRejection(obs, options_.min_coverage);
          if (!too_small.empty()) Reject(&image, too_small);
        }
      }
      result_.images.push_back(std::move(image));
    }

    std::array<int, kNumCameras> usable = {0, 0};
    std::array<int, kNumCameras> found = {0, 0};
    for (const ImageReport& image : result_.images) {
      usable[image.camera] += image.used;
      found[image.camera] += image.found;
    }
    if (!present[0] && !present[1]) throw CalibrationInputError("no images to calibrate from");
    for (int c = 0; c < kNumCameras; ++c) {
      size_[c] = size[c];
      if (!present[c] || usable[c] >= options_.min_views_per_camera) continue;
      std::ostringstream why;
      why << kCameraNames[c] << ": " << usable[c] << " usable board view"
          << (usable[c] == 1 ? "" : "s") << " (board found in " << found[c] << " of "
          << std::count_if(result_.images.begin(), result_.images.end(),
                           [c](const ImageReport& i) { return i.camera == c; })
          << " images), at least " << options_.min_views_per_camera << " needed";
      if (found[c] == 0) {
        why << ". No board was detected: check the board size in board.yaml (" << board_.cols << "x"
            << board_.rows << " inner corners) and the images";
        // The detector names the grid it did see ("found a 9x6 pattern"): the likely size.
        std::map<std::string, int> seen;
        static const std::regex kSeen("found a ([0-9]+x[0-9]+) pattern");
        for (const ImageReport& image : result_.images) {
          std::smatch match;
          if (image.camera == c && std::regex_search(image.reason, match, kSeen)) ++seen[match[1]];
        }
        const auto most =
            std::max_element(seen.begin(), seen.end(),
                             [](const auto& a, const auto& b) { return a.second < b.second; });
        if (most != seen.end()) {
          const std::string size = most->first;
          const std::string cols = size.substr(0, size.find('x')),
                            rows = size.substr(size.find('x') + 1);
          why << "; " << most->second << " image" << (most->second == 1 ? " shows" : "s show")
              << " a " << size << " grid of inner corners: try cols: " << cols << ", rows: " << rows
              << " (or cols: " << rows << ", rows: " << cols << ")";
        }
      } else if (wrong_count[c] == found[c]) {
        why << ". Every detection has the wrong number of corners: check board.yaml";
      } else {
        why << ". Take more views with the board filling the frame, or lower --min_coverage "
               "(now "
            << options_.min_coverage << "); per-image reasons are in the log";
      }
      for (const ImageReport& image : result_.images)
        if (image.camera == c && !image.used)
          LOG(WARNING) << image.image_path << ": " << image.reason;
      throw CalibrationInputError(why.str());
    }
    calibrated_[0] = present[0];
    calibrated_[1] = present[1];
    both_ = calibrated_[0] && calibrated_[1];
    ref_ = calibrated_[0] ? 0 : 1;
  }

  // ---- Initial values ----------------------------------------------------------------------

  void InitializeIntrinsicsAndViews() {
    std::map<std::string, int> stem_index;
    for (size_t i = 0; i < result_.images.size(); ++i) {
      const ImageReport& image = result_.images[i];
      if (!image.used) continue;
      View view;
      view.image = static_cast<int>(i);
      view.camera = image.camera;
      auto [it, inserted] = stem_index.emplace(image.stem, static_cast<int>(stems_.size()));
      if (inserted) {
        stems_.emplace_back();
        stems_.back().name = image.stem;
      }
      view.stem = it->second;
      view.corners = image.corners;
      const BoardObservation& obs = observations_[i];
      for (size_t k = 0; k < view.corners.size(); ++k) {
        double sigma = options_.default_corner_sigma_px;
        if (obs.corner_sigma_px.size() == view.corners.size() &&
            std::isfinite(obs.corner_sigma_px[k]) && obs.corner_sigma_px[k] > 0.0) {
          sigma = obs.corner_sigma_px[k];
        }
        view.sigma_px.push_back(sigma);
        view.inlier.push_back(view.corners[k].allFinite());
      }
      stems_[view.stem].view[view.camera] = static_cast<int>(views_.size());
      views_.push_back(std::move(view));
    }

    for (int c = 0; c < kNumCameras; ++c) {
      if (!calibrated_[c]) continue;
      std::vector<std::vector<cv::Point3f>> object_points;
      std::vector<std::vector<cv::Point2f>> image_points;
      std::vector<int> view_of;
      for (size_t v = 0; v < views_.size(); ++v) {
        if (views_[v].camera != c) continue;
        object_points.emplace_back();
        image_points.emplace_back();
        for (size_t k = 0; k < views_[v].corners.size(); ++k) {
          if (!views_[v].corners[k].allFinite()) continue;
          const Eigen::Vector3d& p = corners_K_[k];
          object_points.back().emplace_back(p.x(), p.y(), p.z());
          image_points.back().emplace_back(views_[v].corners[k].x(), views_[v].corners[k].y());
        }
        view_of.push_back(static_cast<int>(v));
      }
      // Closed form (Zhang's homographies, then OpenCV's Levenberg-Marquardt) with k3 held at 0:
      // the joint problem frees k3 later, and a k3 fitted on few views can fold the model inside
      // the image. OpenCV's solve grows with the square of the view count, so it sees at most
      // kInitViews views spread over the set; solvePnP then gives every view its pose.
      constexpr size_t kInitViews = 12;
      std::vector<std::vector<cv::Point3f>> init_object;
      std::vector<std::vector<cv::Point2f>> init_image;
      const size_t n = object_points.size();
      for (size_t i = 0; i < std::min(n, kInitViews); ++i) {
        const size_t pick = n <= kInitViews ? i : (i * (n - 1)) / (kInitViews - 1);
        init_object.push_back(object_points[pick]);
        init_image.push_back(image_points[pick]);
      }
      cv::Mat K, D;
      std::vector<cv::Mat> rvecs, tvecs;
      double rms = 0.0;
      try {
        rms =
            cv::calibrateCamera(init_object, init_image, cv::Size(size_[c].first, size_[c].second),
                                K, D, rvecs, tvecs, cv::CALIB_FIX_K3);
        for (size_t i = 0; i < n; ++i) {
          cv::Mat rvec, tvec;
          cv::solvePnP(object_points[i], image_points[i], K, D, rvec, tvec, false,
                       cv::SOLVEPNP_IPPE);
          cv::solvePnPRefineLM(object_points[i], image_points[i], K, D, rvec, tvec);
          views_[view_of[i]].T_C_K = PoseFromCv(rvec, tvec);
          std::vector<cv::Point2f> projected;
          cv::projectPoints(object_points[i], rvec, tvec, K, D, projected);
          double sum = 0.0;
          for (size_t k = 0; k < projected.size(); ++k) {
            const cv::Point2f d = projected[k] - image_points[i][k];
            sum += d.dot(d);
          }
          views_[view_of[i]].relative_init_rms = std::sqrt(sum / projected.size());
        }
        std::vector<double> init_rms;
        for (int v : view_of) init_rms.push_back(views_[v].relative_init_rms);
        const double median_rms = std::max(1e-12, Median(init_rms));
        for (int v : view_of) views_[v].relative_init_rms /= median_rms;
      } catch (const cv::Exception& e) {
        throw CalibrationInputError(std::string(kCameraNames[c]) +
                                    ": closed-form initialisation failed (" + e.what() +
                                    "); the board views may be degenerate (all parallel)");
      }
      if (!std::isfinite(rms)) {
        throw CalibrationInputError(std::string(kCameraNames[c]) +
                                    ": closed-form initialisation failed");
      }
      // Views that all hold the board at one orientation (the same image copied under every
      // stem, a board that never turned) leave the focal length and the principal point
      // unobservable; the solve would still converge, to wrong values with small sigmas.
      double widest_deg = 0.0;
      for (size_t i = 0; i < view_of.size(); ++i)
        for (size_t j = i + 1; j < view_of.size(); ++j)
          widest_deg =
              std::max(widest_deg, kRadToDeg * views_[view_of[i]].T_C_K.rotation().angularDistance(
                                                   views_[view_of[j]].T_C_K.rotation()));
      if (widest_deg < kMinOrientationSpreadDeg) {
        throw CalibrationInputError(
            std::string(kCameraNames[c]) + ": the board has the same orientation in all " +
            std::to_string(view_of.size()) + " views (at most " + io::FormatFixed(widest_deg, 2) +
            " deg apart): the intrinsics are not observable. Take views with the board tilted by "
            "30-45 degrees about different axes (and check that the images are not copies)");
      }
      if (options_.verbose)
        LOG(INFO) << kCameraNames[c] << ": closed-form initialisation RMS " << rms << " px";
      double* intr = intrinsics_[c].data();
      std::fill(intr, intr + kMaxModelParams, 0.0);
      intr[0] = K.at<double>(0, 0);
      intr[1] = K.at<double>(1, 1);
      intr[2] = K.at<double>(0, 2);
      intr[3] = K.at<double>(1, 2);
      if (options_.models[c] != IntrinsicsModel::kEquidistant) {
        for (int k = 0; k < 4; ++k) intr[4 + k] = D.at<double>(k);  // k1 k2 p1 p2
      }
    }
  }

  /// Corner order between the cameras. Where a view's order may be the 180-degree-turned one
  /// (a pattern that looks the same after a half turn, or an order that rests on an assumed
  /// thermal polarity), camera 1's order can be turned relative to camera 0's. Per pair the
  /// relative pose is T_C1_K T_C0_K^-1 with the order as detected, or T_C1_K F T_C0_K^-1 with it
  /// turned: the true readings agree across pairs, the wrong ones scatter with the board's
  /// orientation. The candidate with the most support wins; each pair of a symmetric board takes
  /// the reading closer to it, and pairs whose order rests on an assumed polarity decide
  /// together (the polarity is one fact per camera). Camera 0's order defines each instant's
  /// board frame, so only camera 1's corners are reordered.
  void ResolveCornerOrder() {
    const bool symmetric = (board_.cols + board_.rows) % 2 == 0;  // colours included
    const SE3d F = HalfTurn(board_);
    struct Pair {
      int stem;
      SE3d as_detected, turned;
      int group;  // kFixed, kEach, or the id of a group deciding together
    };
    constexpr int kFixed = -1;
    constexpr int kEach = -2;
    std::vector<Pair> pairs;
    std::map<std::pair<bool, bool>, int> group_of_flags;
    for (size_t s = 0; s < stems_.size(); ++s) {
      if (stems_[s].view[0] < 0 || stems_[s].view[1] < 0) continue;
      const View& v0 = views_[stems_[s].view[0]];
      const View& v1 = views_[stems_[s].view[1]];
      const BoardObservation& o0 = observations_[v0.image];
      const BoardObservation& o1 = observations_[v1.image];
      int group = kFixed;
      if (symmetric) {
        group = kEach;
      } else if (o0.ambiguous_180 || o1.ambiguous_180) {
        const bool assumed0 = o0.ambiguous_180 && o0.order_from_assumed_polarity;
        const bool assumed1 = o1.ambiguous_180 && o1.order_from_assumed_polarity;
        if ((o0.ambiguous_180 && !assumed0) || (o1.ambiguous_180 && !assumed1)) {
          group = kEach;
        } else {
          group = group_of_flags
                      .emplace(std::make_pair(assumed0, assumed1),
                               static_cast<int>(group_of_flags.size()))
                      .first->second;
        }
      }
      pairs.push_back({static_cast<int>(s), v1.T_C_K * v0.T_C_K.inverse(),
                       v1.T_C_K * F * v0.T_C_K.inverse(), group});
    }
    const bool any_ambiguous =
        std::any_of(pairs.begin(), pairs.end(), [](const Pair& p) { return p.group != kFixed; });
    if (symmetric) {
      std::ostringstream warning;
      warning << "board " << board_.cols << "x" << board_.rows
              << " looks the same after a 180 degree turn, so the corner order of each view is "
                 "ambiguous";
      if (pairs.empty()) {
        warning << "; use a board with an odd number of inner corners along exactly one side";
        result_.warnings.push_back(warning.str());  // printed with the summary
        return;
      }
      symmetric_warning_ = warning.str();
    }
    if (!any_ambiguous) return;

    const auto truncated = [](double d) { return std::min(1.0, d * d); };
    const auto support_cost = [&](const SE3d& candidate) {
      double cost = 0.0;
      for (const Pair& pair : pairs) {
        double d = ConsistencyDistance(candidate, pair.as_detected);
        if (pair.group != kFixed) d = std::min(d, ConsistencyDistance(candidate, pair.turned));
        cost += truncated(d);
      }
      return cost;
    };
    SE3d best;
    double best_cost = std::numeric_limits<double>::infinity();
    double best_angle = 0.0;
    for (const Pair& pair : pairs) {
      for (const SE3d* candidate : {&pair.as_detected, &pair.turned}) {
        if (candidate == &pair.turned && pair.group == kFixed) continue;
        const double cost = support_cost(*candidate);
        const double angle = LogQuaternion(candidate->rotation()).norm();
        // Ties (e.g. all boards parallel) go to the smaller rotation: rigs have roughly
        // co-aligned cameras.
        if (cost < best_cost - 1e-9 || (std::abs(cost - best_cost) <= 1e-9 && angle < best_angle)) {
          best_cost = cost;
          best = *candidate;
          best_angle = angle;
        }
      }
    }
    // Group decisions: the summed support of turning all of a group's pairs or none.
    std::map<int, double> group_balance;  // > 0: turning fits better
    for (const Pair& pair : pairs) {
      if (pair.group < 0) continue;
      group_balance[pair.group] += truncated(ConsistencyDistance(best, pair.as_detected)) -
                                   truncated(ConsistencyDistance(best, pair.turned));
    }
    int undecided = 0;
    int ambiguous_pairs = 0;
    for (const Pair& pair : pairs) {
      if (pair.group == kFixed) continue;
      ++ambiguous_pairs;
      const double d_detected = ConsistencyDistance(best, pair.as_detected);
      const double d_turned = ConsistencyDistance(best, pair.turned);
      if (pair.group == kEach &&
          (std::min(d_detected, d_turned) > 1.0 || std::abs(d_detected - d_turned) < 1.0))
        ++undecided;
      const bool turn = pair.group == kEach ? d_turned < d_detected : group_balance[pair.group] > 0;
      if (!turn) continue;
      View& view = views_[stems_[pair.stem].view[1]];
      std::reverse(view.corners.begin(), view.corners.end());
      std::reverse(view.sigma_px.begin(), view.sigma_px.end());
      view.inlier.assign(view.inlier.rbegin(), view.inlier.rend());
      view.T_C_K = view.T_C_K * F;
      ImageReport& image = result_.images[view.image];
      image.corners = view.corners;
      image.flipped_180 = true;
      ++result_.num_flipped;
    }
    std::ostringstream warning;
    if (symmetric) {
      warning << symmetric_warning_;
    } else {
      warning << "the corner order of " << ambiguous_pairs
              << " pairs rests on an assumed polarity (--thermal_polarity auto)";
    }
    warning << "; resolved from the consistency of T_C1_C0 across " << pairs.size() << " pairs ("
            << result_.num_flipped << " thermal view" << (result_.num_flipped == 1 ? "" : "s")
            << " reordered";
    if (undecided > 0) warning << ", " << undecided << " not clearly decided";
    warning << ")";
    if (symmetric) {
      warning << ". Use a board with an odd number of inner corners along exactly one side to "
                 "avoid the ambiguity";
    } else {
      warning << ". Give the thermal polarity to make the order certain";
    }
    result_.warnings.push_back(warning.str());  // printed with the summary
  }

  void InitializeExtrinsicAndPoses() {
    if (both_) {
      std::vector<SE3d> relative;
      for (const Stem& stem : stems_) {
        if (stem.view[0] < 0 || stem.view[1] < 0) continue;
        relative.push_back(views_[stem.view[1]].T_C_K * views_[stem.view[0]].T_C_K.inverse());
      }
      if (static_cast<int>(relative.size()) < options_.min_pairs) {
        throw CalibrationInputError(
            std::to_string(relative.size()) + " usable image pair" +
            (relative.size() == 1 ? "" : "s") +
            " (board used in both cameras at the same stem), at least " +
            std::to_string(options_.min_pairs) +
            " needed for T_C1_C0. Take more views with the board in both frames, or calibrate "
            "each camera alone (one folder)");
      }
      T_C1_C0_ = ConsensusPose(relative);
    }
    PoseToBlock(T_C1_C0_, extrinsic_.data());
    for (Stem& stem : stems_) {
      SE3d T_ref_K;
      if (stem.view[ref_] >= 0) {
        T_ref_K = views_[stem.view[ref_]].T_C_K;
      } else {
        T_ref_K = T_C1_C0_.inverse() * views_[stem.view[1]].T_C_K;
      }
      PoseToBlock(T_ref_K, stem.pose.data());
    }
  }

  // ---- Solving -----------------------------------------------------------------------------

  CameraIntrinsics CurrentIntrinsics(int c) const {
    Eigen::VectorXd params = Eigen::Map<const Eigen::VectorXd>(intrinsics_[c].data(),
                                                               NumModelParams(options_.models[c]));
    return FromModelParams(options_.models[c], params, size_[c].first, size_[c].second);
  }

  SE3d BoardInCamera(const View& view) const {
    const SE3d T_ref_K = PoseFromBlock(stems_[view.stem].pose.data());
    return view.camera == ref_ ? T_ref_K : PoseFromBlock(extrinsic_.data()) * T_ref_K;
  }

  /// Residuals (px) of every corner of a view at the current parameters; NaN where missing or
  /// not projectable.
  std::vector<Eigen::Vector2d> ViewResiduals(const View& view, const Camera& camera) const {
    const SE3d T_C_K = BoardInCamera(view);
    std::vector<Eigen::Vector2d> residuals(view.corners.size(),
                                           Eigen::Vector2d::Constant(std::nan("")));
    for (size_t k = 0; k < view.corners.size(); ++k) {
      if (!view.corners[k].allFinite()) continue;
      Eigen::Vector2d pixel;
      if (camera.Project(T_C_K * corners_K_[k], &pixel)) residuals[k] = pixel - view.corners[k];
    }
    return residuals;
  }

  std::array<std::optional<Camera>, kNumCameras> CurrentCameras() const {
    std::array<std::optional<Camera>, kNumCameras> cameras;
    for (int c = 0; c < kNumCameras; ++c) {
      if (!calibrated_[c]) continue;
      std::string error;
      cameras[c] = Camera::Create(CurrentIntrinsics(c), &error);
      if (!cameras[c]) {
        throw CalibrationInputError(std::string(kCameraNames[c]) +
                                    ": the solution has invalid intrinsics (" + error + ")");
      }
    }
    return cameras;
  }

  void BuildProblem() {
    ceres::Problem::Options problem_options;
    problem_ = std::make_unique<ceres::Problem>(problem_options);
    num_residuals_ = 0;
    stem_residuals_.assign(stems_.size(), {});
    const auto cameras = CurrentCameras();
    for (View& view : views_) {
      if (!view.active) continue;
      const auto residuals = ViewResiduals(view, *cameras[view.camera]);
      const bool through_extrinsic = view.camera != ref_;
      for (size_t k = 0; k < view.corners.size(); ++k) {
        // A corner the current model cannot project would make Ceres fail at the start.
        if (!view.inlier[k] || !residuals[k].allFinite()) continue;
        const double sigma = view.sigma_px[k] * noise_scale_[view.camera];
        ceres::CostFunction* cost = NewCornerCost(options_.models[view.camera], through_extrinsic,
                                                  corners_K_[k], view.corners[k], sigma);
        ceres::LossFunction* loss =
            NewRobustLoss(options_.robust_loss, options_.robust_loss_px / sigma);
        double* intr = intrinsics_[view.camera].data();
        double* pose = stems_[view.stem].pose.data();
        stem_residuals_[view.stem].push_back(
            through_extrinsic
                ? problem_->AddResidualBlock(cost, loss, intr, pose, extrinsic_.data())
                : problem_->AddResidualBlock(cost, loss, intr, pose));
        num_residuals_ += 2;
      }
    }
    num_parameters_ = 0;
    for (int c = 0; c < kNumCameras; ++c) {
      if (!calibrated_[c] || !problem_->HasParameterBlock(intrinsics_[c].data())) continue;
      if (options_.models[c] == IntrinsicsModel::kRadtan4)
        problem_->SetManifold(intrinsics_[c].data(), NewRadtan4Manifold());
      num_parameters_ += NumFreeIntrinsics(options_.models[c]);
    }
    for (Stem& stem : stems_) {
      if (!problem_->HasParameterBlock(stem.pose.data())) continue;
      problem_->SetManifold(stem.pose.data(), NewPoseManifold());
      num_parameters_ += kPoseTangentSize;
    }
    if (both_ && problem_->HasParameterBlock(extrinsic_.data())) {
      problem_->SetManifold(extrinsic_.data(), NewPoseManifold());
      num_parameters_ += kPoseTangentSize;
    }
  }

  void SolveOnce() {
    BuildProblem();
    ceres::Solver::Options solver_options;
    // Board poses are eliminated (Schur); the reduced system holds only intrinsics and T_C1_C0.
    solver_options.linear_solver_type = ceres::DENSE_SCHUR;
    solver_options.max_num_iterations = options_.max_iterations;
    solver_options.function_tolerance = 1e-12;
    solver_options.gradient_tolerance = 1e-12;
    solver_options.parameter_tolerance = 1e-12;
    solver_options.num_threads = options_.num_threads;
    solver_options.minimizer_progress_to_stdout = false;
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, problem_.get(), &summary);
    if (summary.termination_type == ceres::FAILURE) {
      throw CalibrationInputError("the calibration solve failed: " + summary.message);
    }
    if (options_.verbose) LOG(INFO) << summary.FullReport();
    final_cost_ = summary.final_cost;
  }

  int CountViews(int camera) const {
    int n = 0;
    for (const View& view : views_) n += view.active && view.camera == camera;
    return n;
  }

  int CountPairs() const {
    int n = 0;
    for (const Stem& stem : stems_) {
      n += stem.view[0] >= 0 && stem.view[1] >= 0 && views_[stem.view[0]].active &&
           views_[stem.view[1]].active;
    }
    return n;
  }

  /// Solve, re-estimate the noise scale of each camera, re-classify corners, drop images with
  /// too many outliers; until nothing changes.
  void SolveWithOutlierRejection() {
    const double threshold = OutlierThreshold(options_.outlier_k);
    for (int round = 0; round < std::max(1, options_.max_outlier_rounds); ++round) {
      SolveOnce();
      result_.outlier_rounds = round + 1;
      const auto cameras = CurrentCameras();
      const double redundancy =
          std::max(1e-6, static_cast<double>(num_residuals_ - num_parameters_) / num_residuals_);

      // Whitened residuals with the scales of this solve.
      std::vector<std::vector<Eigen::Vector2d>> whitened(views_.size());
      std::array<double, kNumCameras> sum_squares = {0.0, 0.0};
      std::array<int, kNumCameras> count = {0, 0};
      for (size_t v = 0; v < views_.size(); ++v) {
        const View& view = views_[v];
        if (!view.active) continue;
        whitened[v] = ViewResiduals(view, *cameras[view.camera]);
        for (size_t k = 0; k < view.corners.size(); ++k) {
          whitened[v][k] /= view.sigma_px[k] * noise_scale_[view.camera];
          if (view.inlier[k] && whitened[v][k].allFinite()) {
            sum_squares[view.camera] += whitened[v][k].squaredNorm();
            count[view.camera] += 2;
          }
        }
      }
      bool changed = false;
      for (int c = 0; c < kNumCameras; ++c) {
        if (!options_.estimate_noise || count[c] == 0) continue;
        const double factor = std::sqrt(sum_squares[c] / (count[c] * redundancy));
        if (std::abs(factor - 1.0) > 0.02) changed = true;
        noise_scale_[c] *= factor;
        for (size_t v = 0; v < views_.size(); ++v) {
          if (views_[v].active && views_[v].camera == c)
            for (Eigen::Vector2d& r : whitened[v]) r /= factor;
        }
      }

      if (options_.outlier_k > 0.0) {
        // Robust scale per camera from all corners of the active views (outliers included), so
        // that the threshold does not shrink as outliers leave.
        std::array<std::vector<double>, kNumCameras> norms;
        for (size_t v = 0; v < views_.size(); ++v) {
          if (!views_[v].active) continue;
          for (const Eigen::Vector2d& r : whitened[v])
            if (r.allFinite()) norms[views_[v].camera].push_back(r.norm());
        }
        std::array<double, kNumCameras> scale;
        for (int c = 0; c < kNumCameras; ++c) scale[c] = Median(norms[c]) / kRayleighMedian;
        std::vector<int> num_outliers(views_.size(), 0), num_finite(views_.size(), 0);
        std::vector<double> rms(views_.size(), 0.0), whitened_rms(views_.size(), 0.0);
        for (size_t v = 0; v < views_.size(); ++v) {
          View& view = views_[v];
          if (!view.active) continue;
          double sum = 0.0;
          int n = 0;
          for (size_t k = 0; k < view.corners.size(); ++k) {
            if (!view.corners[k].allFinite()) continue;
            ++num_finite[v];
            const bool inlier = whitened[v][k].allFinite() &&
                                whitened[v][k].norm() <= threshold * scale[view.camera];
            num_outliers[v] += !inlier;
            if (inlier != view.inlier[k]) {
              view.inlier[k] = inlier;
              changed = true;
            }
            if (whitened[v][k].allFinite()) {
              sum += (whitened[v][k] * view.sigma_px[k] * noise_scale_[view.camera]).squaredNorm();
              whitened_rms[v] += whitened[v][k].squaredNorm();
              ++n;
            }
          }
          rms[v] = n > 0 ? std::sqrt(sum / n) : 0.0;
          whitened_rms[v] = n > 0 ? std::sqrt(whitened_rms[v] / n) : 0.0;
        }
        const auto too_many = [&](int v) {
          return views_[v].active &&
                 num_outliers[v] > options_.max_image_outlier_fraction * num_finite[v];
        };
        for (size_t v = 0; v < views_.size(); ++v) {
          if (!too_many(static_cast<int>(v))) continue;
          View& view = views_[v];
          // When both views of an instant look bad, the worse one may have dragged the shared
          // board pose along: drop only it, and restart the other from its own closed-form pose.
          const int other = stems_[view.stem].view[1 - view.camera];
          if (other >= 0 && too_many(other)) {
            // Worse: the one that fits no pose on its own (closed-form RMS 3 times the other's),
            // else the larger outlier fraction, then the larger whitened RMS, then the later
            // index, so that exactly one of the two goes.
            const auto score = [&](int i, int j) {
              const bool misfit = views_[i].relative_init_rms > 3.0 * views_[j].relative_init_rms;
              return std::make_tuple(misfit, num_outliers[i] * num_finite[j], whitened_rms[i], i);
            };
            if (score(static_cast<int>(v), other) < score(other, static_cast<int>(v))) continue;
            View& keep = views_[other];
            for (size_t k = 0; k < keep.corners.size(); ++k)
              keep.inlier[k] = keep.corners[k].allFinite();
            num_outliers[other] = 0;
            const SE3d T_ref_K = keep.camera == ref_
                                     ? keep.T_C_K
                                     : PoseFromBlock(extrinsic_.data()).inverse() * keep.T_C_K;
            PoseToBlock(T_ref_K, stems_[view.stem].pose.data());
          }
          view.active = false;
          changed = true;
          ImageReport& image = result_.images[view.image];
          image.rms_px = rms[v];
          Reject(&image, std::to_string(num_outliers[v]) + " of " + std::to_string(num_finite[v]) +
                             " corners are outliers (> " +
                             Percent(options_.max_image_outlier_fraction) +
                             "): wrong corner order or a bad detection");
          LOG(WARNING) << image.image_path << ": " << image.reason;
        }
      }
      for (int c = 0; c < kNumCameras; ++c) {
        if (calibrated_[c] && CountViews(c) < options_.min_views_per_camera) {
          throw CalibrationInputError(std::string(kCameraNames[c]) + ": only " +
                                      std::to_string(CountViews(c)) +
                                      " views left after outlier rejection, at least " +
                                      std::to_string(options_.min_views_per_camera) +
                                      " needed (see the per-image reasons)");
        }
      }
      if (both_ && CountPairs() < options_.min_pairs) {
        throw CalibrationInputError("only " + std::to_string(CountPairs()) +
                                    " image pairs left after outlier rejection, at least " +
                                    std::to_string(options_.min_pairs) + " needed");
      }
      if (!changed) break;
      if (round + 1 == options_.max_outlier_rounds) {
        SolveOnce();  // the last classification's solution
        break;
      }
    }
  }

  // ---- Uncertainty -------------------------------------------------------------------------

  void ComputeCovariance() {
    result_.num_residuals = num_residuals_;
    result_.num_parameters = num_parameters_;
    result_.final_cost = final_cost_;
    result_.residual_variance = num_residuals_ > num_parameters_
                                    ? 2.0 * final_cost_ / (num_residuals_ - num_parameters_)
                                    : std::numeric_limits<double>::quiet_NaN();
    ceres::Covariance::Options covariance_options;
    covariance_options.num_threads = options_.num_threads;
    ceres::Covariance covariance(covariance_options);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (int c = 0; c < kNumCameras; ++c)
      if (calibrated_[c]) blocks.emplace_back(intrinsics_[c].data(), intrinsics_[c].data());
    if (both_) {
      blocks.emplace_back(extrinsic_.data(), extrinsic_.data());
      blocks.emplace_back(intrinsics_[1].data(), extrinsic_.data());
      blocks.emplace_back(intrinsics_[0].data(), extrinsic_.data());
      blocks.emplace_back(intrinsics_[0].data(), intrinsics_[1].data());
    }
    if (!covariance.Compute(blocks, problem_.get())) {
      throw CalibrationInputError(
          "the parameter covariance is singular: the board views do not constrain every "
          "parameter. Add views with the board tilted (30-45 degrees) and near the image corners");
    }
    const double s2 = result_.residual_variance;
    for (int c = 0; c < kNumCameras; ++c) {
      if (!calibrated_[c]) continue;
      const int n = NumFreeIntrinsics(options_.models[c]);
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C(n, n);
      covariance.GetCovarianceBlockInTangentSpace(intrinsics_[c].data(), intrinsics_[c].data(),
                                                  C.data());
      // The tangent of the intrinsics block is the camchain layout (radtan4 drops k3, the last).
      intrinsics_covariance_[c] = s2 * C;
    }
    if (both_) {
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> Cee;
      covariance.GetCovarianceBlockInTangentSpace(extrinsic_.data(), extrinsic_.data(), Cee.data());
      extrinsic_tangent_covariance_ = s2 * Cee;
      const int n = NumFreeIntrinsics(options_.models[1]);
      Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> Cie(n, 6);
      covariance.GetCovarianceBlockInTangentSpace(intrinsics_[1].data(), extrinsic_.data(),
                                                  Cie.data());
      intrinsics1_extrinsic_covariance_ = s2 * Cie;
      const int n0 = NumFreeIntrinsics(options_.models[0]);
      Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor> C0e(n0, 6);
      covariance.GetCovarianceBlockInTangentSpace(intrinsics_[0].data(), extrinsic_.data(),
                                                  C0e.data());
      intrinsics0_extrinsic_covariance_ = s2 * C0e;
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> C01(n0, n);
      covariance.GetCovarianceBlockInTangentSpace(intrinsics_[0].data(), intrinsics_[1].data(),
                                                  C01.data());
      intrinsics01_covariance_ = s2 * C01;
    }
    InflateForErrorsSharedByAView(s2);
  }

  // The covariance above takes every corner's error as independent. The corners of one stem share
  // errors that do not average out (board flatness and print, the light, the lens model's misfit
  // where the board lies): on OpenCV's stereo set the spread of the results over the views was
  // ~2.5x those sigmas (leave-one-out and bootstrap), on rendered sets 1.0x. The sandwich
  // estimator clustered by stem measures that spread from the data: C_s = G B G, G = H^-1, B =
  // n/(n-1) sum_s g_s g_s^T with g_s the gradient of stem s's residuals on the shared parameters
  // (its own pose is at its optimum). Each parameter's sigma is scaled by k_i = sqrt(max(1,
  // C_s,ii / C_ii)) with the correlations kept (C_s itself has rank <= stems - 1, and is noisy
  // with few stems), then raised to C wherever that fell below it.
  // The covariance of the calibrated cameras' intrinsics then T_C1_C0 (both cameras), each in its
  // tangent space, from the stored blocks.
  Eigen::MatrixXd SharedTangentCovariance() const {
    std::array<Eigen::Index, kNumCameras> offset = {0, 0};
    Eigen::Index d = 0;
    for (int c = 0; c < kNumCameras; ++c) {
      if (!calibrated_[c]) continue;
      offset[c] = d;
      d += intrinsics_covariance_[c].rows();
    }
    const Eigen::Index e = d;
    if (both_) d += 6;
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(d, d);
    for (int c = 0; c < kNumCameras; ++c)
      if (calibrated_[c])
        C.block(offset[c], offset[c], intrinsics_covariance_[c].rows(),
                intrinsics_covariance_[c].rows()) = intrinsics_covariance_[c];
    if (both_) {
      const Eigen::Index n0 = intrinsics_covariance_[0].rows();
      const Eigen::Index n1 = intrinsics_covariance_[1].rows();
      C.block(0, n0, n0, n1) = intrinsics01_covariance_;
      C.block(0, e, n0, 6) = intrinsics0_extrinsic_covariance_;
      C.block(n0, e, n1, 6) = intrinsics1_extrinsic_covariance_;
      C.block<6, 6>(e, e) = extrinsic_tangent_covariance_;
      C.triangularView<Eigen::StrictlyLower>() = C.transpose();
    }
    return C;
  }

  void InflateForErrorsSharedByAView(double s2) {
    result_.sigma_inflation = {1.0, 1.0, 1.0, 1.0};
    // The shared parameters in tangent order: the calibrated cameras' intrinsics, T_C1_C0.
    std::vector<double*> blocks;
    std::array<int, kNumCameras> offset = {-1, -1};
    int d = 0;
    for (int c = 0; c < kNumCameras; ++c) {
      if (!calibrated_[c]) continue;
      if (!problem_->HasParameterBlock(intrinsics_[c].data())) return;
      blocks.push_back(intrinsics_[c].data());
      offset[c] = d;
      d += NumFreeIntrinsics(options_.models[c]);
    }
    const bool extrinsic = both_;
    const int e = d;
    if (extrinsic) {
      if (!problem_->HasParameterBlock(extrinsic_.data())) return;
      blocks.push_back(extrinsic_.data());
      d += 6;
    }
    if (blocks.empty()) return;
    const auto size = [&](int c) { return NumFreeIntrinsics(options_.models[c]); };
    const Eigen::MatrixXd C = SharedTangentCovariance();  // the model's
    const Eigen::MatrixXd G = C / s2;

    ceres::Problem::EvaluateOptions eo;
    eo.parameter_blocks = blocks;
    Eigen::MatrixXd B = Eigen::MatrixXd::Zero(d, d);
    int clusters = 0;
    std::vector<double> gradient;
    for (const std::vector<ceres::ResidualBlockId>& ids : stem_residuals_) {
      if (ids.empty()) continue;
      eo.residual_blocks = ids;
      double cost = 0.0;
      if (!problem_->Evaluate(eo, &cost, nullptr, &gradient, nullptr) ||
          static_cast<int>(gradient.size()) != d)
        return;
      const Eigen::Map<const Eigen::VectorXd> g(gradient.data(), d);
      B += g * g.transpose();
      ++clusters;
    }
    if (clusters < 3) return;
    B *= static_cast<double>(clusters) / (clusters - 1);
    const Eigen::MatrixXd sandwich = G * B * G;
    // Blocks: cam0 intrinsics, cam1 intrinsics, T_C1_C0 rotation, T_C1_C0 translation.
    std::array<std::pair<int, int>, 4> ranges = {{{-1, 0}, {-1, 0}, {-1, 0}, {-1, 0}}};
    for (int c = 0; c < kNumCameras; ++c)
      if (offset[c] >= 0) ranges[c] = {offset[c], size(c)};
    if (extrinsic) ranges[2] = {e, 3}, ranges[3] = {e + 3, 3};
    Eigen::VectorXd scale = Eigen::VectorXd::Ones(d);
    for (int i = 0; i < d; ++i) {
      const double ratio = sandwich(i, i) / C(i, i);
      if (std::isfinite(ratio)) scale[i] = std::sqrt(std::max(1.0, ratio));
    }
    // S C S alone can fall below C along combinations of correlated parameters with different
    // factors; the larger of the two in every direction (C^1/2 U max(Λ, 1) Uᵀ C^1/2ᵀ, Λ the
    // eigenvalues of S C S relative to C) cannot. Not max(C, C_s) itself: with n stems and d
    // parameters its largest relative eigenvalues are ~(1 + sqrt(d/n))² on independent noise.
    const Eigen::MatrixXd scaled = scale.asDiagonal() * C * scale.asDiagonal();
    const Eigen::LLT<Eigen::MatrixXd> llt(C);
    Eigen::MatrixXd inflated = scaled;
    if (llt.info() == Eigen::Success) {
      const Eigen::MatrixXd L = llt.matrixL();
      const Eigen::MatrixXd relative = L.triangularView<Eigen::Lower>().solve(
          L.triangularView<Eigen::Lower>().solve(scaled).transpose());
      const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(0.5 *
                                                               (relative + relative.transpose()));
      if (eig.info() == Eigen::Success) {
        const Eigen::MatrixXd LU = L * eig.eigenvectors();
        inflated = LU * eig.eigenvalues().cwiseMax(1.0).asDiagonal() * LU.transpose();
      }
    }
    for (size_t b = 0; b < ranges.size(); ++b) {
      const auto [start, n] = ranges[b];
      if (start < 0) continue;
      const Eigen::VectorXd ratio =
          (inflated.diagonal().segment(start, n).array() / C.diagonal().segment(start, n).array())
              .sqrt();
      result_.sigma_inflation[b] = ratio.maxCoeff();
    }
    for (int c = 0; c < kNumCameras; ++c)
      if (offset[c] >= 0)
        intrinsics_covariance_[c] = inflated.block(offset[c], offset[c], size(c), size(c));
    if (extrinsic) {
      intrinsics01_covariance_ = inflated.block(offset[0], offset[1], size(0), size(1));
      intrinsics0_extrinsic_covariance_ = inflated.block(offset[0], e, size(0), 6);
      intrinsics1_extrinsic_covariance_ = inflated.block(offset[1], e, size(1), 6);
      extrinsic_tangent_covariance_ = inflated.block<6, 6>(e, e);
    }
    result_.sigma_inflation_clusters = clusters;
  }

  /// sigma (px, worst direction) of the projection over a grid, for a point at the chosen range
  /// along each cell's ray. With via_extrinsic (camera 1) the point is held in C0 and T_C1_C0
  /// varies with the intrinsics.
  ImageGridMap ProjectionSigmaMap(int c, bool via_extrinsic) const {
    const CameraIntrinsics intrinsics = CurrentIntrinsics(c);
    const Camera camera = *Camera::Create(intrinsics);
    ImageGridMap map = MakeGrid(size_[c].first, size_[c].second, options_.map_cols);
    const int n = camera.num_params();
    const SE3d T_C1_C0 = PoseFromBlock(extrinsic_.data());
    for (int i = 0; i < map.values.rows(); ++i) {
      for (int j = 0; j < map.values.cols(); ++j) {
        Eigen::Vector3d bearing;
        if (!camera.Unproject(Eigen::Vector2d(map.x[j], map.y[i]), &bearing)) continue;
        const Eigen::Vector3d p_C = options_.uncertainty_range_m * bearing;
        Eigen::Vector2d pixel;
        Eigen::Matrix<double, 2, 3> d_point;
        Eigen::Matrix<double, 2, Eigen::Dynamic> d_params;
        if (!camera.Project(p_C, &pixel, &d_point, &d_params)) continue;
        Eigen::Matrix2d S;
        if (!via_extrinsic) {
          S = d_params * intrinsics_covariance_[c] * d_params.transpose();
        } else {
          // p_C1 = R p_C0 + p with R = R_est Exp(phi): d p_C1 / d phi = -R Hat(p_C0), and
          // R Hat(p_C0) = Hat(R p_C0) R = Hat(p_C1 - p) R.
          Eigen::Matrix<double, 3, 6> d_point_d_extrinsic;
          d_point_d_extrinsic.leftCols<3>() =
              -Hat<double>(p_C - T_C1_C0.translation()) * T_C1_C0.R();
          d_point_d_extrinsic.rightCols<3>() = Eigen::Matrix3d::Identity();
          Eigen::Matrix<double, 2, Eigen::Dynamic> J(2, n + 6);
          J.leftCols(n) = d_params;
          J.rightCols<6>() = d_point * d_point_d_extrinsic;
          Eigen::MatrixXd C(n + 6, n + 6);
          C.topLeftCorner(n, n) = intrinsics_covariance_[c];
          C.topRightCorner(n, 6) = intrinsics1_extrinsic_covariance_;
          C.bottomLeftCorner(6, n) = intrinsics1_extrinsic_covariance_.transpose();
          C.bottomRightCorner<6, 6>() = extrinsic_tangent_covariance_;
          S = J * C * J.transpose();
        }
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eigen(S);
        map.values(i, j) = std::sqrt(std::max(0.0, eigen.eigenvalues()(1)));
      }
    }
    return map;
  }

  ImageGridMap CoverageMap(int c) const {
    ImageGridMap map = MakeGrid(size_[c].first, size_[c].second, options_.map_cols);
    map.values.setZero();
    for (const View& view : views_) {
      if (!view.active || view.camera != c) continue;
      std::vector<cv::Point2f> points, hull;
      for (const Eigen::Vector2d& p : view.corners)
        if (p.allFinite()) points.emplace_back(p.x(), p.y());
      cv::convexHull(points, hull);
      for (int i = 0; i < map.values.rows(); ++i)
        for (int j = 0; j < map.values.cols(); ++j)
          if (cv::pointPolygonTest(hull, cv::Point2f(map.x[j], map.y[i]), false) >= 0)
            map.values(i, j) += 1.0;
    }
    return map;
  }

  // ---- Result ------------------------------------------------------------------------------

  void FillResult() {
    const auto cameras = CurrentCameras();
    result_.has_extrinsic = both_;
    std::array<double, kNumCameras> sum_squares = {0.0, 0.0};
    for (size_t v = 0; v < views_.size(); ++v) {
      const View& view = views_[v];
      if (!view.active) continue;
      ImageReport& image = result_.images[view.image];
      const auto residuals = ViewResiduals(view, *cameras[view.camera]);
      double sum = 0.0;
      int inliers = 0;
      for (size_t k = 0; k < residuals.size(); ++k) {
        if (!residuals[k].allFinite()) continue;
        const bool inlier = view.inlier[k];
        result_.residuals.push_back({view.image, static_cast<int>(k), residuals[k], inlier});
        if (!inlier) {
          ++result_.cameras[view.camera].num_outliers;
          continue;
        }
        sum += residuals[k].squaredNorm();
        ++inliers;
      }
      image.num_inliers = inliers;
      image.rms_px = inliers > 0 ? std::sqrt(sum / inliers) : 0.0;
      sum_squares[view.camera] += sum;
      CameraResult& camera = result_.cameras[view.camera];
      ++camera.num_views_used;
      camera.num_corners_used += inliers;
    }
    for (const ImageReport& image : result_.images)
      result_.cameras[image.camera].num_views_found += image.found;
    const double redundancy =
        std::max(1e-6, static_cast<double>(num_residuals_ - num_parameters_) / num_residuals_);
    for (int c = 0; c < kNumCameras; ++c) {
      CameraResult& camera = result_.cameras[c];
      camera.camera = c;
      if (!calibrated_[c]) continue;
      camera.calibrated = true;
      camera.intrinsics = CurrentIntrinsics(c);
      camera.covariance = intrinsics_covariance_[c];
      camera.sigma = camera.covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
      camera.rms_px =
          camera.num_corners_used > 0 ? std::sqrt(sum_squares[c] / camera.num_corners_used) : 0.0;
      camera.noise_sigma_px =
          camera.num_corners_used > 0
              ? std::sqrt(sum_squares[c] / (2.0 * camera.num_corners_used * redundancy))
              : 0.0;
      camera.coverage = CoverageMap(c);
      camera.projection_sigma = ProjectionSigmaMap(c, false);
      if (c == 1 && both_) camera.projection_sigma_via_extrinsic = ProjectionSigmaMap(c, true);
    }
    if (both_) {
      result_.T_C1_C0 = PoseFromBlock(extrinsic_.data());
      // The tangent is [phi; p] (pose_block.h): no conversion.
      result_.extrinsic_covariance = extrinsic_tangent_covariance_;
      const Eigen::Matrix<double, 6, 1> sigma =
          result_.extrinsic_covariance.diagonal().cwiseMax(0.0).cwiseSqrt();
      result_.rotation_sigma_deg = sigma.head<3>() * kRadToDeg;
      result_.translation_sigma_mm = sigma.tail<3>() * 1000.0;
      // [intrinsics 0; intrinsics 1; T_C1_C0 as [phi; p]].
      const Eigen::MatrixXd C = SharedTangentCovariance();
      result_.joint_covariance = 0.5 * (C + C.transpose());
    }
    result_.num_pairs_used = both_ ? CountPairs() : 0;
    for (const Stem& stem : stems_) {
      const bool active = (stem.view[0] >= 0 && views_[stem.view[0]].active) ||
                          (stem.view[1] >= 0 && views_[stem.view[1]].active);
      if (active) result_.board_poses[stem.name] = PoseFromBlock(stem.pose.data());
    }
  }

  const std::vector<BoardObservation>& observations_;
  const CheckerboardSpec board_;
  const CalibrationOptions options_;
  std::vector<Eigen::Vector3d> corners_K_;
  CalibrationResult result_;

  std::array<bool, kNumCameras> calibrated_ = {false, false};
  bool both_ = false;
  int ref_ = 0;  ///< camera whose frame the board poses are expressed in
  std::array<std::pair<int, int>, kNumCameras> size_;
  std::vector<View> views_;
  std::vector<Stem> stems_;
  std::array<std::array<double, kMaxModelParams>, kNumCameras> intrinsics_{};
  std::array<double, kPoseBlockSize> extrinsic_{};
  SE3d T_C1_C0_;
  std::string symmetric_warning_;
  std::array<double, kNumCameras> noise_scale_ = {1.0, 1.0};

  std::unique_ptr<ceres::Problem> problem_;
  int num_residuals_ = 0;
  int num_parameters_ = 0;
  double final_cost_ = 0.0;
  std::array<Eigen::MatrixXd, kNumCameras> intrinsics_covariance_;
  Eigen::Matrix<double, 6, 6> extrinsic_tangent_covariance_ = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::MatrixXd intrinsics1_extrinsic_covariance_;  // tangent of the extrinsic
  Eigen::MatrixXd intrinsics0_extrinsic_covariance_;
  Eigen::MatrixXd intrinsics01_covariance_;
  std::vector<std::vector<ceres::ResidualBlockId>> stem_residuals_;  // per stem, both cameras
};

}  // namespace

std::string ToString(IntrinsicsModel model) {
  switch (model) {
    case IntrinsicsModel::kRadtan5:
      return "radtan5";
    case IntrinsicsModel::kRadtan4:
      return "radtan4";
    case IntrinsicsModel::kEquidistant:
      return "equidistant";
  }
  return "unknown";
}

std::string ToString(const std::array<IntrinsicsModel, 2>& models) {
  if (models[0] == models[1]) return ToString(models[0]);
  return ToString(models[0]) + " (visible), " + ToString(models[1]) + " (thermal)";
}

bool ParseIntrinsicsModel(const std::string& name, IntrinsicsModel* model) {
  for (IntrinsicsModel m :
       {IntrinsicsModel::kRadtan5, IntrinsicsModel::kRadtan4, IntrinsicsModel::kEquidistant}) {
    if (name == ToString(m)) {
      *model = m;
      return true;
    }
  }
  return false;
}

std::string ToString(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kNone:
      return "none";
    case RobustLoss::kHuber:
      return "huber";
    case RobustLoss::kCauchy:
      return "cauchy";
  }
  return "unknown";
}

bool ParseRobustLoss(const std::string& name, RobustLoss* loss) {
  for (RobustLoss l : {RobustLoss::kNone, RobustLoss::kHuber, RobustLoss::kCauchy}) {
    if (name == ToString(l)) {
      *loss = l;
      return true;
    }
  }
  return false;
}

CameraIntrinsics FromModelParams(IntrinsicsModel model, const Eigen::VectorXd& params, int width,
                                 int height) {
  CameraIntrinsics intrinsics;
  intrinsics.model = ModelType(model);
  intrinsics.params = params.head(model == IntrinsicsModel::kRadtan5 ? 9 : 8);
  intrinsics.width = width;
  intrinsics.height = height;
  return intrinsics;
}

CalibrationResult Calibrate(const std::vector<BoardObservation>& observations,
                            const CheckerboardSpec& board, const CalibrationOptions& options) {
  if (!(options.robust_loss_px > 0.0) && options.robust_loss != RobustLoss::kNone)
    throw CalibrationInputError("the robust loss scale must be positive (px)");
  if (!(options.min_coverage >= 0.0 && options.min_coverage <= 1.0))
    throw CalibrationInputError("min_coverage must be in [0, 1]");
  DualProblem problem(observations, board, options);
  try {
    return problem.Run();
  } catch (CalibrationInputError& e) {
    e.warnings = problem.warnings();
    throw;
  }
}

}  // namespace dualspec::calib
