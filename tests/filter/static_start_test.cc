// The static start (docs/ekf.md, "Static start"): the stationarity test, the start-phase
// detector on the simulator's rendezvous (a 6 s rest with arm sway and vibration, then motion),
// the zero-velocity update, and the runner with and without it.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <limits>
#include <random>
#include <vector>

#include "estimation/filter/chi_square.h"
#include "estimation/filter/ekf_runner.h"
#include "estimation/filter/error_state_ekf.h"
#include "estimation/filter/stationarity.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "filter/ekf_test_util.h"

namespace dualspec::filter {
namespace {

constexpr double kG = 9.81;

// Time (since the first IMU sample) of the first ground-truth sample that moves.
double OnsetSeconds(const SimulatedRendezvous& sim) {
  const int64_t t0 = sim.dataset.imu.front().t_ns;
  for (const io::GroundTruthState& g : *sim.dataset.ground_truth)
    if (g.v_T_I.norm() > 0.0) return 1e-9 * static_cast<double>(g.t_ns - t0);
  return 1e300;
}

double Seconds(const SimulatedRendezvous& sim, int64_t t_ns) {
  return 1e-9 * static_cast<double>(t_ns - sim.dataset.imu.front().t_ns);
}

TEST(Stationarity, StatisticIsChiSquareAtRestDespiteArmJitter) {
  // The simulator's rest (0-5.5 s): the IMU does not translate, but sways and vibrates, so the
  // gyro is far above its noise. The rotation-compensated accelerometer statistic still follows
  // chi^2(3 (N - 1)): its mean over windows is the dof within a few percent, and a gyro-variance
  // test would have called every window moving.
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 4);
  const ImuNoiseParams& noise = sim.dataset.sensors.imu;
  StationarityOptions options;
  const int n = 101;
  double mean_stat = 0.0, gyro_var = 0.0;
  int windows = 0, static_windows = 0;
  for (size_t k = 0; Seconds(sim, sim.dataset.imu[k + n].t_ns) < 5.5; k += n) {
    const std::deque<ImuSample> window(sim.dataset.imu.begin() + k,
                                       sim.dataset.imu.begin() + k + n);
    const StationarityTest t = TestStationarity(window, noise, kG, options);
    mean_stat += t.statistic / (3.0 * (n - 1));
    static_windows += t.is_static ? 1 : 0;
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (const ImuSample& s : window) m += s.gyro / n;
    for (const ImuSample& s : window) gyro_var += (s.gyro - m).squaredNorm() / (3.0 * n);
    ++windows;
  }
  mean_stat /= windows;
  gyro_var /= windows;
  const double gyro_sigma = noise.GyroDiscreteSigma(noise.SamplePeriod());
  EXPECT_GT(std::sqrt(gyro_var), 2.5 * gyro_sigma);  // the jitter, not the noise
  // Mean of `windows` chi^2 / dof values: sigma sqrt(2 / (300 windows)) ~ 2.4%; the gyro bias in
  // the compensation adds about 1%.
  EXPECT_NEAR(mean_stat, 1.0, 0.08);
  EXPECT_EQ(static_windows, windows);
}

TEST(Stationarity, MotionAndVerticalAccelerationAreNotStatic) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 5);
  const ImuNoiseParams& noise = sim.dataset.sensors.imu;
  const StationarityOptions options;
  // Windows well inside the first segment's acceleration ramp (6.3-6.8 s).
  size_t k = 0;
  while (Seconds(sim, sim.dataset.imu[k].t_ns) < 6.3) ++k;
  const std::deque<ImuSample> moving(sim.dataset.imu.begin() + k,
                                     sim.dataset.imu.begin() + k + 101);
  EXPECT_FALSE(TestStationarity(moving, noise, kG, options).is_static);

  // A constant vertical acceleration of 1 m/s^2 (an elevator): no variance, but |f| != |g|.
  std::deque<ImuSample> lift(sim.dataset.imu.begin(), sim.dataset.imu.begin() + 101);
  for (ImuSample& s : lift) s.accel *= (kG + 1.0) / kG;
  const StationarityTest t = TestStationarity(lift, noise, kG, options);
  EXPECT_LE(t.statistic, t.threshold);
  EXPECT_GT(t.magnitude_error, t.magnitude_threshold);
  EXPECT_FALSE(t.is_static);
}

TEST(StaticStartDetector, EndsBeforeTheOnsetOnEverySeed) {
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, seed);
    StaticStartDetector d(sim.dataset.sensors.imu, kG, StationarityOptions());
    size_t pushed = 0;
    for (const ImuSample& s : sim.dataset.imu) {
      d.Push(s);
      ++pushed;
      if (d.Ended()) break;
    }
    ASSERT_TRUE(d.Ended()) << seed;
    ASSERT_TRUE(d.HaveStatic()) << seed;
    const double onset = OnsetSeconds(sim);
    const double until = Seconds(sim, d.StaticUntilNs());
    EXPECT_LT(until, onset) << seed;
    EXPECT_GT(until, onset - 0.5) << seed;  // about half a window, plus a hop
    // Detected within a few tenths of a second of the onset.
    EXPECT_LT(Seconds(sim, sim.dataset.imu[pushed - 1].t_ns), onset + 0.3) << seed;
    EXPECT_TRUE(d.IsStatic(sim.dataset.imu.front().t_ns));
    EXPECT_FALSE(d.IsStatic(d.StaticUntilNs() + 1));
  }
}

TEST(StaticStartDetector, NoRestNoStaticPhase) {
  // A stream that starts accelerating (0.2 s into the first segment). (Half a second later,
  // near the acceleration's peak, a 0.5 s window sees an almost constant acceleration, which an
  // accelerometer cannot tell from a tilt: docs/ekf.md, "Static start", limits.)
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 1);
  StaticStartDetector d(sim.dataset.sensors.imu, kG, StationarityOptions());
  for (const ImuSample& s : sim.dataset.imu) {
    if (Seconds(sim, s.t_ns) < 6.2) continue;
    d.Push(s);
    if (d.Ended()) break;
  }
  EXPECT_TRUE(d.Ended());
  EXPECT_FALSE(d.HaveStatic());
  EXPECT_EQ(d.DecidedUntilNs(), std::numeric_limits<int64_t>::max());
}

TEST(StaticStartDetector, HoldsUntilDecidedAndAGapEndsThePhase) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 2);
  StaticStartDetector d(sim.dataset.sensors.imu, kG, StationarityOptions());
  size_t k = 0;
  for (; Seconds(sim, sim.dataset.imu[k].t_ns) < 2.0; ++k) {
    d.Push(sim.dataset.imu[k]);
    // Never decided beyond the newest sample.
    EXPECT_LE(d.DecidedUntilNs(), sim.dataset.imu[k].t_ns);
  }
  ASSERT_TRUE(d.HaveStatic());
  EXPECT_FALSE(d.Ended());
  const int64_t until = d.StaticUntilNs();
  d.Push(sim.dataset.imu[k + 100]);  // a 0.5 s gap
  EXPECT_TRUE(d.Ended());
  EXPECT_EQ(d.StaticUntilNs(), until);
}

TEST(ErrorStateEkf, ZeroVelocityUpdateIsTheJosephFormKalmanUpdate) {
  const io::SensorsConfig sensors = testing::TestSensors();
  ErrorStateEkf ekf(sensors.Preintegration(), sensors.cams);
  NavState x;
  x.t_ns = 1000;
  x.v_T_I = Eigen::Vector3d(0.2, -0.1, 0.05);
  // A prior with correlations between velocity and everything else.
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  Eigen::Matrix<double, 15, 15> A;
  for (int i = 0; i < 15; ++i)
    for (int j = 0; j < 15; ++j) A(i, j) = 0.1 * normal(rng);
  const Matrix15d P0 = A * A.transpose() + 0.01 * Matrix15d::Identity();
  ekf.Initialize(x, P0);
  const double sigma = 0.01;
  double nis = 0.0;
  ASSERT_TRUE(ekf.UpdateZeroVelocity(sigma, &nis));
  // Reference: dense Kalman update with H = [0 0 I 0 0].
  Eigen::Matrix<double, 3, 15> H = Eigen::Matrix<double, 3, 15>::Zero();
  H.block<3, 3>(0, kVel).setIdentity();
  const Eigen::Matrix3d S = H * P0 * H.transpose() + sigma * sigma * Eigen::Matrix3d::Identity();
  const Eigen::Matrix<double, 15, 3> K = P0 * H.transpose() * S.inverse();
  const Eigen::Vector3d r = -x.v_T_I;
  EXPECT_NEAR(nis, r.dot(S.inverse() * r), 1e-9);
  const Vector15d dx = K * r;
  const NavState y = ekf.State();
  EXPECT_LT((y.v_T_I - (x.v_T_I + dx.segment<3>(kVel))).norm(), 1e-12);
  EXPECT_LT((y.p_T_I - dx.segment<3>(kPos)).norm(), 1e-12);
  EXPECT_LT((LogSO3<double>(y.R_T_I) - dx.segment<3>(kTheta)).norm(), 1e-9);
  const Matrix15d IKH = Matrix15d::Identity() - K * H;
  Matrix15d P = IKH * P0 * IKH.transpose() + sigma * sigma * K * K.transpose();
  const Eigen::Matrix3d Jr = RightJacobianSO3<double>(dx.segment<3>(kTheta));
  P.middleRows<3>(kTheta) = (Jr * P.middleRows<3>(kTheta)).eval();
  P.middleCols<3>(kTheta) = (P.middleCols<3>(kTheta) * Jr.transpose()).eval();
  EXPECT_LT((ekf.CurrentCovariance() - P).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(ekf.ZeroVelocityAccepted(), 1);
}

TEST(ErrorStateEkf, ZeroVelocityUpdateIsGated) {
  const io::SensorsConfig sensors = testing::TestSensors();
  ErrorStateEkf ekf(sensors.Preintegration(), sensors.cams);
  NavState x;
  x.v_T_I = Eigen::Vector3d(0.3, 0.0, 0.0);  // moving, and the filter is sure of it
  ekf.Initialize(x, 1e-4 * Matrix15d::Identity());
  double nis = 0.0;
  EXPECT_FALSE(ekf.UpdateZeroVelocity(0.01, &nis));
  EXPECT_GT(nis, ChiSquareQuantile(0.999, 3.0));
  EXPECT_EQ(ekf.State().v_T_I, x.v_T_I);
  EXPECT_EQ(ekf.ZeroVelocityRejected(), 1);
}

EkfRunOptions AutoOptions() {
  EkfRunOptions o;
  o.static_init.mode = StaticInitMode::kAuto;
  return o;
}

struct Errors {
  double rest_position_rms = 0.0;  // [first output, 6 s)
  double all_position_rms = 0.0;
};

Errors RunErrors(const SimulatedRendezvous& sim, const EkfRunOptions& options, EkfRunResult* out) {
  *out = RunEkf(sim.dataset, options);
  const metrics::GroundTruthInterpolator gt(*sim.dataset.ground_truth);
  double rest = 0.0, all = 0.0;
  int n_rest = 0, n_all = 0;
  for (const EkfStateRecord& r : out->states) {
    const double e = (gt.At(r.state.t_ns).T_T_I.translation() - r.state.p_T_I).squaredNorm();
    all += e;
    ++n_all;
    if (Seconds(sim, r.state.t_ns) < 6.0) {
      rest += e;
      ++n_rest;
    }
  }
  return {std::sqrt(rest / n_rest), std::sqrt(all / n_all)};
}

TEST(StaticStart, PinsTheRestAndShortensTheTransient) {
  double rest_auto = 0.0, rest_off = 0.0, all_auto = 0.0, all_off = 0.0;
  const int seeds = 4;
  for (uint64_t seed = 1; seed <= seeds; ++seed) {
    const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, seed);
    EkfRunOptions options = AutoOptions();
    EkfRunResult run;
    const Errors a = RunErrors(sim, options, &run);
    EXPECT_TRUE(run.counts.static_start);
    EXPECT_GT(run.counts.zero_velocity_updates, 0);
    EXPECT_EQ(run.counts.zero_velocity_rejected, 0);
    EXPECT_LT(Seconds(sim, run.counts.static_start_end_ns), OnsetSeconds(sim));
    // The velocity is pinned during the rest: its sigma at the end of it is far below the
    // prior's 1 m/s and what VO rows alone give (a few cm/s).
    for (const EkfStateRecord& r : run.states) {
      if (r.state.t_ns != run.counts.static_start_end_ns) continue;
      EXPECT_LT(r.sigma.segment<3>(kVel).maxCoeff(), 0.005);
      EXPECT_LT(r.state.v_T_I.norm(), 0.01);
    }
    options.static_init.mode = StaticInitMode::kOff;
    EkfRunResult run_off;
    const Errors b = RunErrors(sim, options, &run_off);
    EXPECT_FALSE(run_off.counts.static_start);
    EXPECT_EQ(run_off.counts.zero_velocity_updates, 0);
    rest_auto += a.rest_position_rms / seeds;
    rest_off += b.rest_position_rms / seeds;
    all_auto += a.all_position_rms / seeds;
    all_off += b.all_position_rms / seeds;
  }
  std::printf("position RMS 0-6 s: %.4f m (off %.4f m), whole run %.4f m (off %.4f m)\n", rest_auto,
              rest_off, all_auto, all_off);
  // Measured (seeds 1-4): 0-6 s 0.040 m against 0.119 m, whole run 0.029 m against 0.041 m.
  EXPECT_LT(rest_auto, 0.6 * rest_off);
  EXPECT_LT(all_auto, 0.85 * all_off);
}

// The dataset without its first `seconds`.
void CutStart(double seconds, io::AslDataset* ds) {
  const int64_t cut = ds->imu.front().t_ns + static_cast<int64_t>(std::llround(seconds * 1e9));
  ds->imu.erase(ds->imu.begin(), std::find_if(ds->imu.begin(), ds->imu.end(),
                                              [&](const auto& s) { return s.t_ns >= cut; }));
  for (auto& stream : ds->vo)
    stream.erase(stream.begin(), std::find_if(stream.begin(), stream.end(),
                                              [&](const auto& m) { return m.t_ns >= cut; }));
}

TEST(StaticStart, WithoutARestNothingChanges) {
  // The dataset cut to start accelerating: auto must give exactly what off gives.
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 3);
  io::AslDataset& ds = sim.dataset;
  CutStart(6.2, &ds);
  EkfRunOptions options = AutoOptions();
  const EkfRunResult a = RunEkf(ds, options);
  options.static_init.mode = StaticInitMode::kOff;
  const EkfRunResult b = RunEkf(ds, options);
  EXPECT_FALSE(a.counts.static_start);
  ASSERT_EQ(a.states.size(), b.states.size());
  for (size_t k = 0; k < a.states.size(); k += 97) {
    EXPECT_EQ(a.states[k].state.t_ns, b.states[k].state.t_ns);
    EXPECT_EQ(a.states[k].state.p_T_I, b.states[k].state.p_T_I);
  }
}

TEST(StaticStart, AMissedOnsetIsCaughtByTheVoGateAndTheFilterStartsAgain) {
  // Seed 4 cut at 20.3 s: a 1.7 s rest at a waypoint, then a slow segment (0.45 m/s peak over
  // 6.8 s) whose acceleration builds up too gently for the 0.5 s window: the detector holds
  // rest into the motion. Two VO rows in a row rejected at "rest" end the static start and the
  // filter starts again from the second; the run then converges (measured ATE 0.053 m against
  // 0.032 m with static start off; the other seeds detect this onset, 0.024-0.028 m against
  // 0.032-0.038 m).
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 4);
  CutStart(20.3, &sim.dataset);
  const EkfRunResult run = RunEkf(sim.dataset, AutoOptions());
  EXPECT_TRUE(run.counts.static_start);
  EXPECT_EQ(run.counts.initialisations, 2);
  bool abandoned = false;
  for (const std::string& w : run.warnings)
    abandoned = abandoned || w.find("rejected by the gate at rest") != std::string::npos;
  EXPECT_TRUE(abandoned);
  const metrics::GroundTruthInterpolator gt(*sim.dataset.ground_truth);
  const metrics::EkfMetrics m = EvaluateRun(run, gt);
  EXPECT_LT(m.ate.position_rms_m, 0.07);
  EXPECT_LT(m.ate.final_position_error_m, 0.03);
}

TEST(StaticStart, TiltCheckRefusesAnOutlierAsTheFirstRow) {
  // The first VO row during the rest is turned by 0.2 rad about a horizontal axis (a gross
  // outlier): at rest the accelerometer contradicts its tilt, so it does not initialise the
  // filter; the next row does.
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 6);
  io::AslDataset& ds = sim.dataset;
  int first = ds.vo[0].front().t_ns < ds.vo[1].front().t_ns ? 0 : 1;
  io::VoMeasurement& row = ds.vo[first].front();
  const Eigen::Vector3d axis_T(0.0, 1.0, 0.0);  // horizontal in T
  const Eigen::Matrix3d R = ExpSO3<double>(0.2 * axis_T) * row.T_T_C.R();
  row.T_T_C = SE3d(R, row.T_T_C.translation());
  const EkfRunResult run = RunEkf(ds, AutoOptions());
  ASSERT_GE(run.updates.size(), 2u);
  EXPECT_EQ(run.updates[0].status, VoStatus::kRejectedGate);
  EXPECT_GT(run.updates[0].nis, ChiSquareQuantile(0.999, 2.0));
  EXPECT_EQ(run.updates[1].status, VoStatus::kUsedForInit);
  EXPECT_EQ(run.counts.initialisations, 1);
  EXPECT_EQ(run.counts.zero_velocity_rejected, 0);
  // Without the check the outlier initialises the filter.
  EkfRunOptions off;
  off.static_init.mode = StaticInitMode::kOff;
  EXPECT_EQ(RunEkf(ds, off).updates[0].status, VoStatus::kUsedForInit);
}

TEST(StaticStart, StaysStaticOnAStaticRigAndIsConsistent) {
  ScenarioOptions scenario;
  scenario.duration_s = 30.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kStatic, 2, scenario);
  const EkfRunResult run = RunEkf(sim.dataset, AutoOptions());
  EXPECT_TRUE(run.counts.static_start);
  EXPECT_EQ(run.counts.zero_velocity_rejected, 0);
  // Every propagated sample is at rest from the VO confirmation (1 s after the first row) on;
  // the last ~0.3 s are undecided when the stream ends.
  EXPECT_GT(run.counts.zero_velocity_updates, run.counts.imu_propagated - 400);
  const metrics::GroundTruthInterpolator gt(*sim.dataset.ground_truth);
  const metrics::EkfMetrics m = EvaluateRun(run, gt);
  EXPECT_LT(m.nees.position.mean, 9.0);  // one correlated run: loose
  EXPECT_LT(m.ate.final_position_error_m, 0.02);
}

TEST(StaticStart, OptionsAreValidated) {
  EkfRunOptions options;
  options.static_init.zero_velocity_sigma = 0.0;
  EXPECT_NE(options.Validate().find("zero_velocity_sigma"), std::string::npos);
  options = EkfRunOptions();
  options.static_init.detector.hop_s = 2.0;  // longer than the window
  EXPECT_NE(options.Validate().find("hop_s"), std::string::npos);
  options.static_init.detector.probability = 1.0;
  EXPECT_NE(options.Validate().find("probability"), std::string::npos);
  EXPECT_EQ(EkfRunOptions().static_init.mode, StaticInitMode::kOff);  // opt-in
}

}  // namespace
}  // namespace dualspec::filter
