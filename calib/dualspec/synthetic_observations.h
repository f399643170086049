// Synthetic board detections for testing and planning the calibration: board corners projected
// through true camera models from random board poses that cover the frame, plus Gaussian noise
// (no images; the renderer in calib/render makes those).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "calib/detect/board_observation.h"
#include "estimation/models/board/checkerboard.h"
#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

struct SyntheticSetSpec {
  /// True cameras: rig.cameras[0] visible, [1] thermal (optional), rig.T_Ci_C0[1] = T_C1_C0.
  CameraRig rig;
  CheckerboardSpec board;
  int num_pairs = 40;  ///< stems with the board fully in view of both cameras
  /// Extra stems seen by one camera only (the board is placed in that camera's view).
  std::array<int, 2> num_single = {0, 0};
  std::array<double, 2> noise_px = {0.1, 0.05};  ///< per-axis corner noise, 1-sigma
  /// Range of the board centre from C0 (m).
  double min_range_m = 0.3;
  double max_range_m = 0.7;
  double max_tilt_deg = 40.0;  ///< board normal off the viewing ray
  /// Turn of the board about its normal, uniform in +-max_spin_deg.
  double max_spin_deg = 30.0;
  /// Poses whose board covers less than this fraction of a frame (MeasureCoverage) are redrawn.
  double min_coverage = 0.4;
  double border_px = 2.0;  ///< corners stay this far inside the image
  /// Report camera 1's corners in the order turned by 180 degrees with this probability, per
  /// image (what a detector does on a board that looks the same after a half turn). Every
  /// observation of such a board (cols + rows even) is flagged ambiguous_180.
  double flip_probability = 0.0;
  /// Camera 1's order rests on an assumed polarity: its observations are flagged ambiguous_180
  /// and order_from_assumed_polarity, and all of them are turned together with probability
  /// flip_probability (one draw per set).
  bool thermal_polarity_unknown = false;
  /// Report noise_px as the per-corner sigma (else corner_sigma_px stays empty).
  bool report_sigma = true;
  uint64_t seed = 1;
};

struct SyntheticSet {
  std::vector<BoardObservation> observations;
  /// True T_C0_K per stem (T_C1_K = T_C1_C0 * T_C0_K).
  std::map<std::string, SE3d> T_C0_K;
  /// Stems whose camera-1 corners were reported turned by 180 degrees.
  std::vector<std::string> flipped;
};

/// Throws std::invalid_argument when the spec cannot be satisfied (e.g. no pose keeps the board
/// in both views after many draws).
SyntheticSet SynthesizeObservations(const SyntheticSetSpec& spec);

/// The example rig of the tests: visible 640x480 (fx 520, radtan5) and thermal 160x120
/// (fx 130, radtan5), thermal 4.5 cm to the right, turned by about 1.5 degrees.
CameraRig ExampleVisibleThermalRig();

}  // namespace dualspec::calib
