// Checkerboard detection for visible and thermal images (docs/detection.md): robust 8-bit
// normalisation of 8- and 16-bit input, detection with cv::findChessboardCornersSB on an
// upsampled copy of small images, several preprocessings (plain stretch, CLAHE for uneven heating
// and damaged boards, inverted polarity), a canonical corner order, then sub-pixel refinement of
// every corner on the ORIGINAL pixels by fitting a blurred-corner intensity model
// (corner_model.h), with a per-corner sigma.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "calib/detect/board_observation.h"
#include "calib/detect/corner_model.h"
#include "estimation/models/board/checkerboard.h"

namespace dualspec::calib {

/// How a camera renders the board relative to a printed board seen in visible light.
enum class Polarity {
  kAuto,      ///< unknown (thermal): detection tries both; the order assumes kNormal (see below)
  kNormal,    ///< dark squares look dark
  kInverted,  ///< dark squares look bright (e.g. a heated board with black, emissive squares)
};

/// An image as linear grey values: CV_32F, one channel, the file's own scale (8-bit 0..255,
/// 16-bit 0..65535); colour converted to grey. `error` says why there is none.
struct GrayImage {
  cv::Mat gray;
  int bit_depth = 0;  ///< of the source: 8, 16 or 32 (float)
  std::string error;  ///< empty when loaded
};

/// Reads an image file; never throws. Missing, empty, corrupt or 0-size files give an error.
GrayImage LoadGrayImage(const std::filesystem::path& file);
/// Width and height from a PNG, JPEG or binary PNM file's header, without decoding it; false
/// when unknown (another format, an unreadable file, a header cut short).
bool ReadImageHeaderSize(const std::filesystem::path& file, int64_t* width, int64_t* height);
/// Converts a decoded image (8U, 16U or 32F; 1, 3 or 4 channels) to GrayImage.
GrayImage ToGray(const cv::Mat& image);

/// Percentile stretch to 8 bits: [low, high] percentiles -> [0, 255], clipped. Robust against
/// hot or dead pixels and the offset of raw 16-bit thermal counts.
cv::Mat StretchTo8Bit(const cv::Mat& gray, double low_percent = 0.5, double high_percent = 99.5);

struct DetectorOptions {
  /// This camera's polarity. It decides the corner order of boards that only their colours tell
  /// apart (cols + rows odd); with kAuto those observations are flagged ambiguous_180 and
  /// order_from_assumed_polarity.
  Polarity polarity = Polarity::kAuto;
  /// Detection runs on copies upsampled by integer factors (at most max_upsample): the plain
  /// image up to a shorter side of about plain_detection_size, the binarised one (denoised and
  /// thresholded at the local mean) to at least binarized_detection_size. Refinement always runs
  /// on the original pixels.
  int plain_detection_size = 150;
  int binarized_detection_size = 320;
  int max_upsample = 8;
  bool try_clahe = true;     ///< CLAHE variants (uneven heating, damaged or washed-out boards)
  bool try_inverted = true;  ///< detection on the inverted image as well
  bool refine = true;        ///< false: keep the detector's own corners (for comparisons)
  CornerModelOptions corner_model;
  /// Fitting window: up to this fraction of the distance from a corner to its neighbours' edges,
  /// less `window_margin_px`, and at most max_half_window_px.
  double window_fraction = 1.0;
  double window_margin_px = 2.0;
  double max_half_window_px = 8.0;
  double min_half_window_px = 1.5;
  /// A board with more corners failing refinement than this fraction is rejected; the others
  /// keep the detector's corner with corner_sigma_px = failed_corner_sigma_px.
  double max_failed_corner_fraction = 0.1;
  /// Refit corners with the edge curvature measured from the refined grid (lens distortion).
  bool use_grid_curvature = true;
  /// Fits with at least this many pixels measure the board's blur; smaller windows are refitted
  /// with the blur fixed to their median.
  int min_pixels_for_blur = 30;
  double failed_corner_sigma_px = 0.5;
  /// A grid the refinement rejects (the SB detector now and then returns one with a stray row)
  /// is looked for again with another random seed this many times.
  int retries = 2;
  /// When nothing is found, look for a checkerboard of another size to say so in the reason.
  bool diagnose_failures = true;
};

/// What detection did, for tests, comparisons and reports.
struct DetectionDetails {
  std::string method;  ///< the preprocessing that found the board, e.g. "x4 clahe(2)"
  int upsample = 1;
  /// findChessboardCornersSB's own corners, mapped to the original pixels, in the final order.
  std::vector<Eigen::Vector2d> detector_corners;
  std::vector<CornerModelFit> fits;  ///< per corner, in the final order (when refined)
  double median_blur_sigma = 0.0;    ///< over the fitted corners, px
  double seconds = 0.0;
};

/// Detects the board in a grey image (as from ToGray; any linear scale). Fills corners,
/// corner_sigma_px, found/reason, ambiguous_180 and order_from_assumed_polarity, image size;
/// stem, image_path and camera are left to the caller. Never throws.
BoardObservation DetectCheckerboard(const cv::Mat& gray, const CheckerboardSpec& board,
                                    const DetectorOptions& options = {},
                                    DetectionDetails* details = nullptr);

/// LoadGrayImage + DetectCheckerboard, with stem, image_path and camera filled. Never throws.
BoardObservation DetectCheckerboardInFile(const std::filesystem::path& file,
                                          const CheckerboardSpec& board, int camera,
                                          const DetectorOptions& options = {},
                                          DetectionDetails* details = nullptr);

/// The corner order of the same board turned by 180 degrees about its normal: corner (c, r)
/// becomes (cols-1-c, rows-1-r), i.e. index i -> NumCorners()-1-i. For ambiguous_180
/// observations this is the other candidate.
std::vector<Eigen::Vector2d> RotatedCornerOrder180(const std::vector<Eigen::Vector2d>& corners);
/// Turns an observation's corners and corner_sigma_px to the other order in place.
void RotateCornerOrder180(BoardObservation* observation);

/// The canonical order (docs/detection.md) of a detected grid `corners` (row-major, cols per
/// row, any of the orders a detector may return) in `gray`: right-handed in the image (board x
/// then y turn like image x then y, as seen from the board's front); of the two right-handed
/// orders, the one whose square (0, 0), diagonally outside corner 0, is dark for the given
/// polarity when cols + rows is odd, or whose x axis points to the image's right half-plane when
/// the pattern is symmetric. Returns false when the grid is degenerate.
struct CornerOrder {
  bool ambiguous_180 = false;
  bool order_from_assumed_polarity = false;
  bool dark_squares_look_dark = true;  ///< measured appearance after ordering
};
bool CanonicalizeCornerOrder(const cv::Mat& gray, const CheckerboardSpec& board, Polarity polarity,
                             std::vector<Eigen::Vector2d>* corners, CornerOrder* order);

}  // namespace dualspec::calib
