// Runtime camera: validated CameraIntrinsics (what camchain.yaml holds) dispatching to the
// templated projection models, plus rig checks and a helper for Ceres functors
// (docs/cameras.md).
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/camera/pinhole_equidistant.h"
#include "estimation/models/camera/pinhole_radtan.h"

namespace dualspec {

/// Empty when the intrinsics describe a usable camera, else what is wrong: parameter count (8 or
/// 9 for radtan, 8 for equidistant), finite values, fx, fy > 0, width, height > 0.
std::string ValidateCameraIntrinsics(const CameraIntrinsics& intrinsics);

/// Empty when the rig is consistent, else what is wrong: at least one camera, as many names and
/// transforms as cameras, T_Ci_C0[0] the identity, finite transforms, every camera valid.
std::string ValidateCameraRig(const CameraRig& rig);

/// The camchain distortion_model name: "radtan" or "equidistant".
const char* DistortionModelName(CameraModelType type);

class Camera {
 public:
  using Model = std::variant<PinholeRadtan<double>, PinholeEquidistant<double>>;

  /// The camera, or nullopt with the reason in *error (when error is not null) for intrinsics
  /// that ValidateCameraIntrinsics rejects. Never throws or aborts on bad input.
  static std::optional<Camera> Create(const CameraIntrinsics& intrinsics,
                                      std::string* error = nullptr);

  /// See PinholeRadtan::Project / PinholeEquidistant::Project. d_pixel_d_params has one column
  /// per intrinsics().params entry (8 for a 4-coefficient radtan camera).
  bool Project(const Eigen::Vector3d& p_C, Eigen::Vector2d* pixel,
               Eigen::Matrix<double, 2, 3>* d_pixel_d_point = nullptr,
               Eigen::Matrix<double, 2, Eigen::Dynamic>* d_pixel_d_params = nullptr) const;
  /// Unit bearing of a pixel; false outside the model's valid region (see the models).
  bool Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const;

  /// Whether the pixel lies on the sensor, at least `border` pixels inside its edges. Pixel
  /// (0,0) is the centre of the top-left pixel, so the sensor spans [-0.5, w-0.5] x
  /// [-0.5, h-0.5].
  bool IsInImage(const Eigen::Vector2d& pixel, double border = 0.0) const;

  int width() const { return intrinsics_.width; }
  int height() const { return intrinsics_.height; }
  CameraModelType model_type() const { return intrinsics_.model; }
  int num_params() const { return static_cast<int>(intrinsics_.params.size()); }
  const CameraIntrinsics& intrinsics() const { return intrinsics_; }
  /// The templated model, for std::visit.
  const Model& model() const { return model_; }
  /// Angle from the optical axis below which points are valid (rad).
  double max_valid_angle() const;

 private:
  Camera(const CameraIntrinsics& intrinsics, Model model)
      : intrinsics_(intrinsics), model_(std::move(model)) {}

  CameraIntrinsics intrinsics_;
  Model model_;
};

/// The cameras of a rig in order, or nullopt with the reason in *error.
std::optional<std::vector<Camera>> CreateRigCameras(const CameraRig& rig,
                                                    std::string* error = nullptr);

/// For Ceres functors: builds CameraModel<T> from a parameter block (CameraModel<T>::kNumParams
/// values) and projects p_C (any Eigen 3-vector of T, e.g. a Map over another block):
///   if (!ProjectWithParams<PinholeRadtan>(intrinsics, p_C, &pixel)) return false;
template <template <typename> class CameraModel, typename T, typename Derived>
bool ProjectWithParams(const T* params, const Eigen::MatrixBase<Derived>& p_C, Vec2<T>* pixel) {
  static_assert(std::is_same_v<typename Derived::Scalar, T>, "point and parameters differ in type");
  const CameraModel<T> model(params);
  return model.Project(p_C, pixel);
}

}  // namespace dualspec
