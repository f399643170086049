// The calibration on real images: OpenCV's left/right chessboard samples
// (../shared/data/opencv_stereo_9x6, README there), calibrated as a pair and compared with
// cv::stereoCalibrate on the same images, computed here. Skips when the data is absent.
#include <gtest/gtest.h>

#include <cmath>
#include <iomanip>
#include <iostream>
#include <limits>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/detect/image_set.h"
#include "calib/dualspec/problem.h"
#include "estimation/models/camera/camera.h"
#include "test_support.h"

namespace dualspec::calib {
namespace {

const CheckerboardSpec kBoard{9, 6, 0.025};
const char* const kStems[] = {"01", "02", "03", "04", "05", "06", "07",
                              "08", "09", "11", "12", "13", "14"};

struct OpencvStereo {
  std::vector<std::string> stems;  ///< pairs found by OpenCV in both images
  std::array<std::vector<std::vector<cv::Point2f>>, 2> corners;
  std::array<cv::Mat, 2> K, D;
  cv::Mat R, T;
  double returned_rms = 0.0;
  double rms = 0.0;  ///< per-corner RMS over both cameras
};

/// OpenCV's own pipeline: findChessboardCorners, cornerSubPix with a (2 half_window + 1)^2
/// window, calibrateCamera per camera, then stereoCalibrate with the intrinsics free (5
/// distortion coefficients, the model of radtan5).
OpencvStereo RunOpencv(const std::filesystem::path& images, int half_window) {
  OpencvStereo cv_result;
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<cv::Point3f> board_points;
  for (const Eigen::Vector3d& p : kBoard.CornersInBoard())
    board_points.emplace_back(p.x(), p.y(), p.z());
  cv::Size size;
  for (const char* stem : kStems) {
    std::array<std::vector<cv::Point2f>, 2> found;
    bool ok = true;
    for (int c = 0; c < 2 && ok; ++c) {
      const cv::Mat gray =
          cv::imread((images / ((c == 0 ? "left" : "right") + std::string(stem) + ".jpg")).string(),
                     cv::IMREAD_GRAYSCALE);
      size = gray.size();
      ok = cv::findChessboardCorners(gray, cv::Size(kBoard.cols, kBoard.rows), found[c],
                                     cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
      if (ok) {
        cv::cornerSubPix(
            gray, found[c], cv::Size(half_window, half_window), cv::Size(-1, -1),
            cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 30, 0.01));
      }
    }
    if (!ok) continue;
    cv_result.stems.push_back(stem);
    for (int c = 0; c < 2; ++c) cv_result.corners[c].push_back(found[c]);
    object.push_back(board_points);
  }
  for (int c = 0; c < 2; ++c) {
    std::vector<cv::Mat> rvecs, tvecs;
    cv::calibrateCamera(object, cv_result.corners[c], size, cv_result.K[c], cv_result.D[c], rvecs,
                        tvecs);
  }
  cv::Mat E, F;
  cv_result.returned_rms = cv::stereoCalibrate(
      object, cv_result.corners[0], cv_result.corners[1], cv_result.K[0], cv_result.D[0],
      cv_result.K[1], cv_result.D[1], size, cv_result.R, cv_result.T, E, F,
      cv::CALIB_USE_INTRINSIC_GUESS,
      cv::TermCriteria(cv::TermCriteria::COUNT + cv::TermCriteria::EPS, 200, 1e-12));
  // stereoCalibrate returns sqrt(sum of squared corner errors / number of corners) over both
  // cameras at its solution: the per-corner RMS OurRms computes.
  cv_result.rms = cv_result.returned_rms;
  return cv_result;
}

/// Per-corner RMS over both cameras of our solution, over every corner of the used images.
double OurRms(const CalibrationResult& result, bool inliers_only) {
  double sum = 0.0;
  int n = 0;
  for (const CornerResidual& r : result.residuals) {
    if (inliers_only && !r.inlier) continue;
    sum += r.residual_px.squaredNorm();
    ++n;
  }
  return std::sqrt(sum / n);
}

TEST(CalibrationRealDataTest, OpencvStereoPairNoWorseThanStereoCalibrate) {
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const std::filesystem::path images = shared_data_dir / "images";
  // OpenCV at its best on these images: the sub-pixel window of its stereo_calib sample
  // (half-size 11, 23x23 pixels) and two smaller ones; the lowest RMS is the reference.
  OpencvStereo opencv;
  opencv.rms = std::numeric_limits<double>::infinity();
  for (int half_window : {11, 5, 2}) {
    OpencvStereo candidate = RunOpencv(images, half_window);
    std::cout << "stereoCalibrate, cornerSubPix window " << 2 * half_window + 1 << "x"
              << 2 * half_window + 1 << ": " << candidate.stems.size() << " pairs, RMS "
              << candidate.rms << " px\n";
    if (candidate.rms < opencv.rms) opencv = std::move(candidate);
  }
  ASSERT_GE(opencv.stems.size(), 10u);

  // 1. The solver alone: OpenCV's corners, plain least squares on every corner (what
  //    stereoCalibrate minimises). Ours must reach the same minimum or a lower one.
  std::vector<BoardObservation> observations;
  for (size_t i = 0; i < opencv.stems.size(); ++i) {
    for (int c = 0; c < 2; ++c) {
      BoardObservation obs;
      obs.stem = opencv.stems[i];
      obs.camera = c;
      obs.image_path = (c == 0 ? "left" : "right") + obs.stem + ".jpg";
      obs.image_width = 640;
      obs.image_height = 480;
      obs.found = true;
      for (const cv::Point2f& p : opencv.corners[c][i]) obs.corners.emplace_back(p.x, p.y);
      observations.push_back(obs);
    }
  }
  CalibrationOptions plain;
  plain.robust_loss = RobustLoss::kNone;
  plain.outlier_k = 0.0;
  plain.min_coverage = 0.0;
  plain.estimate_noise = false;  // one weight for all corners, as stereoCalibrate
  const CalibrationResult same_corners = Calibrate(observations, kBoard, plain);
  ASSERT_EQ(same_corners.num_pairs_used, static_cast<int>(opencv.stems.size()));
  const double ours_same = OurRms(same_corners, false);
  std::cout << std::setprecision(7) << "same corners (" << opencv.stems.size()
            << " pairs): stereoCalibrate RMS " << opencv.rms << " px, ours " << ours_same
            << " px; fx left " << opencv.K[0].at<double>(0, 0) << " vs "
            << same_corners.cameras[0].intrinsics.params[0] << " +- "
            << same_corners.cameras[0].sigma[0] << ", baseline " << cv::norm(opencv.T) * 1000
            << " vs " << same_corners.T_C1_C0.translation().norm() * 1000 << " mm\n";
  EXPECT_LE(ours_same, opencv.rms * (1.0 + 1e-6));
  // Same data, same model: the parameters agree to a fraction of their sigma scale.
  EXPECT_NEAR(same_corners.cameras[0].intrinsics.params[0], opencv.K[0].at<double>(0, 0),
              3.0 * same_corners.cameras[0].sigma[0]);
  EXPECT_NEAR(same_corners.T_C1_C0.translation().norm(), cv::norm(opencv.T), 1e-3);

  // 2. The whole pipeline: our detection and our defaults (robust loss, outlier rejection,
  //    coverage threshold) against OpenCV's pipeline above.
  const std::filesystem::path set_dir = dualspec::testing::ScratchDir("set");
  for (const char* folder : {"visible", "thermal"})
    std::filesystem::create_directories(set_dir / folder);
  for (const char* stem : kStems) {
    std::filesystem::copy_file(images / ("left" + std::string(stem) + ".jpg"),
                               set_dir / "visible" / (std::string(stem) + ".jpg"));
    std::filesystem::copy_file(images / ("right" + std::string(stem) + ".jpg"),
                               set_dir / "thermal" / (std::string(stem) + ".jpg"));
  }
  const ImageSet set = ListImageSet(set_dir, kBoard);
  ImageSetDetectionOptions detection;
  detection.camera[1].polarity = Polarity::kNormal;  // both are visible-light cameras here
  const std::vector<BoardObservation> detected = DetectImageSet(set, detection);
  const CalibrationResult ours = Calibrate(detected, kBoard, CalibrationOptions());
  const double ours_inliers = OurRms(ours, true);
  const double ours_all = OurRms(ours, false);
  std::cout << "pipeline: ours " << ours.num_pairs_used << " pairs, RMS " << ours_inliers
            << " px over inliers, " << ours_all << " px over all corners of the used images ("
            << ours.cameras[0].num_outliers + ours.cameras[1].num_outliers << " outliers); OpenCV "
            << opencv.rms << " px; fx left " << ours.cameras[0].intrinsics.params[0] << " +- "
            << ours.cameras[0].sigma[0] << ", T_C1_C0 rotation sigma "
            << ours.rotation_sigma_deg.transpose() << " deg, translation sigma "
            << ours.translation_sigma_mm.transpose() << " mm, " << ours.solve_seconds << " s\n";
  EXPECT_GE(ours.num_pairs_used, 10);
  EXPECT_LE(ours_inliers, opencv.rms);
  EXPECT_LE(ours_all, opencv.rms);
  EXPECT_NEAR(ours.T_C1_C0.translation().norm(), cv::norm(opencv.T), 2e-3);
}

}  // namespace
}  // namespace dualspec::calib
