#include "estimation/sim/rendezvous_scenarios.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <sstream>

#include "estimation/io/csv.h"
#include "estimation/io/yaml_util.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/sim/imu_synthesis.h"

namespace dualspec {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kRendezvousDuration = 110.0;  // s, the TRON runs' length
constexpr double kStaticDuration = 3600.0;     // s
constexpr double kMaxDuration = 86400.0;       // s; beyond, the files get unwieldy
constexpr double kMaxImuSamples = 2e7;

struct NamedScenario {
  RendezvousScenario scenario;
  const char* name;
};
constexpr NamedScenario kScenarios[] = {
    {RendezvousScenario::kNominal, "nominal"}, {RendezvousScenario::kWashout, "washout"},
    {RendezvousScenario::kDark, "dark"},       {RendezvousScenario::kPowerCycling, "power_cycling"},
    {RendezvousScenario::kStatic, "static"},
};

// The rig of data/demo/sensors.yaml: the cameras look along +x of I (camera z = I x, camera
// x = -I y, camera y = -I z); the thermal camera is turned by -1 degree about the visible
// camera's y axis and sits 2 mm above it.
SE3d VisibleCameraInImu() {
  Eigen::Matrix3d R_I_C0;
  R_I_C0 << 0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0;
  return SE3d(R_I_C0, Eigen::Vector3d(0.05, 0.03, 0.0));
}
SE3d ThermalCameraInImu() {
  const double one_degree = kDegToRad;
  const Eigen::Matrix3d R_C0_C1 = ExpSO3(Eigen::Vector3d(0.0, -one_degree, 0.0));
  return SE3d(VisibleCameraInImu().R() * R_C0_C1, Eigen::Vector3d(0.0500473, -0.0300085, 0.002));
}

// Seeds one generator per purpose, so that e.g. the VO noise does not change when the IMU
// length does.
std::mt19937_64 Generator(uint64_t seed, uint32_t purpose) {
  std::seed_seq seq{static_cast<uint32_t>(seed & 0xffffffffu), static_cast<uint32_t>(seed >> 32),
                    purpose};
  return std::mt19937_64(seq);
}

Eigen::Vector3d Gaussian3(double sigma, std::mt19937_64* rng) {
  std::normal_distribution<double> normal(0.0, sigma);
  const double x = normal(*rng);
  const double y = normal(*rng);
  const double z = normal(*rng);
  return Eigen::Vector3d(x, y, z);
}

// Interval [begin, end) clipped to the data, for the truth file (which holds finite numbers).
std::vector<double> Clipped(const TimeInterval& interval, double duration_s) {
  return {std::clamp(interval.begin_s, 0.0, duration_s),
          std::clamp(interval.end_s, 0.0, duration_s)};
}

}  // namespace

const std::vector<RendezvousScenario>& AllRendezvousScenarios() {
  static const std::vector<RendezvousScenario> all = [] {
    std::vector<RendezvousScenario> v;
    for (const NamedScenario& s : kScenarios) v.push_back(s.scenario);
    return v;
  }();
  return all;
}

std::string ScenarioName(RendezvousScenario scenario) {
  for (const NamedScenario& s : kScenarios)
    if (s.scenario == scenario) return s.name;
  return "?";
}

std::optional<RendezvousScenario> ParseScenario(std::string_view name) {
  for (const NamedScenario& s : kScenarios)
    if (name == s.name) return s.scenario;
  return std::nullopt;
}

std::string ScenarioNameList() {
  std::string list;
  for (const NamedScenario& s : kScenarios) list += (list.empty() ? "" : "|") + std::string(s.name);
  return list;
}

std::string ScenarioSetup::Validate() const {
  std::ostringstream why;
  const std::string trajectory_why = trajectory.Validate();
  if (!trajectory_why.empty()) why << "trajectory: " << trajectory_why << "; ";
  if (!(std::isfinite(duration_s) && duration_s > 0.0 && duration_s <= kMaxDuration))
    why << "duration must be in (0, " << kMaxDuration << "] s (got " << duration_s << "); ";
  const std::string imu_why = imu_noise.Validate();
  if (!imu_why.empty()) why << "imu: " << imu_why << "; ";
  if (imu_why.empty() && std::isfinite(duration_s) &&
      duration_s * imu_noise.update_rate_hz > kMaxImuSamples)
    why << "duration * IMU rate exceeds " << kMaxImuSamples << " samples; ";
  if (!(std::isfinite(initial_gyro_bias_sigma) && initial_gyro_bias_sigma >= 0.0 &&
        std::isfinite(initial_accel_bias_sigma) && initial_accel_bias_sigma >= 0.0))
    why << "initial bias sigmas must be finite and >= 0; ";
  if (!gravity_T.allFinite()) why << "gravity_T must be finite; ";
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const std::string vo_why = vo[c].Validate();
    if (!vo_why.empty()) why << "vo" << c << ": " << vo_why << "; ";
    if (vo[c].camera != c) why << "vo" << c << ".camera must be " << c << "; ";
    if (camera_names[c].empty()) why << "camera_names[" << c << "] is empty; ";
  }
  if (!(std::isfinite(ground_truth_rate_hz) && ground_truth_rate_hz >= 0.0))
    why << "ground_truth_rate_hz must be finite and >= 0; ";
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

ScenarioSetup MakeScenarioSetup(RendezvousScenario scenario, const ScenarioOptions& options) {
  ScenarioSetup setup;
  setup.scenario = scenario;
  const bool is_static = scenario == RendezvousScenario::kStatic;
  setup.duration_s = options.duration_s > 0.0 ? options.duration_s
                                              : (is_static ? kStaticDuration : kRendezvousDuration);
  setup.trajectory =
      is_static ? RendezvousTrajectoryParams::Static() : RendezvousTrajectoryParams::TronApproach();
  setup.trajectory.t0_ns = options.t0_ns;
  setup.gravity_T = options.gravity_T;
  if (is_static) setup.ground_truth_rate_hz = 10.0;

  // Mid-grade MEMS IMU (data/demo/sensors.yaml).
  setup.imu_noise.update_rate_hz = 200.0;
  setup.imu_noise.gyroscope_noise_density = 1.7e-4;
  setup.imu_noise.gyroscope_random_walk = 2.0e-5;
  setup.imu_noise.accelerometer_noise_density = 2.0e-3;
  setup.imu_noise.accelerometer_random_walk = 3.0e-4;

  // VO at 1 Hz per camera (TRON), noise of data/demo/sensors.yaml; a few false detections.
  VoStreamConfig& visible = setup.vo[0];
  visible.camera = 0;
  visible.T_I_C = VisibleCameraInImu();
  visible.sigma_position_base = 0.005;
  visible.sigma_position_per_metre = 0.01;
  visible.sigma_rotation = 0.004;
  visible.dropout_probability = 0.05;
  visible.outlier_probability = 0.03;
  VoStreamConfig& thermal = setup.vo[1];
  thermal.camera = 1;
  thermal.T_I_C = ThermalCameraInImu();
  thermal.sigma_position_base = 0.008;
  thermal.sigma_position_per_metre = 0.015;
  thermal.sigma_rotation = 0.006;
  thermal.dropout_probability = 0.08;
  thermal.outlier_probability = 0.03;
  for (VoStreamConfig& vo : setup.vo) {
    vo.rate_hz = 1.0;
    vo.end_s = setup.duration_s;
    vo.outlier_position_m = 0.3;
    vo.outlier_rotation_rad = 0.2;
  }

  // Windows are placed for the 110 s runs and scale with the duration.
  const double f = setup.duration_s / kRendezvousDuration;
  switch (scenario) {
    case RendezvousScenario::kNominal:
    case RendezvousScenario::kStatic:
      break;
    case RendezvousScenario::kWashout:
      // TRON, Soyuz under the spotlight: no visible VO for the first 48 s; the frozen target
      // warms up, so the thermal VO gets noisier and rarer towards the end.
      visible.unavailable = {{0.0, 48.0 * f}};
      thermal.fade.start_s = 50.0 * f;
      thermal.fade.end_s = setup.duration_s;
      thermal.fade.noise_scale_at_end = 4.0;
      thermal.fade.dropout_probability_at_end = 0.85;
      break;
    case RendezvousScenario::kDark:
      // TRON in darkness: the visible camera sees nothing; "very few" thermal updates during
      // the first ~50 s, then none.
      visible.unavailable = {{-kInf, kInf}};
      thermal.dropout_probability = 0.5;
      thermal.unavailable = {{50.0 * f, kInf}};
      break;
    case RendezvousScenario::kPowerCycling:
      // LIRIS: the cameras power-cycle, not concurrently; one short overlap without any VO.
      visible.unavailable = {{15.0 * f, 30.0 * f}, {60.0 * f, 75.0 * f}};
      thermal.unavailable = {{35.0 * f, 50.0 * f}, {72.0 * f, 88.0 * f}};
      break;
  }
  return setup;
}

SimulatedRendezvous SimulateRendezvous(const ScenarioSetup& setup, uint64_t seed) {
  const std::string why = setup.Validate();
  CHECK(why.empty()) << "invalid scenario setup: " << why;
  SimulatedRendezvous sim;
  sim.setup = setup;
  sim.seed = seed;
  const RendezvousTrajectory trajectory(setup.trajectory);
  const int64_t t0_ns = setup.trajectory.t0_ns;
  const int64_t t1_ns = t0_ns + std::llround(setup.duration_s * 1e9);

  // IMU with a turn-on bias drawn per seed, then the random walk.
  std::mt19937_64 bias_rng = Generator(seed, 1);
  sim.initial_bias.b_g = Gaussian3(setup.initial_gyro_bias_sigma, &bias_rng);
  sim.initial_bias.b_a = Gaussian3(setup.initial_accel_bias_sigma, &bias_rng);
  ImuBiasModel bias_model;
  bias_model.initial = sim.initial_bias;
  bias_model.random_walk = true;
  std::mt19937_64 imu_rng = Generator(seed, 2);
  std::vector<ImuBias> true_bias;
  io::AslDataset& dataset = sim.dataset;
  dataset.imu =
      SynthesizeImu(trajectory, setup.gravity_T, t0_ns, t1_ns, setup.imu_noise.update_rate_hz,
                    &setup.imu_noise, bias_model, &imu_rng, &true_bias);

  // Ground truth at the IMU instants (every n-th one when a lower rate is asked for).
  size_t step = 1;
  if (setup.ground_truth_rate_hz > 0.0) {
    step = static_cast<size_t>(
        std::max(1.0, std::round(setup.imu_noise.update_rate_hz / setup.ground_truth_rate_hz)));
  }
  std::vector<io::GroundTruthState> ground_truth;
  ground_truth.reserve(dataset.imu.size() / step + 1);
  for (size_t k = 0; k < dataset.imu.size(); k += step) {
    const TrajectoryState state = trajectory.EvaluateNs(dataset.imu[k].t_ns);
    io::GroundTruthState row;
    row.t_ns = dataset.imu[k].t_ns;
    row.T_T_I = SE3d(state.R_T_I, state.p_T_I);
    row.v_T_I = state.v_T_I;
    row.b_g = true_bias[k].b_g;
    row.b_a = true_bias[k].b_a;
    ground_truth.push_back(row);
  }
  dataset.ground_truth = std::move(ground_truth);

  // VO streams, each with its own generator and (unsynchronised) start offset.
  std::mt19937_64 offset_rng = Generator(seed, 3);
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    VoStreamConfig& config = sim.setup.vo[c];
    std::uniform_real_distribution<double> offset(0.0, 1.0 / config.rate_hz);
    const double drawn = offset(offset_rng);  // drawn always: same offsets whatever the flags
    if (setup.random_start_offsets) config.start_offset_s = drawn;
    std::mt19937_64 vo_rng = Generator(seed, 10 + static_cast<uint32_t>(c));
    sim.vo[c] = SynthesizeVo(trajectory, config, &vo_rng);
    dataset.vo[c] = sim.vo[c].measurements;

    io::CameraSensorConfig camera;
    camera.name = setup.camera_names[c];
    camera.T_I_C = config.T_I_C;
    camera.vo_sigma_position_base = config.sigma_position_base;
    camera.vo_sigma_position_per_metre = config.sigma_position_per_metre;
    camera.vo_sigma_rotation = config.sigma_rotation;
    dataset.sensors.cams[c] = camera;
  }
  dataset.sensors.imu = setup.imu_noise;
  dataset.sensors.gravity_T = setup.gravity_T;
  return sim;
}

SimulatedRendezvous SimulateRendezvous(RendezvousScenario scenario, uint64_t seed,
                                       const ScenarioOptions& options) {
  return SimulateRendezvous(MakeScenarioSetup(scenario, options), seed);
}

void WriteSimulationTruth(const std::filesystem::path& dir, const SimulatedRendezvous& sim) {
  const std::filesystem::path truth_dir = dir / "sim_truth";
  std::vector<io::CsvWriter> tables;
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    io::CsvWriter table(truth_dir / ("vo" + std::to_string(c) + ".csv"),
                        "#timestamp [ns],status,outlier,range [m],sigma_position [m],"
                        "sigma_rotation [rad]");
    for (const VoFrameTruth& frame : sim.vo[c].frames) {
      table.Timestamp(frame.t_ns)
          .Text(VoFrameStatusName(frame.status))
          .Int(frame.outlier ? 1 : 0)
          .Double(frame.range_m)
          .Double(frame.sigma_position)
          .Double(frame.sigma_rotation);
      table.EndRow();
    }
    tables.push_back(std::move(table));
  }

  const ScenarioSetup& setup = sim.setup;
  io::YamlWriter yaml(truth_dir / "scenario.yaml");
  yaml.Comment("Simulation settings and truth not in the dataset (docs/simulator.md).");
  yaml.String(0, "scenario", ScenarioName(setup.scenario));
  yaml.String(0, "seed", std::to_string(sim.seed));  // a string: uint64 exceeds YAML ints
  yaml.Number(0, "duration", setup.duration_s);
  yaml.Integer(0, "t0_ns", setup.trajectory.t0_ns);
  yaml.Numbers(0, "initial_gyro_bias",
               {sim.initial_bias.b_g.x(), sim.initial_bias.b_g.y(), sim.initial_bias.b_g.z()});
  yaml.Numbers(0, "initial_accel_bias",
               {sim.initial_bias.b_a.x(), sim.initial_bias.b_a.y(), sim.initial_bias.b_a.z()});
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const VoStreamConfig& vo = setup.vo[c];
    const VoStream& stream = sim.vo[c];
    yaml.Key(0, "vo" + std::to_string(c));
    yaml.String(1, "name", setup.camera_names[c]);
    yaml.Number(1, "rate", vo.rate_hz);
    yaml.Number(1, "start_offset", vo.start_offset_s);
    yaml.Number(1, "dropout_probability", vo.dropout_probability);
    yaml.Number(1, "outlier_probability", vo.outlier_probability);
    yaml.Numbers(1, "outlier_magnitude", {vo.outlier_position_m, vo.outlier_rotation_rad});
    if (vo.unavailable.empty()) {
      yaml.Numbers(1, "unavailable", {});
    } else {
      Eigen::MatrixXd windows(static_cast<Eigen::Index>(vo.unavailable.size()), 2);
      for (size_t k = 0; k < vo.unavailable.size(); ++k) {
        const std::vector<double> w = Clipped(vo.unavailable[k], setup.duration_s);
        windows(static_cast<Eigen::Index>(k), 0) = w[0];
        windows(static_cast<Eigen::Index>(k), 1) = w[1];
      }
      yaml.Matrix(1, "unavailable", windows);
    }
    if (std::isfinite(vo.fade.start_s)) {
      yaml.Key(1, "fade");
      yaml.Number(2, "start", vo.fade.start_s);
      yaml.Number(2, "end", vo.fade.end_s);
      yaml.Number(2, "noise_scale_at_end", vo.fade.noise_scale_at_end);
      yaml.Number(2, "dropout_probability_at_end", vo.fade.dropout_probability_at_end);
    }
    yaml.Integer(1, "delivered", static_cast<int64_t>(stream.Count(VoFrameStatus::kDelivered)));
    yaml.Integer(1, "dropped", static_cast<int64_t>(stream.Count(VoFrameStatus::kDropped)));
    yaml.Integer(1, "unavailable_frames",
                 static_cast<int64_t>(stream.Count(VoFrameStatus::kUnavailable)));
    yaml.Integer(1, "outliers", static_cast<int64_t>(stream.OutlierCount()));
  }
  for (io::CsvWriter& table : tables) table.Commit();
  yaml.Commit();
}

}  // namespace dualspec
