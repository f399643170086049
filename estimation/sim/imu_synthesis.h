// IMU signals of a known motion: exact specific force and angular rate, optionally corrupted by
// white noise and bias random walks with the continuous-time figures of ImuNoiseParams.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <vector>

#include "estimation/models/imu/imu_types.h"
#include "estimation/sim/trajectory.h"

namespace dualspec {

struct ImuBiasModel {
  ImuBias initial;  ///< bias at the first sample
  /// When true and noise is given, the biases random-walk with noise->gyroscope_random_walk and
  /// noise->accelerometer_random_walk; otherwise they stay at `initial`.
  bool random_walk = true;
};

/// What an ideal accelerometer on I measures: f_I = R_T_I^T (a_T_I - g_T).
Eigen::Vector3d IdealSpecificForce(const TrajectoryState& state, const Eigen::Vector3d& gravity_T);

/// Noise-free, bias-free sample of the trajectory at t_ns.
ImuSample IdealImuSample(const Trajectory& trajectory, const Eigen::Vector3d& gravity_T,
                         int64_t t_ns);

/// Adds to ideal samples: the bias b_k (b_0 = initial, b_{k+1} = b_k + sigma_rw sqrt(t_{k+1} - t_k)
/// xi), and white noise of sigma_d = sigma_c / sqrt(sample_period_s), independent per sample and
/// axis. noise == nullptr adds the constant initial bias only. rng is needed whenever a sigma is
/// non-zero. true_bias, when non-null, receives the bias of every sample.
std::vector<ImuSample> CorruptImu(const std::vector<ImuSample>& ideal, double sample_period_s,
                                  const ImuNoiseParams* noise, const ImuBiasModel& bias_model,
                                  std::mt19937_64* rng, std::vector<ImuBias>* true_bias = nullptr);

/// Samples at t_k = t0_ns + round(k 1e9 / rate_hz) for every t_k <= t1_ns, corrupted as by
/// CorruptImu with sample period 1 / rate_hz (the preintegration takes its per-sample sigma from
/// noise->update_rate_hz: keep the two equal). Empty when t1_ns < t0_ns.
std::vector<ImuSample> SynthesizeImu(const Trajectory& trajectory, const Eigen::Vector3d& gravity_T,
                                     int64_t t0_ns, int64_t t1_ns, double rate_hz,
                                     const ImuNoiseParams* noise, const ImuBiasModel& bias_model,
                                     std::mt19937_64* rng,
                                     std::vector<ImuBias>* true_bias = nullptr);

}  // namespace dualspec
