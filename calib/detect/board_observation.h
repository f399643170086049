// What board detection hands to the calibration problems: per image, the board's inner corners
// in pixels (or why there are none). Shared by calib/detect, calib/dualspec and calib/handeye.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

namespace dualspec::calib {

/// One image of a calibration set.
struct BoardObservation {
  std::string stem;        ///< file name without extension; same stem = same instant
  std::string image_path;  ///< the file it came from
  int camera = 0;          ///< 0 visible (SET/visible), 1 thermal (SET/thermal)
  int image_width = 0;
  int image_height = 0;
  bool found = false;
  /// The file could not be read or decoded (missing, empty, corrupt, unsupported or non-finite
  /// pixels): the input is broken, not the board; `reason` says how.
  bool unreadable = false;
  /// Why the board was not found or the image was rejected (empty when used), e.g.
  /// "unreadable image", "no board", "board covers 12% of the frame (< 40%)".
  std::string reason;
  /// Inner corners in pixels (pixel (0,0) = centre of the top-left pixel), row-major in the
  /// board's order: corners[CheckerboardSpec::Index(col, row)] sees CornerInBoard(col, row).
  std::vector<Eigen::Vector2d> corners;
  /// Per-corner 1-sigma of the sub-pixel refinement (px); empty when unknown.
  std::vector<double> corner_sigma_px;

  // Added by detection (calib/detect/checkerboard_detector.h, docs/detection.md).
  /// The corner order may instead be the 180-degree-turned one (RotatedCornerOrder180): always
  /// for a pattern that looks the same after a half turn, colours included (cols + rows even),
  /// and for a board told apart only by its colours (cols + rows odd) when the camera's polarity
  /// was not given.
  bool ambiguous_180 = false;
  /// The order was fixed from the square colours assuming normal polarity because the camera's
  /// polarity was not given: all such observations of one camera are right together or turned
  /// together (one decision per camera, not per image).
  bool order_from_assumed_polarity = false;
  /// How the board was found, e.g. "x4 clahe(2)"; empty when not found.
  std::string detection_method;
};

}  // namespace dualspec::calib
