#include "estimation/sim/imu_synthesis.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <string>

namespace dualspec {
namespace {

Eigen::Vector3d Gaussian3(double sigma, std::normal_distribution<double>* normal,
                          std::mt19937_64* rng) {
  if (sigma == 0.0) return Eigen::Vector3d::Zero();
  return sigma * Eigen::Vector3d((*normal)(*rng), (*normal)(*rng), (*normal)(*rng));
}

}  // namespace

Eigen::Vector3d IdealSpecificForce(const TrajectoryState& state, const Eigen::Vector3d& gravity_T) {
  return state.R_T_I.transpose() * (state.a_T_I - gravity_T);
}

ImuSample IdealImuSample(const Trajectory& trajectory, const Eigen::Vector3d& gravity_T,
                         int64_t t_ns) {
  const TrajectoryState state = trajectory.EvaluateNs(t_ns);
  ImuSample sample;
  sample.t_ns = t_ns;
  sample.gyro = state.omega_I;
  sample.accel = IdealSpecificForce(state, gravity_T);
  return sample;
}

std::vector<ImuSample> CorruptImu(const std::vector<ImuSample>& ideal, double sample_period_s,
                                  const ImuNoiseParams* noise, const ImuBiasModel& bias_model,
                                  std::mt19937_64* rng, std::vector<ImuBias>* true_bias) {
  double sigma_g = 0.0, sigma_a = 0.0, walk_g = 0.0, walk_a = 0.0;  // walks: per sqrt(s)
  if (noise != nullptr) {
    const std::string why = noise->Validate();
    CHECK(why.empty()) << "invalid IMU noise parameters: " << why;
    CHECK(std::isfinite(sample_period_s) && sample_period_s > 0.0)
        << "sample period must be positive, got " << sample_period_s;
    sigma_g = noise->GyroDiscreteSigma(sample_period_s);
    sigma_a = noise->AccelDiscreteSigma(sample_period_s);
    if (bias_model.random_walk) {
      walk_g = noise->gyroscope_random_walk;
      walk_a = noise->accelerometer_random_walk;
    }
  }
  CHECK(rng != nullptr || (sigma_g == 0.0 && sigma_a == 0.0 && walk_g == 0.0 && walk_a == 0.0))
      << "a random generator is needed to add noise";

  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<ImuSample> out;
  out.reserve(ideal.size());
  if (true_bias != nullptr) {
    true_bias->clear();
    true_bias->reserve(ideal.size());
  }
  ImuBias bias = bias_model.initial;
  for (size_t k = 0; k < ideal.size(); ++k) {
    if (k > 0) {
      // The bias random-walks between the sample instants (actual spacing, jitter included).
      const double dt = 1e-9 * static_cast<double>(ideal[k].t_ns - ideal[k - 1].t_ns);
      const double sqrt_dt = std::sqrt(std::max(dt, 0.0));
      bias.b_g += Gaussian3(walk_g * sqrt_dt, &normal, rng);
      bias.b_a += Gaussian3(walk_a * sqrt_dt, &normal, rng);
    }
    ImuSample s = ideal[k];
    s.gyro += bias.b_g + Gaussian3(sigma_g, &normal, rng);
    s.accel += bias.b_a + Gaussian3(sigma_a, &normal, rng);
    out.push_back(s);
    if (true_bias != nullptr) true_bias->push_back(bias);
  }
  return out;
}

std::vector<ImuSample> SynthesizeImu(const Trajectory& trajectory, const Eigen::Vector3d& gravity_T,
                                     int64_t t0_ns, int64_t t1_ns, double rate_hz,
                                     const ImuNoiseParams* noise, const ImuBiasModel& bias_model,
                                     std::mt19937_64* rng, std::vector<ImuBias>* true_bias) {
  CHECK(std::isfinite(rate_hz) && rate_hz > 0.0) << "IMU rate must be positive, got " << rate_hz;
  std::vector<ImuSample> ideal;
  if (t1_ns >= t0_ns) {
    const double period_ns = 1e9 / rate_hz;
    ideal.reserve(static_cast<size_t>(static_cast<double>(t1_ns - t0_ns) / period_ns) + 1);
    // Offsets from t0 are rounded one by one so that a non-integer period does not drift.
    for (int64_t k = 0;; ++k) {
      const int64_t t_ns = t0_ns + std::llround(static_cast<double>(k) * period_ns);
      if (t_ns > t1_ns) break;
      ideal.push_back(IdealImuSample(trajectory, gravity_T, t_ns));
    }
  }
  return CorruptImu(ideal, 1.0 / rate_hz, noise, bias_model, rng, true_bias);
}

}  // namespace dualspec
