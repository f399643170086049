// Visual-odometry pose streams of a known motion: what a camera's VO front end would output
// (T_T_C at the frame rate), with range-dependent noise, random dropouts, gross outliers (false
// detections), blind or powered-down windows and a contrast fade (docs/simulator.md).
#pragma once

#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "estimation/io/asl_dataset.h"
#include "estimation/models/geometry/se3.h"
#include "estimation/sim/trajectory.h"

namespace dualspec {

/// [begin_s, end_s), seconds since the trajectory origin.
struct TimeInterval {
  double begin_s = 0.0;
  double end_s = 0.0;
  bool Contains(double t) const { return t >= begin_s && t < end_s; }
};

/// A linear degradation: nothing before start_s, full effect from end_s on, linear in between
/// (a target losing its thermal contrast as it warms up to room temperature, as in TRON).
struct VoFade {
  double start_s = std::numeric_limits<double>::infinity();
  double end_s = std::numeric_limits<double>::infinity();
  double noise_scale_at_end = 1.0;          ///< multiplies both sigmas at full effect
  double dropout_probability_at_end = 0.0;  ///< replaces dropout_probability at full effect

  /// 0 before start_s, 1 from end_s on.
  double Weight(double t) const;
};

struct VoStreamConfig {
  int camera = 0;  ///< 0 = vo0 (visible), 1 = vo1 (thermal); stored in each measurement
  SE3d T_I_C;      ///< camera in the IMU frame (T_imu_cam of sensors.yaml)
  double rate_hz = 1.0;
  /// First frame at t0 + start_offset_s; frames every 1 / rate_hz up to end_s (inclusive). Each
  /// stream has its own offset: the cameras are not synchronised.
  double start_offset_s = 0.0;
  double end_s = 0.0;
  /// Position sigma (m, per axis, isotropic in T) = base + per_metre * range, range = |p_T_C|
  /// (distance from the camera to the target origin); rotation sigma (rad, per axis) of the
  /// right perturbation R_meas = R_true Exp(n).
  double sigma_position_base = 0.0;
  double sigma_position_per_metre = 0.0;
  double sigma_rotation = 0.0;
  /// Each frame is lost with this probability (no features tracked).
  double dropout_probability = 0.0;
  /// Each delivered frame is a gross outlier with this probability: on top of its noise, a jump
  /// of outlier_position_m to 2 outlier_position_m (uniform) in a random direction and a rotation
  /// of outlier_rotation_rad to 2 outlier_rotation_rad about a random axis.
  double outlier_probability = 0.0;
  double outlier_position_m = 0.3;
  double outlier_rotation_rad = 0.2;
  /// No frame at all in these intervals (blinded or powered down).
  std::vector<TimeInterval> unavailable;
  VoFade fade;

  /// Empty when valid, else what is wrong (rates, sigmas, probabilities, intervals).
  std::string Validate() const;
};

enum class VoFrameStatus {
  kDelivered,    ///< a row of the stream (possibly an outlier)
  kDropped,      ///< lost to a random dropout
  kUnavailable,  ///< inside an `unavailable` interval
};

/// "delivered", "dropped", "unavailable".
const char* VoFrameStatusName(VoFrameStatus status);

/// The truth behind one scheduled frame.
struct VoFrameTruth {
  int64_t t_ns = 0;
  VoFrameStatus status = VoFrameStatus::kDelivered;
  SE3d T_T_C;                   ///< true pose
  double range_m = 0.0;         ///< |p_T_C|
  double sigma_position = 0.0;  ///< m, the sigma that applies at this frame (fade included)
  double sigma_rotation = 0.0;  ///< rad
  bool outlier = false;         ///< delivered frames only
  int measurement_index = -1;   ///< index in VoStream::measurements when delivered
};

struct VoStream {
  std::vector<io::VoMeasurement> measurements;  ///< sorted, strictly increasing t_ns
  std::vector<VoFrameTruth> frames;             ///< every scheduled frame, in time order

  size_t Count(VoFrameStatus status) const;
  size_t OutlierCount() const;
  /// One flag per measurement, true for a gross outlier.
  std::vector<bool> OutlierFlags() const;
  /// The truth of measurements[i].
  const VoFrameTruth& TruthOf(size_t i) const;
};

/// Frame k is due at t0 + round((start_offset_s + k / rate_hz) 1e9) ns for every such time
/// <= t0 + end_s. For a frame outside `unavailable`, in order: dropout (probability from the
/// fade), noise, outlier. Every frame draws the same random numbers whatever happens to it, so
/// that changing a probability or window does not reshuffle the noise of the other frames.
/// CHECK-fails on an invalid config.
VoStream SynthesizeVo(const Trajectory& trajectory, const VoStreamConfig& config,
                      std::mt19937_64* rng);

}  // namespace dualspec
