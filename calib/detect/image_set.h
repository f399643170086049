// A calibration image set (docs/formats.md, "Calibration image set"): SET/visible/<stem>.<ext>,
// SET/thermal/<stem>.<ext>, SET/board.yaml. Listing pairs images by stem; detection runs over all
// images in parallel and returns one BoardObservation per image, with a reason for every image
// whose board was not found. Coverage measures how much of the frame a board spans.
#pragma once

#include <array>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "calib/detect/board_observation.h"
#include "calib/detect/checkerboard_detector.h"
#include "estimation/models/board/checkerboard.h"

namespace dualspec::calib {

/// Camera folder of the image set layout: 0 "visible", 1 "thermal".
inline const char* CameraFolder(int camera) { return camera == 0 ? "visible" : "thermal"; }

struct ImageSetEntry {
  std::string stem;
  std::array<std::filesystem::path, 2> files;  ///< per camera; empty when that camera has none
  bool paired() const { return !files[0].empty() && !files[1].empty(); }
};

struct ImageSet {
  std::filesystem::path root;
  CheckerboardSpec board;
  std::array<bool, 2> has_folder = {false, false};   ///< SET/visible, SET/thermal exist
  std::vector<ImageSetEntry> entries;                ///< sorted by stem
  std::vector<std::filesystem::path> ignored_files;  ///< files in a camera folder that are no image

  int NumImages(int camera) const;
  int NumPairs() const;
  /// Stems present for `camera` only (still used for that camera's intrinsics).
  std::vector<std::string> UnpairedStems(int camera) const;
};

/// Lists SET. Image files: .png .tif .tiff .jpg .jpeg .pgm (any case). The board comes from
/// SET/board.yaml (io::ReadBoard) unless given. Throws io::InputError when SET is not a folder,
/// has neither visible/ nor thermal/, holds no image at all, has two files with one stem in a
/// folder (e.g. a.png and a.tif), or board.yaml is missing or invalid.
ImageSet ListImageSet(const std::filesystem::path& set_dir,
                      const std::optional<CheckerboardSpec>& board = std::nullopt);

struct DetectionProgress {
  int done = 0;
  int total = 0;
  std::array<int, 2> found = {0, 0};   ///< per camera so far
  std::array<int, 2> images = {0, 0};  ///< per camera so far
  const BoardObservation* last = nullptr;
};

struct ImageSetDetectionOptions {
  std::array<DetectorOptions, 2> camera;  ///< visible, thermal
  int num_threads = 0;                    ///< 0: std::thread::hardware_concurrency()
  /// Called after each image (serialised; from worker threads). Empty: a glog line every
  /// `log_every` images and at the end.
  std::function<void(const DetectionProgress&)> progress;
  int log_every = 10;

  ImageSetDetectionOptions();  ///< visible kNormal, thermal kAuto
};

/// Detects the board in every image of the set, in parallel. One observation per image file,
/// ordered by stem, visible before thermal. Never throws for a bad image: its observation says
/// why (reason).
std::vector<BoardObservation> DetectImageSet(const ImageSet& set,
                                             const ImageSetDetectionOptions& options = {});

/// How much of the frame a found board spans, from its inner corners.
struct BoardCoverage {
  double span_x = 0.0;              ///< width of the corners' bounding box / image width
  double span_y = 0.0;              ///< height of the bounding box / image height
  double hull_area_fraction = 0.0;  ///< area of the corners' convex hull / image area
  /// The coverage used for --min_coverage: max(span_x, span_y), how far the board spans the
  /// image along its larger extent ("pairs whose board spans at least 40% of both images"). A
  /// board spanning 40% of the width and 25% of the height has coverage 0.4. (With the usual
  /// rig, a thermal camera narrower than the visible one, a stricter measure such as the hull
  /// area could not reach 40% in both images for any board that both cameras see whole.)
  double coverage = 0.0;
};
/// Zero for an observation without corners or image size.
BoardCoverage MeasureCoverage(const BoardObservation& observation);
/// The same from corners in a width x height image (NaN corners ignored).
BoardCoverage MeasureCoverage(const std::vector<Eigen::Vector2d>& corners, int image_width,
                              int image_height);

/// "board covers 31% of the frame (< 40%)" when the coverage is below min_coverage, else empty.
std::string CoverageRejection(const BoardObservation& observation, double min_coverage);

/// "visible: 40 images, 39 found; thermal: ...", with the reasons counted.
std::string SummarizeDetections(const std::vector<BoardObservation>& observations);

}  // namespace dualspec::calib
