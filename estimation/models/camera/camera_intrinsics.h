// Runtime description of one camera and of a rig: what camchain.yaml holds. The templated
// projection models that evaluate these parameters are in pinhole_radtan.h and
// pinhole_equidistant.h, the runtime Camera over them in camera.h (docs/cameras.md).
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec {

template <typename T>
using Vec2 = Eigen::Matrix<T, 2, 1>;

enum class CameraModelType {
  kPinholeRadtan,       ///< camchain: camera_model pinhole, distortion_model radtan
  kPinholeEquidistant,  ///< camchain: camera_model pinhole, distortion_model equidistant
};

struct CameraIntrinsics {
  CameraModelType model = CameraModelType::kPinholeRadtan;
  /// [fx, fy, cx, cy, distortion...]: radtan k1 k2 p1 p2 [k3] (8 or 9 values); equidistant
  /// k1 k2 k3 k4 (8 values). Pixel (0,0) is the centre of the top-left pixel.
  Eigen::VectorXd params;
  int width = 0;
  int height = 0;
};

/// N cameras; cam0 is the visible camera and the rig's reference frame C0.
struct CameraRig {
  std::vector<std::string> names;  ///< "cam0", "cam1", ...
  std::vector<CameraIntrinsics> cameras;
  std::vector<SE3d> T_Ci_C0;  ///< T_Ci_C0[0] is the identity
};

}  // namespace dualspec
