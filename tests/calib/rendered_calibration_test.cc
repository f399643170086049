// Acceptance of the dual-spectrum calibration on rendered sets (issue #3): images rendered with
// ground truth (calib/render), detected and calibrated by the same library calls the calibrate
// command makes, then compared with the true cameras and extrinsic.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "calib/detect/image_set.h"
#include "calib/dualspec/model_error.h"
#include "calib/dualspec/problem.h"
#include "calib/render/board_renderer.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"
#include "tests/test_support.h"

namespace dualspec::calib {
namespace {

namespace fs = std::filesystem;

struct RenderedCase {
  std::string name;
  int thermal_width = 160;
  bool inverted = false;
  CheckerboardSpec board;
  uint64_t seed = 1;
  int pairs = 40;
  IntrinsicsModel thermal_model = IntrinsicsModel::kRadtan5;
  /// Extrinsic rotation tolerance: 0.1 deg, except where the thermal corner noise makes the
  /// reported sigma itself larger (80x60, see docs/calibration.md).
  double max_extrinsic_deg = 0.1;
};

struct CaseFigures {
  int fully_in_view[2] = {0, 0};
  int found_of_fully_in_view[2] = {0, 0};
  ModelError model_error[2];
  double predicted_model_error_px[2] = {0.0, 0.0};
  double extrinsic_angle_deg = 0.0;
  double extrinsic_distance_mm = 0.0;
  /// Squared Mahalanobis distance of the extrinsic error under its reported covariance (6 dof).
  double extrinsic_mahalanobis2 = 0.0;
  Eigen::Vector3d rotation_sigma_deg = Eigen::Vector3d::Zero();
};

struct RenderedRun {
  CalibrationSetSimulation sim;
  std::vector<SimulatedView> views;
  std::vector<BoardObservation> observations;
  CalibrationResult result;
};

// Renders the set into `scratch`/name, detects and calibrates it as `dualspec calibrate` does,
// and removes the images again unless asked to keep them.
RenderedRun RenderDetectCalibrate(const RenderedCase& c, const fs::path& scratch,
                                  bool keep_images = false) {
  RenderedRun run;
  CalibrationSetSimulation& sim = run.sim;
  sim.rig = DefaultSimulationRig(c.thermal_width);
  sim.board = c.board;
  SensorModel thermal = DefaultThermalSensor();
  thermal.inverted_polarity = c.inverted;
  sim.sensors = {DefaultVisibleSensor(), thermal};
  sim.num_pairs = c.pairs;
  sim.seed = c.seed;
  sim.num_threads = 2;
  const fs::path set_dir = scratch / c.name;
  run.views = WriteSimulatedCalibrationSet(sim, set_dir);

  const ImageSet set = ListImageSet(set_dir);
  ImageSetDetectionOptions detection;
  detection.num_threads = 2;
  detection.progress = [](const DetectionProgress&) {};
  run.observations = DetectImageSet(set, detection);
  if (!keep_images) fs::remove_all(set_dir);

  CalibrationOptions options;
  options.num_threads = 2;
  options.models[1] = c.thermal_model;
  run.result = Calibrate(run.observations, sim.board, options);
  return run;
}

CaseFigures RunCase(const RenderedCase& c, const fs::path& scratch) {
  const RenderedRun run = RenderDetectCalibrate(c, scratch);
  const CalibrationSetSimulation& sim = run.sim;
  const std::vector<SimulatedView>& views = run.views;
  const std::vector<BoardObservation>& observations = run.observations;
  const CalibrationResult& result = run.result;
  CaseFigures figures;
  for (const BoardObservation& obs : observations) {
    const auto view = std::find_if(views.begin(), views.end(),
                                   [&](const SimulatedView& v) { return v.stem == obs.stem; });
    if (view == views.end() || !view->fully_in_view[obs.camera]) continue;
    ++figures.fully_in_view[obs.camera];
    figures.found_of_fully_in_view[obs.camera] += obs.found;
  }

  for (int camera = 0; camera < 2; ++camera) {
    EXPECT_TRUE(result.cameras[camera].calibrated) << c.name << " camera " << camera;
    if (!result.cameras[camera].calibrated) continue;
    std::vector<std::vector<Eigen::Vector2d>> boards;
    for (const SimulatedView& v : views) boards.push_back(v.corners[camera]);
    const CameraIntrinsics& truth = sim.rig.cameras[camera];
    const std::vector<Eigen::Vector2d> pixels =
        CoveredPixels(boards, truth.width, truth.height, truth.width >= 320 ? 4.0 : 1.0);
    figures.model_error[camera] =
        ComputeModelError(truth, result.cameras[camera].intrinsics, pixels);
    figures.predicted_model_error_px[camera] = PredictedModelErrorRms(
        result.cameras[camera].intrinsics, result.cameras[camera].covariance, pixels);
  }
  EXPECT_TRUE(result.has_extrinsic) << c.name;
  const SE3d error = result.T_C1_C0 * sim.rig.T_Ci_C0[1].inverse();
  figures.extrinsic_angle_deg = LogQuaternion(error.rotation()).norm() * kRadToDeg;
  figures.extrinsic_distance_mm =
      1e3 * (result.T_C1_C0.translation() - sim.rig.T_Ci_C0[1].translation()).norm();
  // The covariance is of [phi; p] with R_true = R_est Exp(phi).
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = LogQuaternion(
      Eigen::Quaterniond(result.T_C1_C0.rotation().conjugate() * sim.rig.T_Ci_C0[1].rotation()));
  e.tail<3>() = sim.rig.T_Ci_C0[1].translation() - result.T_C1_C0.translation();
  figures.extrinsic_mahalanobis2 = e.dot(result.extrinsic_covariance.ldlt().solve(e));
  figures.rotation_sigma_deg = result.rotation_sigma_deg;
  std::printf(
      "%-22s found %d/%d visible, %d/%d thermal; model error visible %.4f px (sigma predicts "
      "%.4f), thermal %.4f px (%.4f); extrinsic %.4f deg, %.3f mm (sigma %.3f %.3f %.3f deg, "
      "Mahalanobis^2 %.1f); flipped %d\n",
      c.name.c_str(), figures.found_of_fully_in_view[0], figures.fully_in_view[0],
      figures.found_of_fully_in_view[1], figures.fully_in_view[1], figures.model_error[0].rms_px,
      figures.predicted_model_error_px[0], figures.model_error[1].rms_px,
      figures.predicted_model_error_px[1], figures.extrinsic_angle_deg,
      figures.extrinsic_distance_mm, figures.rotation_sigma_deg.x(), figures.rotation_sigma_deg.y(),
      figures.rotation_sigma_deg.z(), figures.extrinsic_mahalanobis2, result.num_flipped);
  return figures;
}

class RenderedCalibrationTest : public ::testing::TestWithParam<RenderedCase> {};

TEST_P(RenderedCalibrationTest, MeetsTheAcceptanceFigures) {
  const RenderedCase& c = GetParam();
  const fs::path scratch = testing::ScratchDir("rendered_" + c.name);
  const CaseFigures f = RunCase(c, scratch);
  fs::remove_all(scratch);
  for (int camera = 0; camera < 2; ++camera) {
    ASSERT_GE(f.fully_in_view[camera], 40) << "the set must hold >= 40 boards fully in view";
    EXPECT_GE(f.found_of_fully_in_view[camera], 0.98 * f.fully_in_view[camera])
        << "camera " << camera;
  }
  EXPECT_LE(f.model_error[0].rms_px, 0.10);
  EXPECT_LE(f.model_error[1].rms_px, 0.30);
  EXPECT_EQ(f.model_error[0].num_failed, 0);
  EXPECT_EQ(f.model_error[1].num_failed, 0);
  EXPECT_LE(f.extrinsic_angle_deg, c.max_extrinsic_deg);
  EXPECT_LE(f.extrinsic_distance_mm, 1.0);
  // The error is one the reported covariance allows: chi-square 6 dof, 99.9% quantile 22.5.
  EXPECT_LT(f.extrinsic_mahalanobis2, 22.5);
}

INSTANTIATE_TEST_SUITE_P(
    Sets, RenderedCalibrationTest,
    ::testing::Values(RenderedCase{"thermal160_board9x6", 160, false, {9, 6, 0.04}, 11},
                      RenderedCase{"thermal160_board8x6", 160, false, {8, 6, 0.04}, 12},
                      RenderedCase{"thermal80inv_board9x6",
                                   80,
                                   true,
                                   {9, 6, 0.04},
                                   13,
                                   60,
                                   IntrinsicsModel::kRadtan4,
                                   0.25},
                      RenderedCase{"thermal80inv_board8x6",
                                   80,
                                   true,
                                   {8, 6, 0.04},
                                   14,
                                   60,
                                   IntrinsicsModel::kRadtan4,
                                   0.25}),
    [](const ::testing::TestParamInfo<RenderedCase>& info) { return info.param.name; });

}  // namespace
}  // namespace dualspec::calib

namespace dualspec::calib {
namespace {

// Over 20 rendered sets, the reported sigmas match the actual errors: the RMS of error / sigma of
// the focal lengths, the principal points and the six extrinsic components lies in [0.7, 1.5].
// Smaller sets (20 pairs) keep the run short; honesty does not depend on the set's size.
TEST(RenderedCalibrationSigmaTest, ReportedSigmasMatchTheErrors) {
  const fs::path scratch = testing::ScratchDir("rendered_sigma");
  std::vector<double> focal, principal, extrinsic;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const RenderedCase c{
        "sigma_seed" + std::to_string(seed), 160, false, {9, 6, 0.04}, 100 + seed, 20};
    const RenderedRun run = RenderDetectCalibrate(c, scratch);
    for (int camera = 0; camera < 2; ++camera) {
      const CameraResult& cam = run.result.cameras[camera];
      ASSERT_TRUE(cam.calibrated) << "seed " << seed << " camera " << camera;
      const Eigen::VectorXd& truth = run.sim.rig.cameras[camera].params;
      for (int i = 0; i < 4; ++i) {
        const double z = (cam.intrinsics.params[i] - truth[i]) / cam.sigma[i];
        (i < 2 ? focal : principal).push_back(z);
      }
    }
    ASSERT_TRUE(run.result.has_extrinsic);
    const SE3d& truth = run.sim.rig.T_Ci_C0[1];
    const SE3d& estimate = run.result.T_C1_C0;
    Eigen::Matrix<double, 6, 1> e;
    e.head<3>() =
        LogQuaternion(Eigen::Quaterniond(estimate.rotation().conjugate() * truth.rotation()));
    e.tail<3>() = truth.translation() - estimate.translation();
    for (int i = 0; i < 6; ++i)
      extrinsic.push_back(e[i] / std::sqrt(run.result.extrinsic_covariance(i, i)));
  }
  fs::remove_all(scratch);
  const auto rms = [](const std::vector<double>& z) {
    double sum = 0.0;
    for (double v : z) sum += v * v;
    return std::sqrt(sum / static_cast<double>(z.size()));
  };
  std::printf(
      "error/sigma RMS over 20 rendered sets: focal %.3f (%zu), principal point %.3f "
      "(%zu), extrinsic %.3f (%zu)\n",
      rms(focal), focal.size(), rms(principal), principal.size(), rms(extrinsic), extrinsic.size());
  for (const auto* z : {&focal, &principal, &extrinsic}) {
    EXPECT_GE(rms(*z), 0.7);
    EXPECT_LE(rms(*z), 1.5);
  }
}

}  // namespace
}  // namespace dualspec::calib

namespace dualspec::calib {
namespace {

// mrcal's corners file (filename x y level) from OpenCV's detector, the way a user of mrcal
// would make it: findChessboardCornersSB on every visible image. Returns the boards found.
int WriteOpenCvCornersForMrcal(const fs::path& image_dir, const CheckerboardSpec& board,
                               const fs::path& vnl) {
  std::ofstream out(vnl);
  out << "# filename x y level\n";
  int found = 0;
  std::vector<fs::path> images;
  for (const auto& entry : fs::directory_iterator(image_dir)) images.push_back(entry.path());
  std::sort(images.begin(), images.end());
  for (const fs::path& file : images) {
    const cv::Mat image = cv::imread(file.string(), cv::IMREAD_GRAYSCALE);
    std::vector<cv::Point2f> corners;
    const bool ok = !image.empty() &&
                    cv::findChessboardCornersSB(image, cv::Size(board.cols, board.rows), corners,
                                                cv::CALIB_CB_EXHAUSTIVE | cv::CALIB_CB_ACCURACY);
    if (!ok) {
      out << file.filename().string() << " - - -\n";
      continue;
    }
    ++found;
    char line[64];
    for (const cv::Point2f& p : corners) {
      std::snprintf(line, sizeof(line), " %.4f %.4f 0\n", p.x, p.y);
      out << file.filename().string() << line;
    }
  }
  return found;
}

// The 'intrinsics' list of a .cameramodel file (a Python literal).
std::vector<double> ReadMrcalIntrinsics(const fs::path& cameramodel) {
  const std::string s = ::dualspec::testing::ReadText(cameramodel);
  const size_t key = s.find("'intrinsics':");
  if (key == std::string::npos) return {};
  const size_t open = s.find('[', key), close = s.find(']', key);
  std::string list = s.substr(open + 1, close - open - 1);
  std::replace(list.begin(), list.end(), ',', ' ');
  std::istringstream values(list);
  std::vector<double> out;
  for (double v; values >> v;) out.push_back(v);
  return out;
}

// Issue #3: the visible model error is no worse than mrcal's (Debian's mrcal 2.2) on the same
// rendered set when mrcal is fed OpenCV's corners, with the same lens model (radtan5 =
// LENSMODEL_OPENCV5).
TEST(RenderedCalibrationMrcalTest, VisibleModelErrorNoWorseThanMrcalOnOpenCvCorners) {
  if (std::system("command -v mrcal-calibrate-cameras > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "mrcal-calibrate-cameras not installed (Debian package mrcal)";
  const fs::path scratch = testing::ScratchDir("rendered_mrcal");
  const RenderedCase c{"mrcal_set", 160, false, {9, 6, 0.04}, 21, 40};
  const RenderedRun run = RenderDetectCalibrate(c, scratch, /*keep_images=*/true);
  const fs::path visible = scratch / c.name / "visible";
  const fs::path vnl = scratch / "opencv_corners.vnl";
  const int found = WriteOpenCvCornersForMrcal(visible, run.sim.board, vnl);
  ASSERT_GE(found, 20) << "OpenCV found too few boards for a comparison";
  const CameraIntrinsics& truth = run.sim.rig.cameras[0];
  const std::string command =
      "cd '" + visible.string() + "' && mrcal-calibrate-cameras --corners-cache '" + vnl.string() +
      "' --lensmodel LENSMODEL_OPENCV5 --focal " + std::to_string(truth.params[0]) +
      " --object-spacing " + std::to_string(run.sim.board.square_size) + " --object-width-n " +
      std::to_string(run.sim.board.cols) + " --object-height-n " +
      std::to_string(run.sim.board.rows) + " --outdir '" + scratch.string() + "' '*.png' > '" +
      (scratch / "mrcal.log").string() + "' 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << "mrcal failed; see " << scratch / "mrcal.log";
  const std::vector<double> mrcal = ReadMrcalIntrinsics(scratch / "camera-0.cameramodel");
  ASSERT_EQ(mrcal.size(), 9u);
  CameraIntrinsics mrcal_model = truth;
  mrcal_model.params = Eigen::Map<const Eigen::VectorXd>(mrcal.data(), 9);

  std::vector<std::vector<Eigen::Vector2d>> boards;
  for (const SimulatedView& v : run.views) boards.push_back(v.corners[0]);
  const std::vector<Eigen::Vector2d> pixels = CoveredPixels(boards, truth.width, truth.height, 4.0);
  const ModelError ours = ComputeModelError(truth, run.result.cameras[0].intrinsics, pixels);
  const ModelError theirs = ComputeModelError(truth, mrcal_model, pixels);
  std::printf(
      "visible model error: dualspec %.4f px, mrcal 2.2 on OpenCV corners (%d boards) "
      "%.4f px\n",
      ours.rms_px, found, theirs.rms_px);
  EXPECT_LE(ours.rms_px, theirs.rms_px);
  fs::remove_all(scratch);
}

}  // namespace
}  // namespace dualspec::calib
