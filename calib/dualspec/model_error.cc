#include "calib/dualspec/model_error.h"

#include <glog/logging.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "estimation/models/camera/camera.h"

namespace dualspec::calib {

std::vector<Eigen::Vector2d> CoveredPixels(const std::vector<std::vector<Eigen::Vector2d>>& boards,
                                           int width, int height, double step_px) {
  CHECK_GT(step_px, 0.0);
  std::vector<std::vector<cv::Point2f>> hulls;
  for (const auto& board : boards) {
    std::vector<cv::Point2f> points;
    for (const Eigen::Vector2d& p : board)
      if (p.allFinite()) points.emplace_back(p.x(), p.y());
    if (points.size() < 3) continue;
    hulls.emplace_back();
    cv::convexHull(points, hulls.back());
  }
  std::vector<Eigen::Vector2d> pixels;
  for (double y = 0.0; y <= height - 1; y += step_px) {
    for (double x = 0.0; x <= width - 1; x += step_px) {
      for (const auto& hull : hulls) {
        if (cv::pointPolygonTest(hull, cv::Point2f(x, y), false) >= 0) {
          pixels.emplace_back(x, y);
          break;
        }
      }
    }
  }
  return pixels;
}

ModelError ComputeModelError(const CameraIntrinsics& truth, const CameraIntrinsics& estimate,
                             const std::vector<Eigen::Vector2d>& pixels) {
  std::string error;
  const auto true_camera = Camera::Create(truth, &error);
  CHECK(true_camera) << "true intrinsics: " << error;
  const auto estimated_camera = Camera::Create(estimate, &error);
  CHECK(estimated_camera) << "estimated intrinsics: " << error;
  ModelError result;
  double sum = 0.0;
  for (const Eigen::Vector2d& u : pixels) {
    Eigen::Vector3d ray;
    Eigen::Vector2d pixel;
    if (!true_camera->Unproject(u, &ray) || !estimated_camera->Project(ray, &pixel)) {
      ++result.num_failed;
      continue;
    }
    const double e = (pixel - u).norm();
    sum += e * e;
    result.max_px = std::max(result.max_px, e);
    ++result.num_pixels;
  }
  result.rms_px = result.num_pixels > 0 ? std::sqrt(sum / result.num_pixels) : 0.0;
  return result;
}

double PredictedModelErrorRms(const CameraIntrinsics& estimate, const Eigen::MatrixXd& covariance,
                              const std::vector<Eigen::Vector2d>& pixels) {
  std::string error;
  const auto camera = Camera::Create(estimate, &error);
  CHECK(camera) << "estimated intrinsics: " << error;
  CHECK_EQ(covariance.rows(), camera->num_params());
  double sum = 0.0;
  int n = 0;
  for (const Eigen::Vector2d& u : pixels) {
    Eigen::Vector3d ray;
    Eigen::Vector2d pixel;
    Eigen::Matrix<double, 2, Eigen::Dynamic> J;
    if (!camera->Unproject(u, &ray) || !camera->Project(ray, &pixel, nullptr, &J)) continue;
    sum += (J * covariance * J.transpose()).trace();
    ++n;
  }
  return n > 0 ? std::sqrt(sum / n) : 0.0;
}

}  // namespace dualspec::calib
