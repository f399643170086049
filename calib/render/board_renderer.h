// Renders checkerboard calibration images with ground truth (docs/simulate-calib.md): the board is
// integrated over each pixel's area through the true camera model (supersampling with the exact
// Unproject of every subsample), then blurred by a Gaussian PSF, vignetted and made noisy; thermal
// images get a weakly contrasted, unevenly heated board, column (fixed-pattern) noise, automatic
// gain and optionally inverted polarity or 16-bit output. Used by the tests and by
// `dualspec simulate-calib` (apps/simulate_calib_command.cc) to plan a campaign.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <opencv2/core.hpp>
#include <random>
#include <string>
#include <vector>

#include "estimation/io/output_set.h"
#include "estimation/models/board/checkerboard.h"
#include "estimation/models/camera/camera_intrinsics.h"
#include "estimation/models/geometry/se3.h"

namespace dualspec::calib {

/// How a sensor turns the scene into grey values.
struct SensorModel {
  enum class Kind { kVisible, kThermal };
  Kind kind = Kind::kVisible;

  /// Subsamples per pixel side where a pixel straddles an edge of the board (n x n of them,
  /// each unprojected exactly); pixels inside one square are evaluated once.
  int supersample = 8;
  double blur_sigma_px = 0.7;  ///< Gaussian PSF, pixels (0 = none)
  /// Relative brightness lost at the image corners (cos^4-like falloff with the radius).
  double vignetting = 0.2;
  /// Temporal noise, Gaussian: visible in grey levels of the 8-bit scale, thermal in raw counts.
  double noise_sigma = 1.0;
  int bit_depth = 8;  ///< 8 or 16 bits per pixel in the written file

  // Visible camera: grey levels (8-bit scale) at full illumination.
  double dark_level = 30.0;
  double light_level = 220.0;
  double background_level = 120.0;
  /// Illumination falls off linearly by this fraction from one side of the image to the other.
  double illumination_gradient = 0.15;

  // Thermal camera: raw counts (14-bit-like) of a heated board in front of a cold background.
  double ambient_counts = 7000.0;         ///< background
  double board_heat_counts = 30.0;        ///< cold material above ambient at the hottest point
  double square_contrast_counts = 120.0;  ///< warm minus cold squares at the hottest point
  /// 0: uniformly heated board; 1: heat (and checker contrast) falls to 0 at heating_radius.
  double heating_unevenness = 0.0;
  /// Radius of the Gaussian heat spot, in units of the half-diagonal of the checker area.
  double heating_radius = 0.7;
  double column_noise_sigma = 0.0;  ///< fixed pattern: one offset per column and camera, counts
  /// Normal polarity: the board's dark squares look dark. Inverted: they are the warm ones and look
  /// bright, and the board's margin looks dark.
  bool inverted_polarity = false;
  /// Automatic gain: stretch [agc_low_percentile, agc_high_percentile] of the raw counts to the
  /// output range (with a little headroom); without it the raw counts are written (16-bit).
  bool agc = true;
  double agc_low_percentile = 0.5;
  double agc_high_percentile = 99.5;

  /// Empty when valid, else what is wrong.
  std::string Validate() const;
};

/// The physical board around the inner-corner grid of CheckerboardSpec.
struct BoardAppearance {
  /// Width of the plain margin around the checker area, in squares.
  double margin_squares = 0.75;
};

/// A camera ready for rendering: the model and the exact bearings of all pixel corners.
class RenderCamera {
 public:
  /// Throws std::invalid_argument for an unusable model or oversample outside [1, 8]. Images
  /// are rendered `oversample` times finer than the sensor's pixels, blurred there and averaged
  /// down (see BoardRenderer::ApplySensor).
  explicit RenderCamera(const CameraIntrinsics& intrinsics, int oversample = 3);
  ~RenderCamera();
  RenderCamera(RenderCamera&&) noexcept;
  RenderCamera& operator=(RenderCamera&&) noexcept;

  const CameraIntrinsics& intrinsics() const;
  int width() const;
  int height() const;
  int oversample() const;
  /// Pixel of a camera-frame point through the true model; false when it has none.
  bool Project(const Eigen::Vector3d& p_C, Eigen::Vector2d* pixel) const;
  bool Unproject(const Eigen::Vector2d& pixel, Eigen::Vector3d* bearing) const;

 private:
  friend class BoardRenderer;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Exact projections of all board corners (row-major, CheckerboardSpec::Index); `valid[i]` is
/// false where the model has no projection. These are the truth for detection tests.
std::vector<Eigen::Vector2d> ProjectBoardCorners(const RenderCamera& camera, const SE3d& T_C_K,
                                                 const CheckerboardSpec& board,
                                                 std::vector<bool>* valid = nullptr);

/// True when the whole checker area (all squares, not the margin) projects into the image at
/// least `margin_px` from its border and the camera looks at the board's front.
bool BoardFullyInView(const RenderCamera& camera, const SE3d& T_C_K, const CheckerboardSpec& board,
                      double margin_px = 1.0);

class BoardRenderer {
 public:
  BoardRenderer(CheckerboardSpec board, BoardAppearance appearance = {});

  /// Scene radiance integrated exactly over each fine pixel (CV_64F of oversample() times the
  /// camera's size; visible: grey levels, thermal: raw counts) before blur, vignetting and
  /// noise. Deterministic.
  cv::Mat RenderIdeal(const RenderCamera& camera, const SE3d& T_C_K,
                      const SensorModel& sensor) const;

  /// The finished image: CV_8U or CV_16U after blur, vignetting, noise, fixed-pattern noise
  /// (`column_offsets`: one per column, counts; may be empty) and gain.
  cv::Mat Render(const RenderCamera& camera, const SE3d& T_C_K, const SensorModel& sensor,
                 const std::vector<double>& column_offsets, std::mt19937_64* rng) const;

  /// What Render does after RenderIdeal: the Gaussian PSF on the fine image, averaging down by
  /// `oversample`, vignetting and illumination, column offsets, noise, gain and quantisation.
  static cv::Mat ApplySensor(const cv::Mat& ideal, int oversample, const SensorModel& sensor,
                             const std::vector<double>& column_offsets, std::mt19937_64* rng);

  const CheckerboardSpec& board() const { return board_; }

 private:
  CheckerboardSpec board_;
  BoardAppearance appearance_;
};

/// Where boards are put. Zero distances are derived from the board and the cameras: at
/// min_distance the checker area spans ~90% of the narrower camera's width, at max_distance ~65%
/// (close boards: corner precision of a low-resolution camera grows with the size of a square).
struct PoseDistribution {
  /// A board fully in view must cover at least this much of every camera's frame (coverage as
  /// MeasureCoverage defines it, the measure of calibrate's --min_coverage), so that a default
  /// set is usable whole by a default calibration. 0 disables the check.
  double min_coverage = 0.45;
  double min_distance = 0.0;    ///< m, board centre from the narrower camera
  double max_distance = 0.0;    ///< m
  double max_tilt_deg = 45.0;   ///< angle between the board normal and the viewing direction
  double max_roll_deg = 180.0;  ///< turn of the board about its normal, +- this
  /// Boards stay this far (pixels of each camera) inside both images.
  double margin_px = 2.0;
  /// Fraction of views whose board is placed partly outside the narrower camera's image.
  double partial_fraction = 0.0;
  int max_attempts_per_view = 20000;
};

/// The oversampling used for a sensor when CalibrationSetSimulation::oversample is 0.
int AutoOversample(const SensorModel& sensor);

/// Rig with the built-in defaults: cam0 640x480 visible (fx 800, the thermal camera's field of
/// view, as dual-spectrum rigs are usually matched), cam1 thermal of the given width
/// (160 -> 160x120, 80 -> 80x60; 0 -> no thermal camera), T_C1_C0 a 4 cm baseline, ~1 deg turn.
CameraRig DefaultSimulationRig(int thermal_width = 160);
/// Sensors that go with DefaultSimulationRig: visible, and thermal with moderate noise.
SensorModel DefaultVisibleSensor();
SensorModel DefaultThermalSensor();

struct CalibrationSetSimulation {
  CameraRig rig;  ///< cam0 visible; cam1 thermal when present (1 or 2 cameras)
  CheckerboardSpec board;
  BoardAppearance appearance;
  std::vector<SensorModel> sensors;  ///< one per camera
  PoseDistribution poses;
  int num_pairs = 40;
  uint64_t seed = 1;
  std::string image_extension = "png";  ///< png, tif, tiff or pgm
  int num_threads = 0;                  ///< 0: hardware_concurrency
  /// Rendering resolution per sensor pixel side (RenderCamera); 0: enough for the PSF to be
  /// sampled finely (blur sigma >= 1.2 fine pixels), at most 4.
  int oversample = 0;
  /// Empty when valid, else what is wrong.
  std::string Validate() const;
};

struct SimulatedView {
  std::string stem;
  SE3d T_C0_K;
  std::vector<bool> fully_in_view;                    ///< per camera
  std::vector<std::vector<Eigen::Vector2d>> corners;  ///< per camera, true projections
};

/// Samples the board poses (deterministic in the seed).
std::vector<SimulatedView> SampleViews(const CalibrationSetSimulation& simulation);

/// Renders the set and writes, each file atomically and only after everything rendered:
///   SET/visible/<stem>.<ext>, SET/thermal/<stem>.<ext>, SET/board.yaml,
///   SET/truth/camchain.yaml (true cameras, T_C1_C0), SET/truth/poses.csv (T_C0_K per stem),
///   SET/truth/corners.csv (true corners per image), SET/truth/views.csv (board fully in view).
/// `progress` (may be empty) is called after each rendered view. Throws std::invalid_argument
/// for invalid options, io::OutputError when a file cannot be written.
std::vector<SimulatedView> WriteSimulatedCalibrationSet(
    const CalibrationSetSimulation& simulation, const std::filesystem::path& set_dir,
    const std::function<void(int done, int total)>& progress = {});

/// The files a simulated set (WriteSimulatedCalibrationSet, WriteSimulatedHandEyeSet) may hold
/// from an earlier simulation into the same folder, for io::OutputSet: a re-run replaces the whole
/// set (no images of a larger earlier set, no hand-eye truth beside a calibration set).
std::vector<io::OwnedFiles> SimulatedSetFiles();

}  // namespace dualspec::calib
