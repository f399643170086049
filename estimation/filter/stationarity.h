// Detection of the rig's rest at the start of a run, from the IMU alone (docs/ekf.md, "Static
// start"). Used by the runner to apply zero-velocity pseudo-measurements while the rig is at rest.
//
// Rest here means zero *velocity* of the IMU relative to the target (which is static in the
// inertial frame in everything this toolkit simulates or was tested on). The attitude may move:
// a rig on a robot arm sways and vibrates while "at rest", so the gyro is not near zero and a
// gyro-variance test would call it moving. The test is therefore on the accelerometer with the
// rotation taken out: over a window of N samples, every specific force is rotated into the
// frame of the window's first sample with the gyro (midpoint integration),
//
//     f~_j = R_0j f_j,   R_0j = prod Exp((w_k + w_k+1)/2 dt_k),
//
// which at rest is the constant -R_T_I(t0)^T g + b_a plus white noise (the accelerometer bias
// turns with the IMU only by the jitter's angle: negligible). The statistic
//
//     T = sum_j |f~_j - mean(f~)|^2 / sigma_a^2,   sigma_a^2 = accel noise density^2 / dt
//
// is chi^2 with 3 (N - 1) dof at rest; the window is static when T is below that distribution's
// `probability` quantile and the mean's magnitude is |g| within what the accelerometer bias prior
// and the noise allow (the variance test cannot see a constant acceleration). Thresholds come from
// the noise figures of sensors.yaml only. An IMU cannot tell rest from uniform motion: a dataset
// that starts moving at a constant velocity must be run with static start off.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <iterator>
#include <string>

#include "estimation/models/geometry/so3.h"
#include "estimation/models/imu/imu_types.h"

namespace dualspec::filter {

struct StationarityOptions {
  double window_s = 0.5;         ///< length of a test window
  double hop_s = 0.05;           ///< a window is tested every hop_s
  double probability = 0.99999;  ///< chi-square quantile of the variance test
  /// 1 sigma of the accelerometer bias per axis assumed by the magnitude test (m/s^2).
  double accel_bias_sigma = 0.1;

  std::string Validate() const;
};

/// Result of one window test.
struct StationarityTest {
  int64_t begin_ns = 0;
  int64_t end_ns = 0;
  int samples = 0;
  double statistic = 0.0;            ///< T above
  double threshold = 0.0;            ///< its quantile
  double magnitude_error = 0.0;      ///< | |mean f~| - |g| |, m/s^2
  double magnitude_threshold = 0.0;  ///< m/s^2
  bool is_static = false;
};

/// Mean specific force of consecutive samples [begin, end) (at least one), each rotated into
/// the frame of the first with the gyro (midpoint): at rest, -R_T_I(begin)^T g + b_a.
template <typename It>
Eigen::Vector3d MeanSpecificForce(It begin, It end);

/// Tests one window of consecutive samples (at least 3); exposed for tests.
StationarityTest TestStationarity(const std::deque<ImuSample>& window, const ImuNoiseParams& noise,
                                  double gravity_norm, const StationarityOptions& options);

/// The rest at the start of a stream. Fed every IMU sample in time order, it tests a window every
/// hop; the start phase is static while every tested window is, and ends at the first window that
/// is not (or at End()). Samples up to the centre of the last static window are static; with no
/// static window before the first moving one there is no static phase. Sample times up to
/// DecidedUntilNs() have a known status: a real-time user holds samples until then, which costs a
/// latency of about window_s / 2 + hop_s, during the start phase only.
class StaticStartDetector {
 public:
  StaticStartDetector(const ImuNoiseParams& noise, double gravity_norm,
                      const StationarityOptions& options);

  void Push(const ImuSample& sample);
  /// Ends the start phase (no more data, or a pseudo-measurement was found inconsistent).
  void End();
  /// Ends the phase at t_ns: samples after t_ns are not static.
  void EndAt(int64_t t_ns);

  bool Ended() const { return ended_; }
  /// The status of every sample up to this time is known (int64 max once ended).
  int64_t DecidedUntilNs() const;
  /// Whether the sample at t_ns (decided) belongs to the static start.
  bool IsStatic(int64_t t_ns) const { return have_static_ && t_ns <= static_until_ns_; }
  bool HaveStatic() const { return have_static_; }
  /// Latest static sample time (valid when HaveStatic()).
  int64_t StaticUntilNs() const { return static_until_ns_; }
  int WindowsTested() const { return windows_tested_; }
  /// The first window that was not static (valid when Ended() by motion).
  const StationarityTest& LastTest() const { return last_test_; }

 private:
  ImuNoiseParams noise_;
  double gravity_norm_;
  StationarityOptions options_;
  int window_samples_;
  int hop_samples_;
  std::deque<ImuSample> window_;
  int since_test_ = 0;
  bool ended_ = false;
  bool have_static_ = false;
  int64_t static_until_ns_ = 0;
  int64_t first_ns_ = 0;
  bool have_first_ = false;
  int windows_tested_ = 0;
  StationarityTest last_test_;
};

template <typename It>
Eigen::Vector3d MeanSpecificForce(It begin, It end) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d sum = begin->accel;
  int n = 1;
  for (It prev = begin, it = std::next(begin); it != end; prev = it, ++it, ++n) {
    const double dt = 1e-9 * static_cast<double>(it->t_ns - prev->t_ns);
    R = R * ExpSO3<double>(0.5 * (prev->gyro + it->gyro) * dt);
    sum += R * it->accel;
  }
  return sum / static_cast<double>(n);
}

}  // namespace dualspec::filter
