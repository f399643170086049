#include "estimation/models/camera/camera.h"

#include <cmath>
#include <sstream>
#include <utility>

namespace dualspec {
namespace {

/// Parameters of the templated model: a 4-coefficient radtan gets k3 = 0.
Eigen::VectorXd ModelParams(const CameraIntrinsics& intrinsics) {
  if (intrinsics.model == CameraModelType::kPinholeRadtan && intrinsics.params.size() == 8) {
    Eigen::VectorXd params = Eigen::VectorXd::Zero(PinholeRadtan<double>::kNumParams);
    params.head<8>() = intrinsics.params;
    return params;
  }
  return intrinsics.params;
}

}  // namespace

const char* DistortionModelName(CameraModelType type) {
  switch (type) {
    case CameraModelType::kPinholeRadtan:
      return "radtan";
    case CameraModelType::kPinholeEquidistant:
      return "equidistant";
  }
  return "unknown";
}

std::string ValidateCameraIntrinsics(const CameraIntrinsics& intrinsics) {
  std::ostringstream error;
  const Eigen::Index count = intrinsics.params.size();
  switch (intrinsics.model) {
    case CameraModelType::kPinholeRadtan:
      if (count != 8 && count != 9) {
        error << "pinhole-radtan needs 8 or 9 parameters [fx, fy, cx, cy, k1, k2, p1, p2(, k3)], "
                 "got "
              << count;
      }
      break;
    case CameraModelType::kPinholeEquidistant:
      if (count != 8) {
        error << "pinhole-equidistant needs 8 parameters [fx, fy, cx, cy, k1, k2, k3, k4], got "
              << count;
      }
      break;
    default:
      error << "unknown camera model " << static_cast<int>(intrinsics.model);
  }
  if (!error.str().empty()) return error.str();
  for (Eigen::Index i = 0; i < count; ++i) {
    if (!std::isfinite(intrinsics.params[i])) {
      error << "parameter " << i << " is not finite (" << intrinsics.params[i] << ")";
      return error.str();
    }
  }
  if (!(intrinsics.params[0] > 0.0) || !(intrinsics.params[1] > 0.0)) {
    error << "focal lengths must be positive, got fx = " << intrinsics.params[0]
          << ", fy = " << intrinsics.params[1];
    return error.str();
  }
  if (intrinsics.width <= 0 || intrinsics.height <= 0) {
    error << "resolution must be positive, got " << intrinsics.width << " x " << intrinsics.height;
    return error.str();
  }
  return "";
}

std::string ValidateCameraRig(const CameraRig& rig) {
  std::ostringstream error;
  const size_t n = rig.cameras.size();
  if (n == 0) return "the rig has no cameras";
  if (rig.names.size() != n || rig.T_Ci_C0.size() != n) {
    error << "the rig has " << n << " cameras but " << rig.names.size() << " names and "
          << rig.T_Ci_C0.size() << " transforms T_Ci_C0";
    return error.str();
  }
  for (size_t i = 0; i < n; ++i) {
    const std::string problem = ValidateCameraIntrinsics(rig.cameras[i]);
    if (!problem.empty()) return rig.names[i] + ": " + problem;
    const SE3d& T = rig.T_Ci_C0[i];
    if (!T.rotation().coeffs().allFinite() || !T.translation().allFinite()) {
      return rig.names[i] + ": T_Ci_C0 is not finite";
    }
  }
  // cam0 defines C0; 1e-9 (rad, m) is far below any calibration but above round-off of an
  // identity read from a file.
  const auto [angle, distance] = PoseDistance(rig.T_Ci_C0[0], SE3d::Identity());
  if (!(angle <= 1e-9 && distance <= 1e-9)) {
    error << rig.names[0] << ": T_Ci_C0[0] must be the identity (rotation " << angle
          << " rad, translation " << distance << " m)";
    return error.str();
  }
  return "";
}

std::optional<Camera> Camera::Create(const CameraIntrinsics& intrinsics, std::string* error) {
  const std::string problem = ValidateCameraIntrinsics(intrinsics);
  if (!problem.empty()) {
    if (error) *error = problem;
    return std::nullopt;
  }
  const Eigen::VectorXd params = ModelParams(intrinsics);
  if (intrinsics.model == CameraModelType::kPinholeRadtan) {
    return Camera(intrinsics, PinholeRadtan<double>(params));
  }
  return Camera(intrinsics, PinholeEquidistant<double>(params));
}

bool Camera::Project(const Eigen::Vector3d& p_C, Eigen::Vector2d* pixel,
                     Eigen::Matrix<double, 2, 3>* d_pixel_d_point,
                     Eigen::Matrix<double, 2, Eigen::Dynamic>* d_pixel_d_params) const {
  return std::visit(
      [&](const auto& model) {
        using ModelType = std::decay_t<decltype(model)>;
        Eigen::Matrix<double, 2, ModelType::kNumParams> d_params;
        if (!model.Project(p_C, pixel, d_pixel_d_point, d_pixel_d_params ? &d_params : nullptr)) {
          return false;
        }
        // The model's columns start with the intrinsics' columns (k3 is last in radtan).
        if (d_pixel_d_params) *d_pixel_d_params = d_params.leftCols(num_params());
        return true;
      },
      model_);
}

bool Camera::Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const {
  return std::visit([&](const auto& model) { return model.Unproject(pixel, bearing); }, model_);
}

bool Camera::IsInImage(const Eigen::Vector2d& pixel, double border) const {
  return pixel.x() >= -0.5 + border && pixel.x() <= width() - 0.5 - border &&
         pixel.y() >= -0.5 + border && pixel.y() <= height() - 0.5 - border;
}

double Camera::max_valid_angle() const {
  return std::visit([](const auto& model) { return model.max_valid_angle(); }, model_);
}

std::optional<std::vector<Camera>> CreateRigCameras(const CameraRig& rig, std::string* error) {
  const std::string problem = ValidateCameraRig(rig);
  if (!problem.empty()) {
    if (error) *error = problem;
    return std::nullopt;
  }
  std::vector<Camera> cameras;
  for (const CameraIntrinsics& intrinsics : rig.cameras) {
    cameras.push_back(*Camera::Create(intrinsics));
  }
  return cameras;
}

}  // namespace dualspec
