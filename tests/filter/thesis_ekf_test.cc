// The thesis' filter with its Appendix A equations corrected: first-order propagation, corrected
// quaternion kinematics and lever arm, stacked updates (its four cases), no gating, consistency on
// bias-free data, and what it misses on biased data.
#include "estimation/filter/thesis_ekf.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "estimation/filter/ekf_runner.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/models/geometry/so3.h"
#include "filter/ekf_test_util.h"

namespace dualspec::filter {
namespace {

using testing::kSecond;
using testing::MakeSyntheticData;
using testing::SyntheticConfig;
using testing::TestSensors;
using testing::TruthState;

double PositionErrorAfter(double rate_hz, double seconds) {
  io::SensorsConfig sensors = TestSensors();
  sensors.imu.update_rate_hz = rate_hz;
  SyntheticConfig c;
  c.duration_s = seconds;
  c.imu_noise = false;
  c.vo_enabled = {false, false};
  const io::AslDataset ds = MakeSyntheticData(c, sensors).dataset;
  ThesisEkf ekf(sensors.Preintegration(), sensors.cams);
  ekf.Initialize(TruthState(ds.ground_truth->front()), Matrix15d::Identity() * 1e-6);
  double worst = 0.0;
  for (size_t k = 0; k < ds.imu.size(); ++k) {
    EXPECT_TRUE(ekf.Propagate(ds.imu[k]));
    worst = std::max(worst, (ekf.State().p_T_I - (*ds.ground_truth)[k].T_T_I.translation()).norm());
  }
  return worst;
}

TEST(ThesisEkf, EulerPropagationIsFirstOrder) {
  // Forward Euler: global error O(dt), so halving dt halves it (ratio 2; midpoint would give 4).
  const double e100 = PositionErrorAfter(100.0, 10.0);
  const double e200 = PositionErrorAfter(200.0, 10.0);
  const double e400 = PositionErrorAfter(400.0, 10.0);
  std::printf("Euler position error over 10 s: %.4g m (100 Hz), %.4g m (200 Hz), %.4g m (400 Hz)\n",
              e100, e200, e400);
  EXPECT_GT(e100 / e200, 1.6);
  EXPECT_LT(e100 / e200, 2.5);
  EXPECT_GT(e200 / e400, 1.6);
  EXPECT_LT(e200 / e400, 2.5);
}

TEST(ThesisEkf, CorrectedQuaternionKinematicsFollowsConstantRate) {
  // q_k = normalise(q_{k-1} (x) [1, w dt / 2]) turns by 2 atan(|w| dt / 2) per step: for a
  // constant rate the attitude after 2 s is Exp(w t) to O(|w|^3 dt^2 t). The thesis' written
  // q_k = Omega[dt w] q_{k-1} (no identity, no 1/2) would not even stay near q.
  io::SensorsConfig sensors = TestSensors();
  sensors.gravity_T.setZero();
  ThesisEkf ekf(sensors.Preintegration(), sensors.cams);
  NavState x0;
  x0.R_T_I = ExpSO3<double>(Eigen::Vector3d(0.2, 0.1, -0.3));
  ekf.Initialize(x0, Matrix15d::Identity() * 1e-6);
  const Eigen::Vector3d w(0.3, -0.2, 0.5);
  for (int k = 0; k <= 400; ++k) {
    ImuSample s;
    s.t_ns = k * kSecond / 200;
    s.gyro = w;
    ASSERT_TRUE(ekf.Propagate(s));
  }
  const Eigen::Matrix3d expected = x0.R_T_I * ExpSO3<double>(2.0 * w);
  EXPECT_LT(LogSO3<double>(expected.transpose() * ekf.State().R_T_I).norm(), 1e-6);
}

TEST(ThesisEkf, ExactMeasurementsOfBothCamerasLeaveTheStateUnchanged) {
  // The corrected prediction p_T_C = p_T_I + R_T_I p_I_C: with the attitude far from identity and
  // both cameras' lever arms, exact rows give zero residual (the thesis' A[q_T_I q_C_I]^-1 r_C^I
  // would not) and a stacked update (Appendix A case iv) changes nothing but P.
  const io::SensorsConfig sensors = TestSensors();
  ThesisEkf ekf(sensors.Preintegration(), sensors.cams);
  NavState x;
  x.t_ns = 3 * kSecond;
  x.R_T_I = ExpSO3<double>(Eigen::Vector3d(1.1, -0.4, 2.0));
  x.p_T_I = Eigen::Vector3d(-2.0, 0.5, 1.0);
  x.v_T_I = Eigen::Vector3d(0.1, 0.0, -0.1);
  ekf.Initialize(x, Matrix15d::Identity() * 0.01);
  std::vector<io::VoMeasurement> rows(2);
  for (int cam = 0; cam < 2; ++cam) {
    rows[cam].t_ns = x.t_ns;
    rows[cam].camera = cam;
    rows[cam].T_T_C = x.T_T_I() * sensors.cams[cam]->T_I_C;
  }
  const std::vector<VoUpdateResult> r = ekf.Update(rows);
  ASSERT_EQ(r.size(), 2u);
  for (const VoUpdateResult& u : r) {
    EXPECT_EQ(u.status, VoStatus::kAccepted);
    EXPECT_NEAR(u.nis, 0.0, 1e-20);
  }
  EXPECT_LT((ekf.State().p_T_I - x.p_T_I).norm(), 1e-12);
  EXPECT_LT(LogSO3<double>(x.R_T_I.transpose() * ekf.State().R_T_I).norm(), 1e-12);
  // Two cameras: the position variance ends below that of the better camera's row alone.
  const double range = rows[0].T_T_C.translation().norm();
  EXPECT_LT(ekf.P()(kPos, kPos), VoNoiseVariance(*sensors.cams[0], range)[3]);
}

TEST(ThesisEkf, StackedUpdateEqualsSequentialUpdates) {
  // Independent noises: one stacked update of both rows and two sequential ones give the same
  // posterior. Exactly so when the rows match the state (no re-linearisation in between); with
  // millimetre residuals up to the re-linearisation (relative change of H ~1e-3).
  const io::SensorsConfig sensors = TestSensors();
  NavState x;
  x.t_ns = kSecond;
  x.R_T_I = ExpSO3<double>(Eigen::Vector3d(0.3, 0.2, -0.1));
  x.p_T_I = Eigen::Vector3d(-1.5, 0.2, 0.3);
  for (const double offset : {0.0, 1.0}) {
    std::vector<io::VoMeasurement> rows(2);
    for (int cam = 0; cam < 2; ++cam) {
      rows[cam].t_ns = x.t_ns;
      rows[cam].camera = cam;
      rows[cam].T_T_C =
          x.T_T_I() * sensors.cams[cam]->T_I_C *
          SE3d(ExpQuaternion<double>(offset * Eigen::Vector3d(0.002, -0.001, 0.003 * cam)),
               offset * Eigen::Vector3d(0.004, -0.002 * cam, 0.003));
    }
    const Matrix15d P0 = Matrix15d::Identity() * 1e-4;
    ThesisEkf stacked(sensors.Preintegration(), sensors.cams);
    ThesisEkf sequential(sensors.Preintegration(), sensors.cams);
    stacked.Initialize(x, P0);
    sequential.Initialize(x, P0);
    stacked.Update(rows);
    sequential.Update({rows[0]});
    sequential.Update({rows[1]});
    const double tol = offset == 0.0 ? 1e-12 : 1e-3;
    EXPECT_LT((stacked.P() - sequential.P()).norm(), tol * stacked.P().norm()) << offset;
    EXPECT_LT((stacked.State().p_T_I - sequential.State().p_T_I).norm(), 1e-5) << offset;
  }
}

TEST(ThesisEkf, HasNoGateSoAGrossOutlierIsFused) {
  const io::SensorsConfig sensors = TestSensors();
  ThesisEkf ekf(sensors.Preintegration(), sensors.cams);
  NavState x;
  x.p_T_I = Eigen::Vector3d(-2.0, 0.0, 0.0);
  ekf.Initialize(x, Matrix15d::Identity() * 1e-4);
  io::VoMeasurement row;
  row.camera = 0;
  row.T_T_C = x.T_T_I() * sensors.cams[0]->T_I_C;
  row.T_T_C.translation() += Eigen::Vector3d(0.5, 0.0, 0.0);
  const VoUpdateResult r = ekf.Update({row}).front();
  EXPECT_EQ(r.status, VoStatus::kAccepted);
  EXPECT_GT(r.nis, 100.0);
  EXPECT_GT(ekf.State().p_T_I.x() - x.p_T_I.x(), 0.05);
}

// Mean over seeds of the per-run time-averaged 9-dof NEES (20 s to 60 s).
double MeanNees(bool biased, int seeds, const EkfRunOptions& options) {
  double mean = 0.0;
  for (int seed = 1; seed <= seeds; ++seed) {
    SyntheticConfig c;
    c.duration_s = 60.0;
    c.seed = 300 + seed;
    c.bias_random_walk = biased;
    if (biased) {
      c.initial_bias.b_g = Eigen::Vector3d(0.004, -0.003, 0.005);
      c.initial_bias.b_a = Eigen::Vector3d(0.05, -0.04, 0.03);
    }
    const io::AslDataset ds = MakeSyntheticData(c).dataset;
    EkfRunOptions o = options;
    o.covariance_record_interval_s = 5.0;
    const EkfRunResult run = RunEkf(ds, o);
    EXPECT_EQ(run.error_dim, 9);
    const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
    double sum = 0.0;
    int n = 0;
    for (const metrics::NeesSample& s : run.covariances) {
      if (s.state.t_ns < c.t0_ns + 20 * kSecond) continue;
      sum += metrics::Nees(metrics::StateError(s.state, gt.At(s.state.t_ns), 9), s.covariance);
      ++n;
    }
    mean += sum / n / seeds;
  }
  return mean;
}

TEST(ThesisEkf, ConsistentOnBiasFreeDataButNotWithBiases) {
  // The thesis filter models no bias. On bias-free IMU data (white noise only) it is consistent
  // (the Euler error at 200 Hz on this motion is far below the noise); with realistic constant
  // biases its NEES leaves the band.
  EkfRunOptions options;
  options.variant = FilterVariant::kThesis;
  options.init = InitMode::kGroundTruth;
  constexpr int kSeeds = 20;
  const auto band = metrics::MeanChiSquareBand(9, kSeeds);
  const double clean = MeanNees(false, kSeeds, options);
  const double biased = MeanNees(true, kSeeds, options);
  std::printf("thesis NEES (9 dof): %.2f bias-free, %.2f with biases; band [%.2f, %.2f]\n", clean,
              biased, band.first, band.second);
  EXPECT_GT(clean, band.first);
  EXPECT_LT(clean, band.second);
  EXPECT_GT(biased, 3.0 * band.second);
}

TEST(ThesisEkf, RunsThroughTheRunnerWithNineSigmasAndNoGateRejections) {
  SyntheticConfig c;
  c.duration_s = 20.0;
  io::AslDataset ds = MakeSyntheticData(c).dataset;
  ds.vo[0][5].T_T_C.translation() += Eigen::Vector3d(0.5, 0.0, 0.0);
  EkfRunOptions options;
  options.variant = FilterVariant::kThesis;
  const EkfRunResult run = RunEkf(ds, options);
  EXPECT_EQ(run.filter_name, "thesis_ekf");
  ASSERT_FALSE(run.states.empty());
  EXPECT_EQ(run.states.front().sigma.size(), 9);
  EXPECT_EQ(run.counts.streams[0].rejected_gate + run.counts.streams[1].rejected_gate, 0);
  EXPECT_EQ(run.counts.streams[0].accepted + run.counts.streams[0].used_for_init,
            static_cast<int>(ds.vo[0].size()));
}

}  // namespace
}  // namespace dualspec::filter
