// Detection on the real LWIR set ../shared/data/lwir_calib_jku_drone (43 views 640x512 of a
// heated 8x7 board from a drone: inverted polarity, dark border, cracks, partial and distant
// views). OpenCV (findChessboardCorners on the inverted image, as the data's README did) finds 17
// boards; we must find at least 26 and give a reason for every other image. As a check of the
// corners, a plain OpenCV calibration on our corners reprojects better than on OpenCV's.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <thread>

#include "calib/detect/checkerboard_detector.h"
#include "calib/dualspec/problem.h"
#include "tests/test_support.h"

namespace dualspec::calib {
namespace {

double CalibrationRms(const std::vector<std::vector<Eigen::Vector2d>>& views,
                      const CheckerboardSpec& board, cv::Size size) {
  std::vector<std::vector<cv::Point3f>> object;
  std::vector<std::vector<cv::Point2f>> image;
  for (const auto& corners : views) {
    std::vector<cv::Point3f> o;
    std::vector<cv::Point2f> i;
    for (int r = 0; r < board.rows; ++r) {
      for (int c = 0; c < board.cols; ++c) {
        const Eigen::Vector3d p = board.CornerInBoard(c, r);
        o.emplace_back(static_cast<float>(p.x()), static_cast<float>(p.y()), 0.0f);
        const Eigen::Vector2d& q = corners[board.Index(c, r)];
        i.emplace_back(static_cast<float>(q.x()), static_cast<float>(q.y()));
      }
    }
    object.push_back(o);
    image.push_back(i);
  }
  cv::Mat K, dist;
  std::vector<cv::Mat> rvecs, tvecs;
  return cv::calibrateCamera(object, image, size, K, dist, rvecs, tvecs);
}

TEST(JkuDetection, FindsAtLeast26BoardsAndExplainsTheRest) {
  DUALSPEC_REQUIRE_SHARED_DATA("lwir_calib_jku_drone");
  const CheckerboardSpec board{8, 7, 0.05};
  std::vector<std::filesystem::path> files;
  for (const auto& item : std::filesystem::directory_iterator(shared_data_dir / "thermal")) {
    if (item.path().extension() == ".png") files.push_back(item.path());
  }
  std::sort(files.begin(), files.end());
  ASSERT_EQ(files.size(), 43u);

  // Ours, in parallel; the polarity is not given (the detector tries both).
  const auto start = std::chrono::steady_clock::now();
  std::vector<BoardObservation> observations(files.size());
  std::atomic<size_t> next{0};
  const auto worker = [&]() {
    for (size_t i = next++; i < files.size(); i = next++) {
      observations[i] = DetectCheckerboardInFile(files[i], board, 1);
    }
  };
  std::vector<std::thread> threads;
  const unsigned num_threads = std::max(1u, std::thread::hardware_concurrency());
  for (unsigned t = 1; t < num_threads; ++t) threads.emplace_back(worker);
  worker();
  for (std::thread& t : threads) t.join();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  // OpenCV's reference pipeline from the README: the classic detector on the inverted image,
  // then cornerSubPix (11x11, as in OpenCV's calibration sample).
  int opencv_found = 0;
  std::vector<std::vector<Eigen::Vector2d>> opencv_corners, ours_on_opencv_views, ours_all;
  std::map<std::string, int> reasons;
  for (size_t i = 0; i < files.size(); ++i) {
    const cv::Mat image = cv::imread(files[i].string(), cv::IMREAD_GRAYSCALE);
    ASSERT_FALSE(image.empty());
    std::vector<cv::Point2f> found;
    const bool opencv =
        cv::findChessboardCorners(255 - image, cv::Size(board.cols, board.rows), found,
                                  cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE);
    const BoardObservation& obs = observations[i];
    std::printf("%s %-7s %s\n", files[i].filename().string().c_str(), obs.found ? "found" : "-",
                obs.found ? obs.detection_method.c_str() : obs.reason.c_str());
    if (obs.found) {
      ours_all.push_back(obs.corners);
      EXPECT_EQ(obs.corners.size(), 56u);
      for (size_t k = 0; k < obs.corners.size(); ++k) {
        EXPECT_TRUE(obs.corners[k].x() > -0.5 && obs.corners[k].x() < 639.5 &&
                    obs.corners[k].y() > -0.5 && obs.corners[k].y() < 511.5);
        EXPECT_TRUE(std::isfinite(obs.corner_sigma_px[k]) && obs.corner_sigma_px[k] > 0.0);
      }
      // 8 + 7 is odd, but without the polarity the colours cannot fix the order.
      EXPECT_TRUE(obs.ambiguous_180);
      EXPECT_TRUE(obs.order_from_assumed_polarity);
    } else {
      EXPECT_FALSE(obs.reason.empty()) << files[i];
      ++reasons[obs.reason.substr(0, obs.reason.find(':'))];
    }
    if (opencv) {
      ++opencv_found;
      cv::cornerSubPix(image, found, cv::Size(5, 5), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 30, 0.01));
      std::vector<Eigen::Vector2d> corners;
      for (const cv::Point2f& p : found) corners.emplace_back(p.x, p.y);
      opencv_corners.push_back(corners);
      // Where OpenCV finds the board, so do we (and can be compared on the same views).
      EXPECT_TRUE(obs.found) << files[i];
      if (obs.found) ours_on_opencv_views.push_back(obs.corners);
    }
  }
  const int ours_found = static_cast<int>(ours_all.size());
  std::printf("JKU LWIR: ours %d of 43 boards, OpenCV %d; %.1f s for the set on %u threads\n",
              ours_found, opencv_found, seconds, num_threads);
  for (const auto& [reason, count] : reasons) std::printf("  %2d x %s\n", count, reason.c_str());
  EXPECT_EQ(opencv_found, 17);  // the README's figure
  EXPECT_GE(ours_found, 26);

  // A plain OpenCV calibration (5 coefficients) on the same 17 views: our corners reproject
  // better than OpenCV's own.
  if (ours_on_opencv_views.size() == opencv_corners.size()) {
    const cv::Size size(640, 512);
    const double rms_opencv = CalibrationRms(opencv_corners, board, size);
    const double rms_ours_same = CalibrationRms(ours_on_opencv_views, board, size);
    const double rms_ours_all = CalibrationRms(ours_all, board, size);
    std::printf(
        "calibrateCamera RMS: OpenCV corners %.3f px (17 views), ours %.3f px (same 17), "
        "ours %.3f px (all %d)\n",
        rms_opencv, rms_ours_same, rms_ours_all, ours_found);
    EXPECT_LT(rms_ours_same, rms_opencv);
    EXPECT_LT(rms_ours_all, 0.45);
  }

  // Our calibration of the thermal camera from these detections (as `dualspec calibrate
  // --images SET --min_coverage 0` does with the images in SET/thermal). The drone's views are
  // distant, so the thesis' 40% coverage rule would drop most of them; the outlier rejection
  // removes corners damaged by the cracks and debris on the board.
  for (BoardObservation& obs : observations) obs.camera = 1;
  CalibrationOptions options;
  options.min_coverage = 0.0;
  options.num_threads = 2;
  const CalibrationResult result = Calibrate(observations, board, options);
  const CameraResult& thermal = result.cameras[1];
  ASSERT_TRUE(thermal.calibrated);
  double sum_all = 0.0;
  for (const CornerResidual& r : result.residuals) sum_all += r.residual_px.squaredNorm();
  const double rms_all_corners = std::sqrt(sum_all / result.residuals.size());
  std::printf(
      "dualspec calibrate (radtan5): %d views used, RMS %.3f px over %d inlier corners (%d "
      "outliers; %.3f px over all corners), fx %.1f +- %.1f, fy %.1f, cx %.1f, cy %.1f\n",
      thermal.num_views_used, thermal.rms_px, thermal.num_corners_used, thermal.num_outliers,
      rms_all_corners, thermal.intrinsics.params[0], thermal.sigma[0], thermal.intrinsics.params[1],
      thermal.intrinsics.params[2], thermal.intrinsics.params[3]);
  EXPECT_EQ(thermal.num_views_used, ours_found);
  EXPECT_LE(thermal.rms_px, 0.45);
}

}  // namespace
}  // namespace dualspec::calib
