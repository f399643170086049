// handeye.yaml, the result of `dualspec handeye` (docs/formats.md, "Hand-eye input and output";
// docs/handeye.md), and the per-pose residual report beside it.
//
//   setup: eye_in_hand                 # or eye_to_hand
//   T_E_C0:                            # eye-to-hand: T_B_C0   (camera 0 in the hand frame H)
//   - [r11, r12, r13, tx]  ...
//   T_E_C1: ...                        # eye-to-hand: T_B_C1   (chained through T_C1_C0; optional)
//   T_B_K: ...                         # eye-to-hand: T_E_K    (board in the world frame W)
//   T_C1_C0: ...                       # only when refined by the hand-eye solve
//   sigma:                             # 1-sigma: rotation (deg) of phi with R_true = R Exp(phi),
//     T_E_C0: {rotation_deg: [x, y, z], translation_mm: [x, y, z]}   translation (mm)
//     ...
//   sigma_includes: cam0 intrinsics, T_C1_C0   # held calibration whose uncertainty the sigmas
//                                      # include ("none": taken as exact)
//   residual_rms_px: [cam0, cam1]      # final reprojection RMS per camera ([cam0] without camera
//                                      # 1; null for a camera whose images were not used)
//   num_poses: 20
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec::io {

struct HandEyeTransform {
  SE3d T;
  Eigen::Vector3d sigma_rotation_deg = Eigen::Vector3d::Zero();
  Eigen::Vector3d sigma_translation_mm = Eigen::Vector3d::Zero();
};

struct HandEyeCalibration {
  bool eye_in_hand = true;
  HandEyeTransform camera0;  ///< T_E_C0 (eye-in-hand) or T_B_C0 (eye-to-hand)
  bool has_camera1 = false;
  HandEyeTransform camera1;  ///< T_E_C1 or T_B_C1
  HandEyeTransform board;    ///< T_B_K or T_E_K
  /// T_C1_C0 when the hand-eye solve refined it (camera1 is chained through this one).
  std::optional<HandEyeTransform> T_C1_C0;
  /// The held calibration whose uncertainty the sigmas include ("cam0 intrinsics", "T_C1_C0").
  std::vector<std::string> sigma_includes;
  /// Per camera; NaN: the camera's images were not used (y is NaN without camera 1).
  Eigen::Vector2d residual_rms_px =
      Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
  int num_poses = 0;
  double robot_sigma_rotation_deg = 0.0;  ///< the robot prior used (0: unknown)
  double robot_sigma_translation_mm = 0.0;
  bool robot_sigma_estimated = false;  ///< estimated from the data rather than given

  /// The key names of the setup: "T_E_C0", "T_E_C1", "T_B_K" or "T_B_C0", "T_B_C1", "T_E_K".
  std::string Camera0Key() const { return eye_in_hand ? "T_E_C0" : "T_B_C0"; }
  std::string Camera1Key() const { return eye_in_hand ? "T_E_C1" : "T_B_C1"; }
  std::string BoardKey() const { return eye_in_hand ? "T_B_K" : "T_E_K"; }
};

/// InputError (file:line, key) for an unknown setup (a file without `setup` is eye-to-hand when
/// it has T_B_C0, else eye-in-hand), a missing or non-rigid matrix, or
/// malformed sigmas. Sigma entries are optional (0 when absent).
HandEyeCalibration ReadHandEye(const std::filesystem::path& file);
/// Writes atomically; OutputError for non-finite values.
void WriteHandEye(const std::filesystem::path& file, const HandEyeCalibration& calibration);

/// One row of OUT/handeye_poses.csv.
struct HandEyePoseRow {
  std::string stem;
  bool used = false;
  int num_views = 0;
  double rms_px = 0.0;
  double robot_correction_deg = 0.0;
  double robot_correction_mm = 0.0;
  std::string reason;  ///< why not used; empty when used
};
/// #stem,used,num_views,rms_px,robot_correction_deg,robot_correction_mm,reason
void WriteHandEyePoseReport(const std::filesystem::path& file,
                            const std::vector<HandEyePoseRow>& rows);

}  // namespace dualspec::io
