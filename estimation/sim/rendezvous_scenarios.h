// Simulated rendezvous datasets: the TRON-like approach (rendezvous_trajectory.h), a 200 Hz
// mid-grade MEMS IMU with bias random walks, and a visible (vo0) and a thermal (vo1) VO stream at
// 1 Hz each, in the scenarios the thesis' TRON and LIRIS runs met (docs/simulator.md):
//   nominal        both VO streams throughout
//   washout        visible washed out for the first 48 s; thermal contrast fading from 50 s on
//   dark           no visible VO at all; sparse thermal VO for 50 s, then 60 s without any VO
//   power_cycling  each camera powered down twice, not concurrently (one 3 s overlap)
//   static         at rest for an hour (IMU noise identification, docs/imu-noise.md)
// Everything is deterministic per seed.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "estimation/io/asl_dataset.h"
#include "estimation/models/imu/imu_types.h"
#include "estimation/sim/rendezvous_trajectory.h"
#include "estimation/sim/vo_synthesis.h"

namespace dualspec {

enum class RendezvousScenario { kNominal, kWashout, kDark, kPowerCycling, kStatic };

/// Every scenario, in the order above.
const std::vector<RendezvousScenario>& AllRendezvousScenarios();
/// "nominal", "washout", "dark", "power_cycling", "static".
std::string ScenarioName(RendezvousScenario scenario);
/// The scenario called `name`, or nullopt.
std::optional<RendezvousScenario> ParseScenario(std::string_view name);
/// "nominal|washout|dark|power_cycling|static", for messages.
std::string ScenarioNameList();

struct ScenarioOptions {
  /// Seconds of data; <= 0 takes the scenario's default (110 s, static 3600 s). Windows of the
  /// rendezvous scenarios scale with it; the trajectory does not (its motion ends at ~98 s).
  double duration_s = 0.0;
  Eigen::Vector3d gravity_T = Eigen::Vector3d(0.0, 0.0, -9.81);  ///< a ground test, like TRON
  int64_t t0_ns = 1700000000LL * 1000000000LL;  ///< first IMU sample (Unix time, 2023-11-14)
};

/// Everything a simulation run uses; MakeScenarioSetup fills it, callers may adjust it.
struct ScenarioSetup {
  RendezvousScenario scenario = RendezvousScenario::kNominal;
  RendezvousTrajectoryParams trajectory;  ///< trajectory.t0_ns is the first IMU sample
  double duration_s = 110.0;
  ImuNoiseParams imu_noise;  ///< update_rate_hz is the IMU rate; written to sensors.yaml
  /// Initial biases are drawn per seed, per axis from N(0, sigma^2) (a turn-on bias).
  double initial_gyro_bias_sigma = 2e-3;   ///< rad/s
  double initial_accel_bias_sigma = 0.03;  ///< m/s^2
  Eigen::Vector3d gravity_T = Eigen::Vector3d(0.0, 0.0, -9.81);
  std::array<std::string, io::kDatasetCameras> camera_names = {"visible", "thermal"};
  /// T_I_C and the nominal sigmas here go to sensors.yaml as well (the fade does not).
  std::array<VoStreamConfig, io::kDatasetCameras> vo;
  /// When true, each stream's start_offset_s is drawn per seed in [0, 1 / rate_hz).
  bool random_start_offsets = true;
  /// Ground-truth rows per second; 0 = one per IMU sample. (static: 10 Hz, to keep an hour's
  /// ground truth small.)
  double ground_truth_rate_hz = 0.0;

  /// Empty when valid, else what is wrong.
  std::string Validate() const;
};

/// The scenario's setup. Options are not checked here: Validate() of the result says what is wrong.
ScenarioSetup MakeScenarioSetup(RendezvousScenario scenario, const ScenarioOptions& options = {});

struct SimulatedRendezvous {
  ScenarioSetup setup;  ///< as run (start offsets drawn)
  uint64_t seed = 0;
  /// sensors.yaml, imu0, vo0, vo1 and state_groundtruth_estimate0 (pose and velocity of I in T
  /// with the true biases).
  io::AslDataset dataset;
  std::array<VoStream, io::kDatasetCameras> vo;  ///< the streams with their per-frame truth
  ImuBias initial_bias;
};

/// Runs the setup. CHECK-fails on an invalid setup (see Validate()).
SimulatedRendezvous SimulateRendezvous(const ScenarioSetup& setup, uint64_t seed);
/// MakeScenarioSetup(scenario, options) then the run.
SimulatedRendezvous SimulateRendezvous(RendezvousScenario scenario, uint64_t seed,
                                       const ScenarioOptions& options = {});

/// The truth a dataset does not hold, beside it in dir/sim_truth/:
///   vo0.csv, vo1.csv  #timestamp [ns],status,outlier,range [m],sigma_position [m],
///                     sigma_rotation [rad]   one row per scheduled frame (status delivered,
///                     dropped or unavailable; outlier 0/1)
///   scenario.yaml     scenario, seed, duration, start offsets, windows, fade, initial biases
/// Formatted first, then each file is replaced atomically (io::OutputError on failure).
void WriteSimulationTruth(const std::filesystem::path& dir, const SimulatedRendezvous& sim);

}  // namespace dualspec
