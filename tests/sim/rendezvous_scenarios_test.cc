// The simulated rendezvous scenarios: each writes and reads back through the ASL reader, its VO
// streams are on and off as docs/simulator.md says, the IMU and ground truth agree with the
// trajectory and the configured noise, and runs are deterministic per seed.
#include "estimation/sim/rendezvous_scenarios.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "estimation/io/asl_dataset.h"
#include "estimation/sim/imu_synthesis.h"
#include "test_support.h"

namespace dualspec {
namespace {

// Seconds since the first IMU sample.
double Seconds(const SimulatedRendezvous& sim, int64_t t_ns) {
  return 1e-9 * static_cast<double>(t_ns - sim.setup.trajectory.t0_ns);
}

// Rows of stream `camera` with t in [begin, end).
size_t RowsIn(const SimulatedRendezvous& sim, int camera, double begin, double end) {
  size_t n = 0;
  for (const io::VoMeasurement& m : sim.dataset.vo[camera]) {
    const double t = Seconds(sim, m.t_ns);
    n += (t >= begin && t < end) ? 1 : 0;
  }
  return n;
}

void ExpectSameSe3(const SE3d& a, const SE3d& b, const std::string& what) {
  EXPECT_EQ(a.translation(), b.translation()) << what;
  // q and -q are the same rotation; the writer may store either.
  EXPECT_NEAR(std::abs(a.rotation().dot(b.rotation())), 1.0, 1e-15) << what;
}

TEST(RendezvousScenariosTest, Names) {
  EXPECT_EQ(ScenarioNameList(), "nominal|washout|dark|power_cycling|static");
  for (RendezvousScenario s : AllRendezvousScenarios())
    EXPECT_EQ(ParseScenario(ScenarioName(s)), s);
  EXPECT_FALSE(ParseScenario("Nominal").has_value());
  EXPECT_FALSE(ParseScenario("").has_value());
}

TEST(RendezvousScenariosTest, EachScenarioWritesAndReadsBack) {
  for (RendezvousScenario scenario : AllRendezvousScenarios()) {
    const std::string name = ScenarioName(scenario);
    ScenarioOptions options;
    if (scenario == RendezvousScenario::kStatic) options.duration_s = 120.0;
    const SimulatedRendezvous sim = SimulateRendezvous(scenario, 3, options);
    const io::AslDataset& original = sim.dataset;
    const std::filesystem::path dir = testing::ScratchDir(name);
    io::WriteAslDataset(dir, original);
    WriteSimulationTruth(dir, sim);
    ASSERT_TRUE(std::filesystem::exists(dir / "sim_truth" / "vo0.csv")) << name;
    ASSERT_TRUE(std::filesystem::exists(dir / "sim_truth" / "scenario.yaml")) << name;
    const io::AslDataset read = io::ReadAslDataset(dir);

    const double duration = scenario == RendezvousScenario::kStatic ? 120.0 : 110.0;
    ASSERT_EQ(read.imu.size(), static_cast<size_t>(duration * 200.0) + 1) << name;
    ASSERT_EQ(read.imu.size(), original.imu.size()) << name;
    for (size_t k = 0; k < read.imu.size(); k += 997) {
      EXPECT_EQ(read.imu[k].t_ns, original.imu[k].t_ns);
      EXPECT_EQ(read.imu[k].gyro, original.imu[k].gyro);
      EXPECT_EQ(read.imu[k].accel, original.imu[k].accel);
    }
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      ASSERT_EQ(read.vo[c].size(), original.vo[c].size()) << name << " vo" << c;
      for (size_t i = 0; i < read.vo[c].size(); ++i) {
        EXPECT_EQ(read.vo[c][i].t_ns, original.vo[c][i].t_ns);
        EXPECT_EQ(read.vo[c][i].camera, c);
        ExpectSameSe3(read.vo[c][i].T_T_C, original.vo[c][i].T_T_C, name);
      }
      ASSERT_TRUE(read.sensors.cams[c].has_value()) << name;
      EXPECT_EQ(read.sensors.cams[c]->name, c == 0 ? "visible" : "thermal");
      EXPECT_EQ(read.sensors.cams[c]->vo_sigma_rotation, sim.setup.vo[c].sigma_rotation);
      EXPECT_LT((read.sensors.cams[c]->T_I_C.Matrix() - sim.setup.vo[c].T_I_C.Matrix()).norm(),
                1e-15);
    }
    EXPECT_EQ(read.sensors.imu.gyroscope_noise_density, 1.7e-4);
    EXPECT_EQ(read.sensors.imu.accelerometer_random_walk, 3.0e-4);
    EXPECT_EQ(read.sensors.imu.update_rate_hz, 200.0);
    EXPECT_EQ(read.sensors.gravity_T, Eigen::Vector3d(0.0, 0.0, -9.81));
    ASSERT_TRUE(read.ground_truth.has_value()) << name;
    ASSERT_EQ(read.ground_truth->size(), original.ground_truth->size());
    // Ground truth at every IMU sample (static: 10 Hz).
    const size_t expected_gt = scenario == RendezvousScenario::kStatic
                                   ? static_cast<size_t>(duration * 10.0) + 1
                                   : read.imu.size();
    EXPECT_EQ(read.ground_truth->size(), expected_gt) << name;
    std::printf("%-14s imu %zu, vo0 %zu, vo1 %zu rows, outliers %zu/%zu\n", name.c_str(),
                read.imu.size(), read.vo[0].size(), read.vo[1].size(), sim.vo[0].OutlierCount(),
                sim.vo[1].OutlierCount());
  }
}

TEST(RendezvousScenariosTest, NominalHasBothStreamsThroughout) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 5);
  for (int c = 0; c < 2; ++c) {
    // 1 Hz with 5-8% dropouts: every 10 s holds several rows.
    for (double t = 0.0; t < 110.0; t += 10.0) EXPECT_GE(RowsIn(sim, c, t, t + 10.0), 6u) << t;
    EXPECT_EQ(sim.vo[c].Count(VoFrameStatus::kUnavailable), 0u);
    EXPECT_EQ(sim.vo[c].frames.size(), 110u);
  }
  // Not synchronised: independent offsets within a frame period.
  const double offset0 = sim.setup.vo[0].start_offset_s, offset1 = sim.setup.vo[1].start_offset_s;
  EXPECT_NE(offset0, offset1);
  EXPECT_GE(offset0, 0.0);
  EXPECT_LT(offset0, 1.0);
  EXPECT_LT(offset1, 1.0);
}

TEST(RendezvousScenariosTest, WashoutBlindsVisibleThenFadesThermal) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kWashout, 5);
  EXPECT_EQ(RowsIn(sim, 0, 0.0, 48.0), 0u);
  EXPECT_GE(RowsIn(sim, 0, 48.0, 110.0), 50u);
  EXPECT_GE(RowsIn(sim, 1, 0.0, 48.0), 38u);  // thermal carries the start
  // Thermal contrast fades from 50 s: sigma x4 and 85% dropouts at the end.
  size_t late_frames = 0, late_dropped = 0;
  for (const VoFrameTruth& frame : sim.vo[1].frames) {
    const double t = Seconds(sim, frame.t_ns);
    const double nominal = 0.008 + 0.015 * frame.range_m;
    if (t < 50.0) {
      EXPECT_DOUBLE_EQ(frame.sigma_position, nominal);
    }
    if (t > 100.0) {
      EXPECT_GT(frame.sigma_position, 3.5 * nominal);
      ++late_frames;
      late_dropped += frame.status == VoFrameStatus::kDropped ? 1 : 0;
    }
  }
  EXPECT_GE(late_frames, 9u);
  EXPECT_GT(late_dropped * 2, late_frames);  // mostly lost
  EXPECT_LT(RowsIn(sim, 1, 80.0, 110.0), RowsIn(sim, 1, 0.0, 30.0));
}

TEST(RendezvousScenariosTest, DarkHasNoVisibleAndEndsWithoutVo) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kDark, 5);
  EXPECT_TRUE(sim.dataset.vo[0].empty());
  EXPECT_EQ(sim.vo[0].Count(VoFrameStatus::kUnavailable), sim.vo[0].frames.size());
  // Sparse thermal VO early ("very few updates"), none in the last 60 s.
  const size_t early = RowsIn(sim, 1, 0.0, 50.0);
  EXPECT_GE(early, 10u);
  EXPECT_LE(early, 40u);
  EXPECT_EQ(RowsIn(sim, 1, 50.0, 1e9), 0u);
  ASSERT_FALSE(sim.dataset.vo[1].empty());
  EXPECT_GE(110.0 - Seconds(sim, sim.dataset.vo[1].back().t_ns), 60.0);
}

TEST(RendezvousScenariosTest, PowerCyclingAlternatesCameras) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kPowerCycling, 5);
  EXPECT_EQ(RowsIn(sim, 0, 15.0, 30.0), 0u);
  EXPECT_EQ(RowsIn(sim, 0, 60.0, 75.0), 0u);
  EXPECT_EQ(RowsIn(sim, 1, 35.0, 50.0), 0u);
  EXPECT_EQ(RowsIn(sim, 1, 72.0, 88.0), 0u);
  // While one is down the other delivers, except in the 3 s overlap.
  EXPECT_GE(RowsIn(sim, 1, 15.0, 30.0), 10u);
  EXPECT_GE(RowsIn(sim, 0, 35.0, 50.0), 10u);
  EXPECT_GE(RowsIn(sim, 0, 75.0, 88.0), 9u);
  EXPECT_EQ(RowsIn(sim, 0, 72.0, 75.0) + RowsIn(sim, 1, 72.0, 75.0), 0u);
  EXPECT_GE(RowsIn(sim, 0, 88.0, 110.0) + RowsIn(sim, 1, 88.0, 110.0), 30u);
}

TEST(RendezvousScenariosTest, ImuAndGroundTruthAgreeWithTheTrajectory) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 9);
  const RendezvousTrajectory trajectory(sim.setup.trajectory);
  const io::AslDataset& ds = sim.dataset;
  ASSERT_EQ(ds.ground_truth->size(), ds.imu.size());
  const double dt = 1.0 / 200.0;
  const double sigma_g = 1.7e-4 / std::sqrt(dt), sigma_a = 2.0e-3 / std::sqrt(dt);
  Eigen::Vector3d sum_g = Eigen::Vector3d::Zero(), sum_a = Eigen::Vector3d::Zero();
  Eigen::Vector3d sq_g = Eigen::Vector3d::Zero(), sq_a = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < ds.imu.size(); ++k) {
    const io::GroundTruthState& gt = (*ds.ground_truth)[k];
    ASSERT_EQ(gt.t_ns, ds.imu[k].t_ns);
    const TrajectoryState s = trajectory.EvaluateNs(gt.t_ns);
    EXPECT_EQ(gt.T_T_I.translation(), s.p_T_I);
    EXPECT_EQ(gt.v_T_I, s.v_T_I);
    // measurement = truth + bias + white noise, biases as in the ground truth.
    const Eigen::Vector3d n_g = ds.imu[k].gyro - s.omega_I - gt.b_g;
    const Eigen::Vector3d n_a =
        ds.imu[k].accel - IdealSpecificForce(s, sim.setup.gravity_T) - gt.b_a;
    sum_g += n_g;
    sum_a += n_a;
    sq_g += n_g.cwiseAbs2();
    sq_a += n_a.cwiseAbs2();
  }
  const double n = static_cast<double>(ds.imu.size());
  for (int axis = 0; axis < 3; ++axis) {
    EXPECT_NEAR(sum_g[axis] / n, 0.0, 5.0 * sigma_g / std::sqrt(n));
    EXPECT_NEAR(sum_a[axis] / n, 0.0, 5.0 * sigma_a / std::sqrt(n));
    // Sample variance of n normals: relative sd sqrt(2 / n).
    EXPECT_NEAR(sq_g[axis] / n / (sigma_g * sigma_g), 1.0, 5.0 * std::sqrt(2.0 / n));
    EXPECT_NEAR(sq_a[axis] / n / (sigma_a * sigma_a), 1.0, 5.0 * std::sqrt(2.0 / n));
  }
  // Non-zero turn-on biases that then wander.
  EXPECT_GT(sim.initial_bias.b_g.norm(), 1e-4);
  EXPECT_GT(sim.initial_bias.b_a.norm(), 1e-3);
  EXPECT_EQ(ds.ground_truth->front().b_g, sim.initial_bias.b_g);
  EXPECT_NE(ds.ground_truth->back().b_g, sim.initial_bias.b_g);
  // The ground truth pose of a VO row's instant, through T_I_C, is the row's truth.
  const VoFrameTruth& frame = sim.vo[0].TruthOf(0);
  const TrajectoryState s = trajectory.EvaluateNs(frame.t_ns);
  ExpectSameSe3(SE3d(s.R_T_I, s.p_T_I) * sim.setup.vo[0].T_I_C, frame.T_T_C, "vo0 truth");
}

TEST(RendezvousScenariosTest, GroundTruthFollowsTheGyroAndASwappedQuaternionIsTold) {
  // io::GroundTruthRotationWarning: silent on every scenario (2 seeds), also with a large
  // constant gyro bias; a ground truth with q_w and q_z swapped is told.
  for (RendezvousScenario scenario : AllRendezvousScenarios()) {
    for (uint64_t seed : {1, 2}) {
      const SimulatedRendezvous sim = SimulateRendezvous(scenario, seed);
      EXPECT_EQ(io::GroundTruthRotationWarning(sim.dataset), "")
          << ScenarioName(scenario) << " seed " << seed;
    }
  }
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 1);
  io::AslDataset biased = sim.dataset;
  for (ImuSample& sample : biased.imu) sample.gyro += Eigen::Vector3d(0.05, -0.03, 0.04);
  EXPECT_EQ(io::GroundTruthRotationWarning(biased), "");
  for (io::GroundTruthState& state : *sim.dataset.ground_truth) {
    const Eigen::Quaterniond q = state.T_T_I.rotation();
    state.T_T_I = SE3d(Eigen::Quaterniond(q.z(), q.x(), q.y(), q.w()), state.T_T_I.translation());
  }
  const std::string warning = io::GroundTruthRotationWarning(sim.dataset);
  EXPECT_NE(
      warning.find("the ground truth's attitude does not follow the gyro: over 27 windows of 4 s"),
      std::string::npos)
      << warning;
  EXPECT_NE(warning.find("quaternion order of state_groundtruth_estimate0/data.csv"),
            std::string::npos);
}

TEST(RendezvousScenariosTest, DeterministicPerSeed) {
  const SimulatedRendezvous a = SimulateRendezvous(RendezvousScenario::kWashout, 21);
  const SimulatedRendezvous b = SimulateRendezvous(RendezvousScenario::kWashout, 21);
  const SimulatedRendezvous c = SimulateRendezvous(RendezvousScenario::kWashout, 22);
  ASSERT_EQ(a.dataset.imu.size(), b.dataset.imu.size());
  for (size_t k = 0; k < a.dataset.imu.size(); ++k) {
    ASSERT_EQ(a.dataset.imu[k].gyro, b.dataset.imu[k].gyro);
    ASSERT_EQ(a.dataset.imu[k].accel, b.dataset.imu[k].accel);
  }
  for (int cam = 0; cam < 2; ++cam) {
    ASSERT_EQ(a.dataset.vo[cam].size(), b.dataset.vo[cam].size());
    for (size_t i = 0; i < a.dataset.vo[cam].size(); ++i) {
      EXPECT_EQ(a.dataset.vo[cam][i].t_ns, b.dataset.vo[cam][i].t_ns);
      EXPECT_EQ(a.dataset.vo[cam][i].T_T_C.Matrix(), b.dataset.vo[cam][i].T_T_C.Matrix());
    }
    EXPECT_EQ(a.vo[cam].OutlierFlags(), b.vo[cam].OutlierFlags());
    EXPECT_EQ(a.setup.vo[cam].start_offset_s, b.setup.vo[cam].start_offset_s);
    EXPECT_NE(a.setup.vo[cam].start_offset_s, c.setup.vo[cam].start_offset_s);
  }
  EXPECT_NE(a.initial_bias.b_g, c.initial_bias.b_g);
  EXPECT_NE(a.dataset.imu[100].gyro, c.dataset.imu[100].gyro);
}

TEST(RendezvousScenariosTest, SetupValidation) {
  EXPECT_EQ(MakeScenarioSetup(RendezvousScenario::kNominal).Validate(), "");
  EXPECT_EQ(MakeScenarioSetup(RendezvousScenario::kStatic).duration_s, 3600.0);
  ScenarioOptions options;
  options.duration_s = 1e9;
  EXPECT_NE(MakeScenarioSetup(RendezvousScenario::kNominal, options).Validate().find("duration"),
            std::string::npos);
  options.duration_s = 55.0;  // windows scale with the duration
  const ScenarioSetup half = MakeScenarioSetup(RendezvousScenario::kPowerCycling, options);
  EXPECT_EQ(half.Validate(), "");
  EXPECT_DOUBLE_EQ(half.vo[0].unavailable[0].begin_s, 7.5);
  ScenarioSetup bad = MakeScenarioSetup(RendezvousScenario::kNominal);
  bad.imu_noise.gyroscope_noise_density = -1.0;
  bad.vo[1].camera = 0;
  const std::string why = bad.Validate();
  EXPECT_NE(why.find("imu:"), std::string::npos) << why;
  EXPECT_NE(why.find("vo1.camera"), std::string::npos) << why;
  bad = MakeScenarioSetup(RendezvousScenario::kNominal);
  bad.gravity_T.x() = std::nan("");
  EXPECT_NE(bad.Validate().find("gravity_T"), std::string::npos);
}

}  // namespace
}  // namespace dualspec
