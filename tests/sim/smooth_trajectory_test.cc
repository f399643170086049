// The analytic trajectory's derivatives against finite differences, and the statistics of the
// synthesized IMU noise and bias random walks against their continuous-time figures.
#include "estimation/sim/smooth_trajectory.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "estimation/models/geometry/so3.h"
#include "estimation/sim/imu_synthesis.h"

namespace dualspec {
namespace {

constexpr int64_t kSecond = 1000000000;

Eigen::Vector3d ObliqueGravity() {
  return ExpSO3(Eigen::Vector3d(0.3, -0.2, 0.1)) * Eigen::Vector3d(0.0, 0.0, -9.81);
}

TEST(SmoothTrajectoryTest, DerivativesMatchFiniteDifferences) {
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  // Central differences: truncation h^2/6 * third derivative (<~10 here) ~ 2e-8, round-off
  // ~1e-16 * 3 / h ~ 3e-12.
  const double h = 1e-4;
  const double tolerance = 1e-6;
  double max_v = 0, max_a = 0, max_w = 0;
  for (double t = 0.0; t <= 20.0; t += 0.37) {
    const TrajectoryState s = trajectory.Evaluate(t);
    const TrajectoryState before = trajectory.Evaluate(t - h);
    const TrajectoryState after = trajectory.Evaluate(t + h);
    const Eigen::Vector3d v_fd = (after.p_T_I - before.p_T_I) / (2 * h);
    const Eigen::Vector3d a_fd = (after.v_T_I - before.v_T_I) / (2 * h);
    const Eigen::Vector3d a_fd2 = (after.p_T_I - 2 * s.p_T_I + before.p_T_I) / (h * h);
    // R(t+h) = R(t-h) Exp(2 h omega(t) + O(h^3)) for the body rate omega_I.
    const Eigen::Vector3d w_fd = LogSO3<double>(before.R_T_I.transpose() * after.R_T_I) / (2 * h);
    EXPECT_LT((v_fd - s.v_T_I).norm(), tolerance) << "t=" << t;
    EXPECT_LT((a_fd - s.a_T_I).norm(), tolerance) << "t=" << t;
    EXPECT_LT((a_fd2 - s.a_T_I).norm(), 1e-4) << "t=" << t;  // round-off 1e-16 * 3 / h^2
    EXPECT_LT((w_fd - s.omega_I).norm(), tolerance) << "t=" << t;
    EXPECT_LT((s.R_T_I - ExpSO3(s.phi)).norm(), 1e-15);
    EXPECT_LT((s.R_T_I.transpose() * s.R_T_I - Eigen::Matrix3d::Identity()).norm(), 1e-14);
    max_v = std::max(max_v, s.v_T_I.norm());
    max_a = std::max(max_a, s.a_T_I.norm());
    max_w = std::max(max_w, s.omega_I.norm());
  }
  std::printf("Brisk(): max |v| %.2f m/s, |a| %.2f m/s^2, |omega| %.2f rad/s\n", max_v, max_a,
              max_w);
  // The body rate differs from d(phi)/dt: the example rotates enough for Jr to matter.
  const TrajectoryState s = trajectory.Evaluate(3.0);
  EXPECT_GT((s.omega_I - s.phi_dot).norm(), 0.05);
  EXPECT_GT(max_w, 0.3);
}

TEST(SmoothTrajectoryTest, EpochTimestampsKeepPrecision) {
  SmoothTrajectoryParams params = SmoothTrajectoryParams::Brisk();
  params.t0_ns = 1700000000LL * kSecond;  // 2023 in Unix nanoseconds
  const SmoothTrajectory trajectory(params);
  const SmoothTrajectory at_zero(SmoothTrajectoryParams::Brisk());
  const TrajectoryState a = trajectory.EvaluateNs(params.t0_ns + 1234567891LL);
  const TrajectoryState b = at_zero.Evaluate(1.234567891);
  EXPECT_EQ(a.t, b.t);
  EXPECT_EQ((a.p_T_I - b.p_T_I).norm(), 0.0);
}

TEST(SmoothTrajectoryTest, Validate) {
  SmoothTrajectoryParams params = SmoothTrajectoryParams::Brisk();
  EXPECT_EQ(params.Validate(), "");
  params.rotation_terms[1].frequency_hz.y() = -1.0;
  EXPECT_NE(params.Validate().find("rotation_terms[1]"), std::string::npos);
  params = SmoothTrajectoryParams::Brisk();
  params.v0.x() = std::nan("");
  EXPECT_NE(params.Validate().find("position"), std::string::npos);
}

TEST(ImuSynthesisTest, IdealSignals) {
  // At rest, the accelerometer reads -R^T g; with gravity zero (free fall) it reads R^T a.
  SmoothTrajectoryParams still;
  still.phi0 = Eigen::Vector3d(0.5, -1.0, 2.0);
  const SmoothTrajectory rest(still);
  const Eigen::Vector3d g = ObliqueGravity();
  const ImuSample s = IdealImuSample(rest, g, 123);
  EXPECT_EQ(s.t_ns, 123);
  EXPECT_LT((s.accel + ExpSO3(still.phi0).transpose() * g).norm(), 1e-14);
  EXPECT_LT(s.gyro.norm(), 1e-15);

  const SmoothTrajectory moving(SmoothTrajectoryParams::Brisk());
  const TrajectoryState x = moving.EvaluateNs(2 * kSecond);
  const ImuSample f = IdealImuSample(moving, Eigen::Vector3d::Zero(), 2 * kSecond);
  EXPECT_LT((x.R_T_I * f.accel - x.a_T_I).norm(), 1e-14);
  EXPECT_LT((f.gyro - x.omega_I).norm(), 1e-15);
}

TEST(ImuSynthesisTest, SampleTimes) {
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  const auto s200 = SynthesizeImu(trajectory, ObliqueGravity(), 7, 7 + kSecond, 200.0, nullptr,
                                  ImuBiasModel(), nullptr);
  ASSERT_EQ(s200.size(), 201u);  // both ends included
  for (size_t k = 0; k < s200.size(); ++k) EXPECT_EQ(s200[k].t_ns, 7 + 5000000LL * int64_t(k));
  // A period that is not a whole number of nanoseconds must not drift.
  const auto s300 = SynthesizeImu(trajectory, ObliqueGravity(), 0, 10 * kSecond, 300.0, nullptr,
                                  ImuBiasModel(), nullptr);
  ASSERT_EQ(s300.size(), 3001u);
  EXPECT_EQ(s300.back().t_ns, 10 * kSecond);
  EXPECT_TRUE(
      SynthesizeImu(trajectory, ObliqueGravity(), 10, 9, 200.0, nullptr, ImuBiasModel(), nullptr)
          .empty());
}

ImuNoiseParams TestNoise() {
  ImuNoiseParams noise;
  noise.update_rate_hz = 200.0;
  noise.gyroscope_noise_density = 1.7e-4;
  noise.gyroscope_random_walk = 2e-5;
  noise.accelerometer_noise_density = 2e-3;
  noise.accelerometer_random_walk = 3e-3;
  return noise;
}

TEST(ImuSynthesisTest, WhiteNoiseStatistics) {
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  const Eigen::Vector3d g = ObliqueGravity();
  const ImuNoiseParams noise = TestNoise();
  ImuBiasModel bias_model;
  bias_model.initial.b_g = Eigen::Vector3d(0.01, -0.02, 0.03);
  bias_model.initial.b_a = Eigen::Vector3d(-0.1, 0.2, 0.05);
  bias_model.random_walk = false;
  std::mt19937_64 rng(1);
  const int64_t t1 = 100 * kSecond;  // 20001 samples
  std::vector<ImuBias> bias;
  const auto noisy = SynthesizeImu(trajectory, g, 0, t1, 200.0, &noise, bias_model, &rng, &bias);
  const auto ideal = SynthesizeImu(trajectory, g, 0, t1, 200.0, nullptr, ImuBiasModel(), nullptr);
  ASSERT_EQ(noisy.size(), ideal.size());
  ASSERT_EQ(bias.size(), ideal.size());
  const int n = static_cast<int>(ideal.size());

  // Residual white noise, 6 channels [gyro; accel].
  std::vector<Eigen::Matrix<double, 6, 1>> r(n);
  for (int k = 0; k < n; ++k) {
    EXPECT_EQ(noisy[k].t_ns, ideal[k].t_ns);
    EXPECT_EQ((bias[k].b_g - bias_model.initial.b_g).norm(), 0.0);
    r[k] << noisy[k].gyro - ideal[k].gyro - bias[k].b_g,
        noisy[k].accel - ideal[k].accel - bias[k].b_a;
  }
  Eigen::Matrix<double, 6, 1> sigma_d;
  sigma_d << Eigen::Vector3d::Constant(noise.gyroscope_noise_density * std::sqrt(200.0)),
      Eigen::Vector3d::Constant(noise.accelerometer_noise_density * std::sqrt(200.0));
  Eigen::Matrix<double, 6, 1> mean = Eigen::Matrix<double, 6, 1>::Zero();
  Eigen::Matrix<double, 6, 6> cov = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> lag1 = Eigen::Matrix<double, 6, 1>::Zero();
  for (int k = 0; k < n; ++k) {
    mean += r[k] / n;
    cov += r[k] * r[k].transpose() / n;
    if (k > 0) lag1 += r[k].cwiseProduct(r[k - 1]) / (n - 1);
  }
  const Eigen::Matrix<double, 6, 1> std_ratio = cov.diagonal().cwiseSqrt().cwiseQuotient(sigma_d);
  std::printf("white noise: sample std / sigma_d = %s\n",
              [&] {
                std::string s;
                for (int c = 0; c < 6; ++c) s += std::to_string(std_ratio[c]) + " ";
                return s;
              }()
                  .c_str());
  // Standard errors for n samples: std 1/sqrt(2n) = 0.5% (relative), mean sigma/sqrt(n),
  // correlation coefficients 1/sqrt(n) = 0.7%. Bounds at ~5 standard errors.
  const double se_corr = 1.0 / std::sqrt(n);
  for (int c = 0; c < 6; ++c) {
    EXPECT_NEAR(std_ratio[c], 1.0, 0.03) << "channel " << c;
    EXPECT_LT(std::abs(mean[c]), 5.0 * sigma_d[c] / std::sqrt(n)) << "channel " << c;
    EXPECT_LT(std::abs(lag1[c]) / cov(c, c), 5.0 * se_corr) << "channel " << c;  // white
    for (int d = 0; d < c; ++d)                                                  // independent axes
      EXPECT_LT(std::abs(cov(c, d)) / std::sqrt(cov(c, c) * cov(d, d)), 5.0 * se_corr);
  }
}

TEST(ImuSynthesisTest, BiasRandomWalkGrowth) {
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  const ImuNoiseParams noise = TestNoise();
  const double dt = 0.005;
  const auto ideal = SynthesizeImu(trajectory, ObliqueGravity(), 0, kSecond, 200.0, nullptr,
                                   ImuBiasModel(), nullptr);
  ImuBiasModel model;
  model.initial.b_a = Eigen::Vector3d(0.1, 0.0, -0.1);
  std::mt19937_64 rng(2);
  // Ensemble variance of b(t) - b(0) must grow as sigma_rw^2 t. With m runs and 3 axes pooled,
  // the relative standard error of a variance is sqrt(2 / (3 m)) = 1.3%; bound at ~5 of them.
  const int runs = 4000;
  const std::vector<int> checkpoints = {25, 50, 100, 200};  // samples: 0.125 ... 1 s
  std::vector<double> var_g(checkpoints.size(), 0.0), var_a(checkpoints.size(), 0.0);
  double increment_var_g = 0.0;
  int increments = 0;
  for (int run = 0; run < runs; ++run) {
    std::vector<ImuBias> bias;
    const auto noisy = CorruptImu(ideal, dt, &noise, model, &rng, &bias);
    ASSERT_EQ(bias.size(), ideal.size());
    EXPECT_EQ((bias[0].b_a - model.initial.b_a).norm(), 0.0);
    for (size_t c = 0; c < checkpoints.size(); ++c) {
      var_g[c] += (bias[checkpoints[c]].b_g - bias[0].b_g).squaredNorm() / (3.0 * runs);
      var_a[c] += (bias[checkpoints[c]].b_a - bias[0].b_a).squaredNorm() / (3.0 * runs);
    }
    if (run < 50) {
      for (size_t k = 1; k < bias.size(); ++k, ++increments)
        increment_var_g += (bias[k].b_g - bias[k - 1].b_g).squaredNorm() / 3.0;
    }
  }
  for (size_t c = 0; c < checkpoints.size(); ++c) {
    const double t = checkpoints[c] * dt;
    const double ratio_g =
        var_g[c] / (noise.gyroscope_random_walk * noise.gyroscope_random_walk * t);
    const double ratio_a =
        var_a[c] / (noise.accelerometer_random_walk * noise.accelerometer_random_walk * t);
    std::printf("bias walk at t=%.3f s: variance / (sigma_rw^2 t) gyro %.3f accel %.3f\n", t,
                ratio_g, ratio_a);
    EXPECT_NEAR(ratio_g, 1.0, 0.07);
    EXPECT_NEAR(ratio_a, 1.0, 0.07);
  }
  // Per-step increments: sigma_rw sqrt(dt); 3 * 50 * 200 increments, std error 0.8%.
  const double inc_ratio =
      std::sqrt(increment_var_g / increments) / (noise.gyroscope_random_walk * std::sqrt(dt));
  std::printf("bias increment std / (sigma_rw sqrt(dt)) = %.4f\n", inc_ratio);
  EXPECT_NEAR(inc_ratio, 1.0, 0.03);

  // Without the random walk the bias stays put.
  model.random_walk = false;
  std::vector<ImuBias> fixed;
  CorruptImu(ideal, dt, &noise, model, &rng, &fixed);
  EXPECT_EQ((fixed.back().b_a - model.initial.b_a).norm(), 0.0);
}

TEST(ImuNoiseParamsTest, Discretisation) {
  const ImuNoiseParams noise = TestNoise();
  EXPECT_EQ(noise.Validate(), "");
  EXPECT_DOUBLE_EQ(noise.SamplePeriod(), 0.005);
  EXPECT_DOUBLE_EQ(noise.GyroDiscreteSigma(0.005), 1.7e-4 * std::sqrt(200.0));
  EXPECT_DOUBLE_EQ(noise.AccelDiscreteSigma(0.01), 2e-3 * 10.0);
  EXPECT_DOUBLE_EQ(noise.GyroBiasIncrementSigma(4.0), 4e-5);
  EXPECT_DOUBLE_EQ(noise.AccelBiasIncrementSigma(0.25), 1.5e-3);
  EXPECT_DOUBLE_EQ(noise.DiscreteNoiseCovariance(0.005)(0, 0), 1.7e-4 * 1.7e-4 * 200.0);
  EXPECT_DOUBLE_EQ(noise.DiscreteNoiseCovariance(0.005)(4, 4), 2e-3 * 2e-3 * 200.0);
  EXPECT_EQ(noise.DiscreteNoiseCovariance(0.005)(0, 4), 0.0);
  EXPECT_DOUBLE_EQ(noise.BiasRandomWalkCovariance(2.0)(5, 5), 9e-6 * 2.0);
  ImuNoiseParams bad = noise;
  bad.gyroscope_random_walk = -1e-5;
  bad.accelerometer_noise_density = std::nan("");
  const std::string why = bad.Validate();
  EXPECT_NE(why.find("gyroscope_random_walk"), std::string::npos) << why;
  EXPECT_NE(why.find("accelerometer_noise_density"), std::string::npos) << why;
  bad = noise;
  bad.update_rate_hz = -200.0;
  EXPECT_NE(bad.Validate().find("update_rate"), std::string::npos);
}

}  // namespace
}  // namespace dualspec
