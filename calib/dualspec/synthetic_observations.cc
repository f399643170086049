#include "calib/dualspec/synthetic_observations.h"

#include <cmath>
#include <optional>
#include <random>
#include <stdexcept>

#include "calib/detect/image_set.h"
#include "estimation/models/camera/camera.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::calib {
namespace {

/// Projections of all corners, or nullopt when one leaves the image (or the model).
std::optional<std::vector<Eigen::Vector2d>> ProjectBoard(const Camera& camera, const SE3d& T_C_K,
                                                         const std::vector<Eigen::Vector3d>& p_K,
                                                         double border_px) {
  std::vector<Eigen::Vector2d> pixels;
  pixels.reserve(p_K.size());
  for (const Eigen::Vector3d& p : p_K) {
    const Eigen::Vector3d p_C = T_C_K * p;
    Eigen::Vector2d pixel;
    if (p_C.z() <= 0.0 || !camera.Project(p_C, &pixel) || !camera.IsInImage(pixel, border_px))
      return std::nullopt;
    pixels.push_back(pixel);
  }
  return pixels;
}

}  // namespace

SyntheticSet SynthesizeObservations(const SyntheticSetSpec& spec) {
  const std::string board_error = spec.board.Validate();
  if (!board_error.empty()) throw std::invalid_argument("board: " + board_error);
  const size_t num_cameras = spec.rig.cameras.size();
  if (num_cameras < 1 || num_cameras > 2 || spec.rig.T_Ci_C0.size() != num_cameras)
    throw std::invalid_argument("the rig needs 1 or 2 cameras and their T_Ci_C0");
  std::vector<Camera> cameras;
  for (const CameraIntrinsics& intrinsics : spec.rig.cameras) {
    std::string error;
    auto camera = Camera::Create(intrinsics, &error);
    if (!camera) throw std::invalid_argument("camera: " + error);
    cameras.push_back(*camera);
  }
  const std::vector<Eigen::Vector3d> p_K = spec.board.CornersInBoard();
  const Eigen::Vector3d centre_K((spec.board.cols - 1) * spec.board.square_size / 2.0,
                                 (spec.board.rows - 1) * spec.board.square_size / 2.0, 0.0);

  std::mt19937_64 rng(spec.seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  std::normal_distribution<double> gaussian(0.0, 1.0);
  SyntheticSet set;
  char stem_buffer[32];
  int stem_counter = 0;
  const bool symmetric = (spec.board.cols + spec.board.rows) % 2 == 0;
  const bool turn_all_thermal =
      spec.thermal_polarity_unknown && uniform(rng) < spec.flip_probability;

  // One stem: aim the board at a random pixel of camera `aim` at a random range and tilt, keep it
  // when every corner lands inside each camera in `needed` with enough coverage.
  const auto add_stem = [&](int aim, const std::vector<int>& needed) {
    for (int attempt = 0; attempt < 20000; ++attempt) {
      const Camera& aim_camera = cameras[aim];
      const Eigen::Vector2d target(uniform(rng) * (aim_camera.width() - 1),
                                   uniform(rng) * (aim_camera.height() - 1));
      Eigen::Vector3d bearing;
      if (!aim_camera.Unproject(target, &bearing)) continue;
      const double range = spec.min_range_m + uniform(rng) * (spec.max_range_m - spec.min_range_m);
      // Tilt about a random axis in the board plane, then turn about the normal.
      const double axis_angle = 2.0 * kPi * uniform(rng);
      const double tilt = spec.max_tilt_deg * kDegToRad * std::sqrt(uniform(rng));
      const double spin = spec.max_spin_deg * kDegToRad * (2.0 * uniform(rng) - 1.0);
      const Eigen::Vector3d tilt_axis(std::cos(axis_angle), std::sin(axis_angle), 0.0);
      // The board faces the camera: K's z (into the board) along the viewing ray.
      const Eigen::Quaterniond facing =
          Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), bearing);
      const Eigen::Quaterniond R_C_K = facing * ExpQuaternion<double>(tilt * tilt_axis) *
                                       ExpQuaternion<double>(Eigen::Vector3d(0, 0, spin));
      const SE3d T_aim_K(R_C_K, range * bearing - R_C_K * centre_K);
      const SE3d T_C0_K = spec.rig.T_Ci_C0[aim].inverse() * T_aim_K;
      std::vector<std::vector<Eigen::Vector2d>> projected(num_cameras);
      bool ok = true;
      for (int c : needed) {
        auto pixels = ProjectBoard(cameras[c], spec.rig.T_Ci_C0[c] * T_C0_K, p_K, spec.border_px);
        if (!pixels) {
          ok = false;
          break;
        }
        BoardObservation probe;
        probe.found = true;
        probe.corners = *pixels;
        probe.image_width = cameras[c].width();
        probe.image_height = cameras[c].height();
        if (MeasureCoverage(probe).coverage < spec.min_coverage) {
          ok = false;
          break;
        }
        projected[c] = std::move(*pixels);
      }
      if (!ok) continue;
      std::snprintf(stem_buffer, sizeof(stem_buffer), "%06d", stem_counter++);
      const std::string stem = stem_buffer;
      set.T_C0_K[stem] = T_C0_K;
      for (int c : needed) {
        BoardObservation obs;
        obs.stem = stem;
        obs.camera = c;
        obs.image_path = std::string(c == 0 ? "visible/" : "thermal/") + stem + ".png";
        obs.image_width = cameras[c].width();
        obs.image_height = cameras[c].height();
        obs.found = true;
        for (const Eigen::Vector2d& pixel : projected[c]) {
          obs.corners.push_back(pixel +
                                spec.noise_px[c] * Eigen::Vector2d(gaussian(rng), gaussian(rng)));
          if (spec.report_sigma) obs.corner_sigma_px.push_back(spec.noise_px[c]);
        }
        obs.ambiguous_180 = symmetric || (c == 1 && spec.thermal_polarity_unknown);
        obs.order_from_assumed_polarity = !symmetric && c == 1 && spec.thermal_polarity_unknown;
        const bool turn =
            c == 1 && (spec.thermal_polarity_unknown
                           ? turn_all_thermal
                           : spec.flip_probability > 0.0 && uniform(rng) < spec.flip_probability);
        if (turn) {
          std::reverse(obs.corners.begin(), obs.corners.end());
          set.flipped.push_back(stem);
        }
        set.observations.push_back(std::move(obs));
      }
      return;
    }
    throw std::invalid_argument(
        "no board pose keeps the board in view with the requested coverage; widen the range or "
        "lower min_coverage");
  };

  for (int i = 0; i < spec.num_pairs; ++i) {
    if (num_cameras < 2) throw std::invalid_argument("pairs need two cameras");
    add_stem(i % 2, {0, 1});  // aim alternately through each camera so both frames get covered
  }
  for (size_t c = 0; c < num_cameras; ++c)
    for (int i = 0; i < spec.num_single[c]; ++i)
      add_stem(static_cast<int>(c), {static_cast<int>(c)});
  return set;
}

CameraRig ExampleVisibleThermalRig() {
  CameraRig rig;
  rig.names = {"cam0", "cam1"};
  CameraIntrinsics visible;
  visible.model = CameraModelType::kPinholeRadtan;
  visible.width = 640;
  visible.height = 480;
  visible.params.resize(9);
  visible.params << 520.0, 518.5, 321.7, 238.4, -0.28, 0.09, 4e-4, -3e-4, -0.012;
  CameraIntrinsics thermal;
  thermal.model = CameraModelType::kPinholeRadtan;
  thermal.width = 160;
  thermal.height = 120;
  thermal.params.resize(9);
  thermal.params << 130.0, 129.6, 79.3, 60.8, -0.21, 0.05, -6e-4, 5e-4, -0.004;
  rig.cameras = {visible, thermal};
  const Eigen::Quaterniond q = ExpQuaternion<double>(Eigen::Vector3d(0.6, -1.2, 0.5) * kDegToRad);
  rig.T_Ci_C0 = {SE3d::Identity(), SE3d(q, Eigen::Vector3d(-0.045, 0.003, -0.002))};
  return rig;
}

}  // namespace dualspec::calib
