// Synthetic datasets for the filter tests and benchmarks: a smooth motion of I in T, IMU samples
// of it with the noise and bias random walk of sensors.yaml, and VO rows T_T_C = T_T_I T_I_C with
// the VO noise model of sensors.yaml (position isotropic in T with sigma = base + per_metre *
// |p_T_C|, rotation R_meas = R_true Exp(n)), exactly as docs/formats.md defines it.
// No gtest here: tests/bench uses it too.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <utility>
#include <vector>

#include "estimation/filter/filter_types.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/models/geometry/se3.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/models/imu/preintegration.h"
#include "estimation/sim/imu_synthesis.h"
#include "estimation/sim/smooth_trajectory.h"

namespace dualspec::testing {

inline constexpr int64_t kSecond = 1000000000;

/// The ground truth as a filter state, biases included (a 9-state filter ignores them).
inline filter::NavState TruthState(const io::GroundTruthState& g) {
  return filter::NavStateFromGroundTruth(g);
}

/// The rig of data/demo/sensors.yaml: cameras along +x of I, thermal 1 degree off the visible.
inline io::SensorsConfig TestSensors() {
  io::SensorsConfig s;
  s.imu.update_rate_hz = 200.0;
  s.imu.gyroscope_noise_density = 1.7e-4;
  s.imu.gyroscope_random_walk = 2.0e-5;
  s.imu.accelerometer_noise_density = 2.0e-3;
  s.imu.accelerometer_random_walk = 3.0e-4;
  s.gravity_T = Eigen::Vector3d(0.0, 0.0, -9.81);
  Eigen::Matrix3d R0;
  R0 << 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0;
  io::CameraSensorConfig cam0;
  cam0.name = "visible";
  cam0.T_I_C = SE3d(R0, Eigen::Vector3d(0.05, 0.03, 0.0));
  cam0.vo_sigma_position_base = 0.005;
  cam0.vo_sigma_position_per_metre = 0.01;
  cam0.vo_sigma_rotation = 0.004;
  io::CameraSensorConfig cam1;
  cam1.name = "thermal";
  cam1.T_I_C = SE3d(R0 * ExpSO3<double>(Eigen::Vector3d(0.0, 0.0174533, 0.0)),
                    Eigen::Vector3d(0.05, -0.03, 0.002));
  cam1.vo_sigma_position_base = 0.008;
  cam1.vo_sigma_position_per_metre = 0.015;
  cam1.vo_sigma_rotation = 0.006;
  s.cams[0] = cam0;
  s.cams[1] = cam1;
  return s;
}

/// SmoothTrajectoryParams::Gentle() without its constant acceleration term, so that the range to
/// the target (and with it the VO noise) stays metre-scale over minutes.
inline SmoothTrajectoryParams TestTrajectoryParams(int64_t t0_ns) {
  SmoothTrajectoryParams p = SmoothTrajectoryParams::Gentle();
  p.t0_ns = t0_ns;
  p.a0.setZero();
  p.v0.setZero();
  return p;
}

struct SyntheticConfig {
  int64_t t0_ns = 1700000000000000000LL;  // an epoch-like origin, as real logs have
  double duration_s = 60.0;
  bool imu_noise = true;
  bool bias_random_walk = true;
  ImuBias initial_bias;
  double vo_rate_hz = 1.0;
  std::array<bool, io::kDatasetCameras> vo_enabled{{true, true}};
  /// First frame this long after t0 (multiples of the IMU period keep rows on IMU instants).
  std::array<double, io::kDatasetCameras> vo_offset_s{{0.0, 0.5}};
  /// No rows in [begin, end) seconds since t0.
  std::array<std::vector<std::pair<double, double>>, io::kDatasetCameras> vo_off;
  bool vo_noise = true;
  uint64_t seed = 1;
};

struct SyntheticData {
  io::AslDataset dataset;  ///< ground truth at every IMU sample
};

/// Draws a bias from the prior sigmas (per axis).
inline ImuBias DrawBias(double sigma_g, double sigma_a, std::mt19937_64* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  ImuBias b;
  for (int k = 0; k < 3; ++k) {
    b.b_g[k] = sigma_g * n(*rng);
    b.b_a[k] = sigma_a * n(*rng);
  }
  return b;
}

inline SyntheticData MakeSyntheticData(const SyntheticConfig& c,
                                       const io::SensorsConfig& sensors = TestSensors()) {
  SyntheticData out;
  io::AslDataset& ds = out.dataset;
  ds.sensors = sensors;
  const SmoothTrajectory trajectory(TestTrajectoryParams(c.t0_ns));
  std::mt19937_64 rng(c.seed);
  ImuBiasModel bias_model;
  bias_model.initial = c.initial_bias;
  bias_model.random_walk = c.bias_random_walk;
  std::vector<ImuBias> true_bias;
  const int64_t t1_ns = c.t0_ns + static_cast<int64_t>(std::llround(c.duration_s * 1e9));
  ds.imu = SynthesizeImu(trajectory, sensors.gravity_T, c.t0_ns, t1_ns, sensors.imu.update_rate_hz,
                         c.imu_noise ? &sensors.imu : nullptr, bias_model, &rng, &true_bias);
  std::vector<io::GroundTruthState> gt;
  gt.reserve(ds.imu.size());
  for (size_t k = 0; k < ds.imu.size(); ++k) {
    const TrajectoryState s = trajectory.EvaluateNs(ds.imu[k].t_ns);
    io::GroundTruthState g;
    g.t_ns = ds.imu[k].t_ns;
    g.T_T_I = SE3d(s.R_T_I, s.p_T_I);
    g.v_T_I = s.v_T_I;
    g.b_g = true_bias[k].b_g;
    g.b_a = true_bias[k].b_a;
    gt.push_back(g);
  }
  ds.ground_truth = std::move(gt);

  std::normal_distribution<double> normal(0.0, 1.0);
  for (int cam = 0; cam < io::kDatasetCameras; ++cam) {
    if (!c.vo_enabled[cam] || !sensors.cams[cam]) continue;
    const io::CameraSensorConfig& config = *sensors.cams[cam];
    for (int k = 0;; ++k) {
      const double t_s = c.vo_offset_s[cam] + k / c.vo_rate_hz;
      if (t_s > c.duration_s) break;
      bool off = false;
      for (const auto& [b, e] : c.vo_off[cam]) off = off || (t_s >= b && t_s < e);
      // Draw the noise whatever happens to the frame, so switching frames off does not reshuffle
      // the noise of the others.
      Eigen::Vector3d n_rot, n_pos;
      for (int a = 0; a < 3; ++a) n_rot[a] = normal(rng);
      for (int a = 0; a < 3; ++a) n_pos[a] = normal(rng);
      if (off) continue;
      io::VoMeasurement row;
      row.t_ns = c.t0_ns + static_cast<int64_t>(std::llround(t_s * 1e9));
      row.camera = cam;
      const TrajectoryState s = trajectory.EvaluateNs(row.t_ns);
      const SE3d T_T_C = SE3d(s.R_T_I, s.p_T_I) * config.T_I_C;
      if (c.vo_noise) {
        const double sigma_p = config.VoSigmaPosition(T_T_C.translation().norm());
        row.T_T_C = SE3d(T_T_C.rotation() * ExpQuaternion<double>(config.vo_sigma_rotation * n_rot),
                         T_T_C.translation() + sigma_p * n_pos);
      } else {
        row.T_T_C = T_T_C;
      }
      ds.vo[cam].push_back(row);
    }
  }
  return out;
}

}  // namespace dualspec::testing
