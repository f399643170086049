// Kalibr camchain YAML <-> CameraRig (docs/formats.md, "Camera chain").
//
// camN holds camera_model pinhole, intrinsics [fx, fy, cx, cy], distortion_model radtan (4 or 5
// coefficients) or equidistant (4), resolution [w, h] and, for N > 0, T_cn_cnm1 = T_CN_C(N-1) as a
// 4x4 list of rows. The rig stores T_Ci_C0; the conversion chains the relative transforms.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "estimation/models/camera/camera_intrinsics.h"

namespace dualspec::io {

/// Per-camera keys beyond the camchain's own, kept through a read/write round trip. Writers use
/// it to add results (e.g. intrinsics_sigma from calibrate); readers fill it from unknown keys.
struct CamchainExtras {
  std::string rostopic;  ///< Kalibr/OpenVINS topic; "" = none
  /// dualspec's `spectrum: visible|thermal` ("" = not said). calibrate writes it: a set of thermal
  /// images alone is calibrated as cam0 (Kalibr numbers from cam0), which the spec's cam0 =
  /// visible would otherwise misread.
  std::string spectrum;
  std::map<std::string, double> scalars;             ///< e.g. reprojection_rms_px: 0.21
  std::map<std::string, std::vector<double>> lists;  ///< e.g. intrinsics_sigma: [..]
};

struct Camchain {
  CameraRig rig;                       ///< names are "cam0", "cam1", ... (the YAML keys)
  std::vector<CamchainExtras> extras;  ///< one per camera, or empty for none
};

/// Reads camchain.yaml. InputError (naming file, line and key) for a missing or malformed key,
/// a wrong number of values, non-finite values, an unsupported model, non-positive focal lengths
/// or resolution, a non-rigid T_cn_cnm1, or a gap in the camera numbering. Kalibr's rostopic is
/// kept in the extras; cam_overlaps and other non-numeric unknown keys are ignored.
Camchain ReadCamchain(const std::filesystem::path& file);

/// Writes camchain.yaml atomically, keys cam0..camN-1 in rig order (rig.names are not used).
/// OutputError for an inconsistent rig (sizes, parameter count, T_Ci_C0[0] not the identity),
/// non-finite values, or an extra key that clashes with a camchain key.
void WriteCamchain(const std::filesystem::path& file, const Camchain& camchain);
void WriteCamchain(const std::filesystem::path& file, const CameraRig& rig);

}  // namespace dualspec::io
