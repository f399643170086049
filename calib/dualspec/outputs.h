// What `dualspec calibrate` writes (docs/calibration.md, "Outputs"): camchain.yaml (Kalibr layout
// with sigmas as extra keys), camchain_opencv.yml, corners.vnl (mrcal's corners format),
// residuals.csv and report.html. Every file is produced in memory first and written atomically,
// so a failure leaves no partial output.
#pragma once

#include <filesystem>
#include <string>

#include "calib/dualspec/problem.h"
#include "estimation/io/camchain.h"

namespace dualspec::calib {

struct OutputOptions {
  bool opencv = false;  ///< also camchain_opencv.yml
  bool report = true;   ///< report.html (needs Python 3 with matplotlib)
  /// scripts/calibration_report.py; empty: io::FindReportScript("calibration_report.py").
  std::filesystem::path report_script;
  /// The Python interpreter; empty: /usr/bin/python3 when it exists (Debian's, with
  /// python3-matplotlib), else python3 on the PATH.
  std::string python;
  /// corners.vnl names images relative to this folder (the image set), else as given.
  std::filesystem::path set_dir;
};

/// The camchain of the result: calibrated cameras in order (a thermal-only calibration is cam0)
/// with the extra keys intrinsics_sigma, distortion_coeffs_sigma, intrinsics_covariance,
/// reprojection_rms_px, corner_noise_sigma_px, num_views_used, num_corners_used, num_outliers and,
/// on cam1, T_cn_cnm1_rotation_sigma_deg, T_cn_cnm1_translation_sigma_mm, T_cn_cnm1_covariance.
io::Camchain MakeCamchain(const CalibrationResult& result);

/// cv::FileStorage YAML: per camera K<i>, D<i>, image_size<i>, distortion_model<i>, rms<i>;
/// with both cameras R, T (x_C1 = R x_C0 + T, i.e. T_C1_C0, OpenCV's stereo convention).
std::string OpencvCalibrationYaml(const CalibrationResult& result);

/// mrcal's corners format: "# filename x y level", one line per corner in board order (level 0,
/// "- - -" for a missing corner) and one "filename - - -" line per image without a board.
std::string CornersVnl(const CalibrationResult& result, const std::filesystem::path& set_dir = {});
/// A warning when an image name in corners.vnl holds blanks (mrcal's vnlog splits on them), else
/// "".
std::string CornersVnlWarning(const CalibrationResult& result,
                              const std::filesystem::path& set_dir = {});

/// Per image: stem,camera,file,status (used | rejected | not_found),reason,corners,inliers,
/// coverage,rms_px,flipped_180.
std::string ResidualsCsv(const CalibrationResult& result);

/// The data the report script plots, as JSON.
std::string ReportJson(const CalibrationResult& result);

/// Runs the report script on ReportJson and returns the self-contained HTML. Throws
/// std::runtime_error (with the script's error output) when it fails.
std::string RenderReportHtml(const CalibrationResult& result, const OutputOptions& options);

/// Why report.html cannot be drawn with these options (io::ReportToolsProblem), for a check
/// before detection and the solve; "" when it can, or when no report is asked for.
std::string CalibrationReportProblem(const OutputOptions& options);

/// Writes OUT/camchain.yaml, residuals.csv, corners.vnl, camchain_opencv.yml (options.opencv) and
/// report.html (options.report). Everything is generated before the first file is written.
void WriteCalibrationOutputs(const CalibrationResult& result, const std::filesystem::path& out_dir,
                             const OutputOptions& options);

/// The summary `dualspec calibrate` prints: per camera found / used / rejected, RMS, focal and
/// principal point with sigma; the extrinsic with sigma; warnings.
std::string SummarizeCalibration(const CalibrationResult& result);

}  // namespace dualspec::calib
