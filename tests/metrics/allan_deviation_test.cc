// Allan deviation: the estimator's normalisation on a hand-computable series, its white-noise
// and random-walk slopes, and the recovery of known N and K from synthetic static logs (the
// shared IMU synthesis and the simulator's static scenario) within tolerances derived from the
// estimator's statistical uncertainty for the log length.
#include "estimation/metrics/allan_deviation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "estimation/sim/imu_synthesis.h"
#include "estimation/sim/rendezvous_scenarios.h"

namespace dualspec {
namespace {

// Relative 1-sigma uncertainty of an Allan deviation at tau from a log of duration T:
// floor(T / tau) independent clusters, 1 / sqrt(2 (clusters - 1)).
double DeviationUncertainty(double duration_s, double tau_s) {
  return 1.0 / std::sqrt(2.0 * (std::floor(duration_s / tau_s) - 1.0));
}

// N is read at tau = 1 s; K where the random walk holds 90% of the variance, 3 crossover times
// (tau_c = sqrt(3) N / K). Each estimate's relative uncertainty is the deviation's there, and the
// tests allow 5 of those (the estimates combine many correlated points; in 10-seed Monte-Carlo
// runs the spread was 0.2-0.3% for N and 1.3 times this figure for K).
double ToleranceN(double duration_s) { return 5.0 * DeviationUncertainty(duration_s, 1.0); }
double ToleranceK(double duration_s, double N, double K) {
  return 5.0 * DeviationUncertainty(duration_s, 3.0 * std::sqrt(3.0) * N / K);
}

// Static samples (gravity on z) at rate_hz for duration_s, corrupted by the shared synthesis.
std::vector<ImuSample> StaticLog(double rate_hz, double duration_s, const ImuNoiseParams& noise,
                                 uint64_t seed) {
  const size_t n = static_cast<size_t>(rate_hz * duration_s) + 1;
  std::vector<ImuSample> ideal(n);
  for (size_t k = 0; k < n; ++k) {
    ideal[k].t_ns = std::llround(static_cast<double>(k) * 1e9 / rate_hz);
    ideal[k].accel = Eigen::Vector3d(0.0, 0.0, 9.81);
  }
  ImuBiasModel bias;
  bias.initial.b_g = Eigen::Vector3d(1e-3, -2e-3, 5e-4);  // constant offsets do not matter
  bias.initial.b_a = Eigen::Vector3d(0.02, 0.01, -0.03);
  std::mt19937_64 rng(seed);
  return CorruptImu(ideal, 1.0 / rate_hz, &noise, bias, &rng);
}

TEST(AllanDeviationTest, HandComputedSeries) {
  // y = +1, -1, +1, ... (tau0 = 1 s): clusters of one sample differ by 2, so
  // sigma^2(1) = 4 / 2 = 2; clusters of two average to 0, so sigma(2) = 0.
  std::vector<double> y(101);
  for (size_t i = 0; i < y.size(); ++i) y[i] = (i % 2 == 0) ? 1.0 : -1.0;
  const AllanCurve curve = OverlappingAllanDeviation(y, 1.0, 10);
  ASSERT_GE(curve.tau_s.size(), 3u);
  EXPECT_EQ(curve.cluster_size[0], 1);
  EXPECT_EQ(curve.cluster_size[1], 2);
  EXPECT_NEAR(curve.deviation[0], std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(curve.deviation[1], 0.0, 1e-12);
  // A ramp y = i: cluster means step by m, sigma^2 = m^2 / 2, whatever the offset.
  std::vector<double> ramp(200);
  for (size_t i = 0; i < ramp.size(); ++i) ramp[i] = 5.0 + static_cast<double>(i);
  const AllanCurve ramp_curve = OverlappingAllanDeviation(ramp, 0.5, 5);
  for (size_t j = 0; j < ramp_curve.tau_s.size(); ++j) {
    const double m = static_cast<double>(ramp_curve.cluster_size[j]);
    EXPECT_NEAR(ramp_curve.deviation[j], m / std::sqrt(2.0), 1e-9 * m) << "m=" << m;
    EXPECT_DOUBLE_EQ(ramp_curve.tau_s[j], 0.5 * m);
  }
  // Log-spaced (5 per decade: 1, 2, 3, 4, 6, 10, 16, 25, 40, 63), unique, up to (n - 1) / 2.
  EXPECT_EQ(ramp_curve.cluster_size, (std::vector<int64_t>{1, 2, 3, 4, 6, 10, 16, 25, 40, 63}));
  for (size_t j = 1; j < ramp_curve.cluster_size.size(); ++j)
    EXPECT_GT(ramp_curve.cluster_size[j], ramp_curve.cluster_size[j - 1]);
  EXPECT_TRUE(OverlappingAllanDeviation({1.0, 2.0}, 1.0).tau_s.empty());
}

TEST(AllanDeviationTest, WhiteNoiseAndRandomWalkSlopes) {
  // White noise of density N sampled every tau0: sigma(tau) = N / sqrt(tau) at every tau.
  const double tau0 = 0.01, N = 0.3, K = 0.02;
  const size_t n = 400000;
  std::mt19937_64 rng(4);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> white(n), walk(n);
  double b = 0.0;
  for (size_t i = 0; i < n; ++i) {
    white[i] = N / std::sqrt(tau0) * normal(rng);
    b += K * std::sqrt(tau0) * normal(rng);
    walk[i] = b;
  }
  const AllanCurve white_curve = OverlappingAllanDeviation(white, tau0);
  const AllanCurve walk_curve = OverlappingAllanDeviation(walk, tau0);
  const double duration = static_cast<double>(n) * tau0;
  size_t checked = 0;
  for (size_t j = 0; j < white_curve.tau_s.size(); ++j) {
    const double tau = white_curve.tau_s[j];
    if (tau > duration / 10.0) break;
    // Within 4.5 sigma of each point's own uncertainty.
    const double delta = white_curve.relative_uncertainty[j];
    EXPECT_NEAR(delta, DeviationUncertainty(duration, tau), 1e-12);
    EXPECT_NEAR(white_curve.deviation[j] / (N / std::sqrt(tau)), 1.0, 4.5 * delta) << tau;
    // Random walk: sigma^2 = K^2 tau / 3 once the cluster holds many samples.
    if (walk_curve.cluster_size[j] >= 10) {
      EXPECT_NEAR(walk_curve.deviation[j] / (K * std::sqrt(tau / 3.0)), 1.0,
                  4.5 * walk_curve.relative_uncertainty[j])
          << tau;
    }
    ++checked;
  }
  EXPECT_GT(checked, 30u);
  // The fit reads the asymptotes back from each pure curve.
  const AllanNoiseFit white_fit = FitAllanNoise(white_curve);
  EXPECT_NEAR(white_fit.white_noise_density / N, 1.0, ToleranceN(duration));
  EXPECT_LT(white_fit.random_walk, 0.1 * K);
  const AllanNoiseFit walk_fit = FitAllanNoise(walk_curve);
  EXPECT_NEAR(walk_fit.random_walk / K, 1.0, 5.0 * DeviationUncertainty(duration, 10.0));
}

TEST(AllanDeviationTest, RecoversKnownNoiseDensityAndRandomWalk) {
  // A 10-hour static log at 20 Hz (720k samples: an hour at 200 Hz costs the same) with the
  // mid-grade MEMS figures; each of the six axes is an independent trial.
  ImuNoiseParams truth;
  truth.update_rate_hz = 20.0;
  truth.gyroscope_noise_density = 1.7e-4;
  truth.gyroscope_random_walk = 2.0e-5;
  truth.accelerometer_noise_density = 2.0e-3;
  truth.accelerometer_random_walk = 3.0e-4;
  const double duration = 36000.0;
  const std::vector<ImuSample> imu = StaticLog(20.0, duration, truth, 17);
  const ImuAllanAnalysis analysis = AnalyzeImuNoise(imu);
  EXPECT_EQ(analysis.samples, imu.size());
  EXPECT_DOUBLE_EQ(analysis.sample_period_s, 0.05);
  EXPECT_EQ(analysis.irregular_intervals, 0u);
  for (int axis = 0; axis < 6; ++axis) {
    const bool gyro = axis < 3;
    const double N = gyro ? truth.gyroscope_noise_density : truth.accelerometer_noise_density;
    const double K = gyro ? truth.gyroscope_random_walk : truth.accelerometer_random_walk;
    const AllanNoiseFit& fit = analysis.fits[axis];
    std::printf(
        "axis %d: N %.4g (%+.2f%%, tol %.2f%%), K %.4g (%+.2f%%, tol %.2f%%), B %.3g at "
        "%.0f s\n",
        axis, fit.white_noise_density, 100 * (fit.white_noise_density / N - 1),
        100 * ToleranceN(duration), fit.random_walk, 100 * (fit.random_walk / K - 1),
        100 * ToleranceK(duration, N, K), fit.bias_instability, fit.tau_at_minimum_s);
    EXPECT_NEAR(fit.white_noise_density / N, 1.0, ToleranceN(duration)) << "axis " << axis;
    EXPECT_NEAR(fit.random_walk / K, 1.0, ToleranceK(duration, N, K)) << "axis " << axis;
    EXPECT_TRUE(fit.random_walk_resolved) << "axis " << axis;
    EXPECT_NEAR(fit.tau_crossover_s, std::sqrt(3.0) * N / K, 0.25 * std::sqrt(3.0) * N / K);
    // Without flicker noise the flat minimum sits near the crossover, where
    // sigma^2 = 2 N^2 / tau_c at best: B is at least that over 0.664.
    EXPECT_GE(fit.bias_instability,
              0.9 * std::sqrt(2.0 * N * N / (std::sqrt(3.0) * N / K)) / 0.6643);
    EXPECT_GT(fit.tau_at_minimum_s, 0.3 * fit.tau_crossover_s);
    EXPECT_LT(fit.tau_at_minimum_s, 3.0 * fit.tau_crossover_s);
    // The model through the curve: every used point within 5 sigma.
    const AllanCurve& curve = analysis.curves[axis];
    for (size_t j = 0; j < curve.tau_s.size(); ++j) {
      if (curve.cluster_size[j] < 10 || curve.relative_uncertainty[j] > 0.25) continue;
      EXPECT_NEAR(curve.deviation[j] / fit.ModelDeviation(curve.tau_s[j]), 1.0,
                  5.0 * curve.relative_uncertainty[j])
          << "axis " << axis << " tau " << curve.tau_s[j];
    }
  }
  const ImuNoiseParams kalibr = analysis.KalibrFigures();
  EXPECT_DOUBLE_EQ(kalibr.update_rate_hz, 20.0);
  EXPECT_NEAR(kalibr.gyroscope_noise_density / 1.7e-4, 1.0, ToleranceN(duration));
  EXPECT_NEAR(kalibr.accelerometer_random_walk / 3.0e-4, 1.0, ToleranceK(duration, 2.0e-3, 3.0e-4));
}

TEST(AllanDeviationTest, StaticScenarioGivesTheSensorsYamlFigures) {
  // The simulator's static scenario at its real rate (200 Hz), half an hour: the four Kalibr
  // figures come back close to what it writes in sensors.yaml.
  ScenarioOptions options;
  options.duration_s = 1800.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kStatic, 2, options);
  const ImuAllanAnalysis analysis = AnalyzeImuNoise(sim.dataset.imu);
  const ImuNoiseParams& truth = sim.dataset.sensors.imu;
  const ImuNoiseParams kalibr = analysis.KalibrFigures();
  EXPECT_NEAR(kalibr.update_rate_hz, 200.0, 1e-9);
  // Means of three axes: the per-axis tolerances over sqrt(3).
  const double d = options.duration_s;
  const double root3 = std::sqrt(3.0);
  std::printf("gyro N %.4g K %.4g, accel N %.4g K %.4g (truth %.4g %.4g %.4g %.4g)\n",
              kalibr.gyroscope_noise_density, kalibr.gyroscope_random_walk,
              kalibr.accelerometer_noise_density, kalibr.accelerometer_random_walk,
              truth.gyroscope_noise_density, truth.gyroscope_random_walk,
              truth.accelerometer_noise_density, truth.accelerometer_random_walk);
  EXPECT_NEAR(kalibr.gyroscope_noise_density / truth.gyroscope_noise_density, 1.0,
              ToleranceN(d) / root3);
  EXPECT_NEAR(kalibr.accelerometer_noise_density / truth.accelerometer_noise_density, 1.0,
              ToleranceN(d) / root3);
  EXPECT_NEAR(kalibr.gyroscope_random_walk / truth.gyroscope_random_walk, 1.0,
              ToleranceK(d, truth.gyroscope_noise_density, truth.gyroscope_random_walk) / root3);
  EXPECT_NEAR(
      kalibr.accelerometer_random_walk / truth.accelerometer_random_walk, 1.0,
      ToleranceK(d, truth.accelerometer_noise_density, truth.accelerometer_random_walk) / root3);
}

// Adds bias instability B to every axis of a sensor (gyro or accel): flicker noise, synthesised as
// a sum of Gauss-Markov processes with correlation times a decade apart (1 s to 1000 s), each of
// a stationary sigma whose Allan-deviation peak (0.62 sigma at tau = 1.9 T) is the flicker
// floor 0.664 B. The sum gives a flat bottom of about that height from a few seconds on.
void AddBiasInstability(double B, bool gyro, double rate_hz, std::mt19937_64* rng,
                        std::vector<ImuSample>* imu) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const double sigma = 0.6643 * B / 0.62;
  const double dt = 1.0 / rate_hz;
  for (double T : {1.0, 10.0, 100.0, 1000.0}) {
    const double phi = std::exp(-dt / T);
    const double drive = sigma * std::sqrt(1.0 - phi * phi);
    Eigen::Vector3d x(sigma * normal(*rng), sigma * normal(*rng), sigma * normal(*rng));
    for (ImuSample& sample : *imu) {
      (gyro ? sample.gyro : sample.accel) += x;
      x = phi * x + drive * Eigen::Vector3d(normal(*rng), normal(*rng), normal(*rng));
    }
  }
}

struct ImuGrade {
  const char* name;
  double rate_hz;
  ImuNoiseParams noise;
  double gyro_bias_instability;   // rad/s
  double accel_bias_instability;  // m/s^2
};

// Realistic figures: a mid-grade MEMS (the simulator's), a consumer MEMS whose flicker floor
// comes early (20 deg/h, 100 ug), and a tactical-grade IMU (0.15 deg/sqrt(h), 0.5 deg/h; 0.06
// m/s/sqrt(h), 50 ug), each with white noise, random walk and bias instability.
std::vector<ImuGrade> RealisticImus() {
  ImuGrade mems{"mid-grade MEMS", 200.0, {}, 2.4e-5, 4e-4};
  mems.noise.gyroscope_noise_density = 1.7e-4;
  mems.noise.gyroscope_random_walk = 2.0e-5;
  mems.noise.accelerometer_noise_density = 2.0e-3;
  mems.noise.accelerometer_random_walk = 3.0e-4;
  ImuGrade consumer{"consumer MEMS", 100.0, {}, 1e-4, 1e-3};
  consumer.noise.gyroscope_noise_density = 8.7e-5;
  consumer.noise.gyroscope_random_walk = 4e-6;
  consumer.noise.accelerometer_noise_density = 4e-3;
  consumer.noise.accelerometer_random_walk = 1e-4;
  ImuGrade tactical{"tactical", 200.0, {}, 2.4e-6, 4.9e-4};
  tactical.noise.gyroscope_noise_density = 4.4e-5;
  tactical.noise.gyroscope_random_walk = 1e-7;
  tactical.noise.accelerometer_noise_density = 1e-3;
  tactical.noise.accelerometer_random_walk = 1e-5;
  std::vector<ImuGrade> grades = {mems, consumer, tactical};
  for (ImuGrade& g : grades) g.noise.update_rate_hz = g.rate_hz;
  return grades;
}

TEST(AllanDeviationTest, StaticCheckAcceptsStaticLogsOfRealisticImus) {
  // Ten minutes of each grade, three seeds: the check passes, the first fitted decade falls (the
  // slope is negative by many of its sigmas) and N comes back.
  for (const ImuGrade& grade : RealisticImus()) {
    for (uint64_t seed : {1, 2, 3}) {
      std::vector<ImuSample> imu = StaticLog(grade.rate_hz, 600.0, grade.noise, seed);
      std::mt19937_64 rng(100 + seed);
      AddBiasInstability(grade.gyro_bias_instability, true, grade.rate_hz, &rng, &imu);
      AddBiasInstability(grade.accel_bias_instability, false, grade.rate_hz, &rng, &imu);
      ImuAllanAnalysis analysis;
      ASSERT_NO_THROW(analysis = AnalyzeImuNoise(imu)) << grade.name << " seed " << seed;
      for (int axis = 0; axis < 6; ++axis) {
        const AllanStaticCheck& check = analysis.static_checks[axis];
        const double N = axis < 3 ? grade.noise.gyroscope_noise_density
                                  : grade.noise.accelerometer_noise_density;
        if (seed == 1)
          std::printf("%s axis %d: slope %.3f +- %.3f (%.2f to %.2f s), N %+.1f%%\n", grade.name,
                      axis, check.slope, check.slope_sigma, check.tau_short_s, check.tau_long_s,
                      100 * (analysis.fits[axis].white_noise_density / N - 1));
        EXPECT_TRUE(check.tested);
        EXPECT_FALSE(check.Moved());
        EXPECT_LT(check.slope, -kStaticSlopeSigmas * check.slope_sigma)
            << grade.name << " axis " << axis;
        EXPECT_NEAR(analysis.fits[axis].white_noise_density / N, 1.0, 0.1)
            << grade.name << " axis " << axis;
      }
    }
  }
}

TEST(AllanDeviationTest, RefusesAMovingLog) {
  // The simulated rendezvous (110 s): arm sway, vibration and the approach's rotations and
  // accelerations. Each gyro axis's curve rises over the first fitted decade.
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 1, {});
  const std::vector<ImuSample>& imu = sim.dataset.imu;
  std::vector<double> gyro_x(imu.size());
  for (size_t k = 0; k < imu.size(); ++k) gyro_x[k] = imu[k].gyro.x();
  const AllanCurve curve = OverlappingAllanDeviation(gyro_x, 0.005);
  const AllanStaticCheck check = CheckStatic(curve, FitAllanNoise(curve), gyro_x, 0.005);
  EXPECT_TRUE(check.tested);
  EXPECT_DOUBLE_EQ(check.tau_short_s, 0.05);
  EXPECT_DOUBLE_EQ(check.tau_long_s, 0.5);
  EXPECT_GT(check.slope, kStaticSlopeSigmas * check.slope_sigma);
  EXPECT_TRUE(check.Moved());
  try {
    AnalyzeImuNoise(imu);
    ADD_FAILURE() << "a moving log was analysed";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    for (const char* part :
         {"moved", "gyroscope x from", "slope +", "1 s averages spanning", "record a static log"})
      EXPECT_NE(what.find(part), std::string::npos) << part << " in: " << what;
  }
}

TEST(AllanDeviationTest, StaticCheckRefusesAPureRandomWalk) {
  // A pure random walk (no white noise at all): the fit finds N = 0, and the curve rises.
  std::mt19937_64 rng(9);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::vector<double> walk(20000);
  double b = 0.0;
  for (double& y : walk) y = (b += 1e-3 * normal(rng));
  const AllanCurve curve = OverlappingAllanDeviation(walk, 0.01);
  const AllanStaticCheck check = CheckStatic(curve, FitAllanNoise(curve), walk, 0.01);
  EXPECT_TRUE(check.no_white_noise);
  EXPECT_TRUE(check.rising);
}

TEST(AllanDeviationTest, RejectsUnusableLogs) {
  ImuNoiseParams noise;
  noise.gyroscope_noise_density = 1e-4;
  noise.accelerometer_noise_density = 1e-3;
  EXPECT_THROW(AnalyzeImuNoise(StaticLog(200.0, 30.0, noise, 1)), std::invalid_argument);
  EXPECT_THROW(AnalyzeImuNoise({}), std::invalid_argument);
  // 2% of the intervals doubled (dropped samples).
  std::vector<ImuSample> gappy = StaticLog(100.0, 100.0, noise, 1);
  for (size_t k = 0; k < gappy.size(); ++k)
    gappy[k].t_ns += static_cast<int64_t>(k / 50) * 10000000;
  try {
    AnalyzeImuNoise(gappy);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("uniform sampling"), std::string::npos) << e.what();
  }
  // A few gaps are tolerated and counted.
  std::vector<ImuSample> few_gaps = StaticLog(100.0, 100.0, noise, 1);
  for (size_t k = 5000; k < few_gaps.size(); ++k) few_gaps[k].t_ns += 10000000;
  EXPECT_EQ(AnalyzeImuNoise(few_gaps).irregular_intervals, 1u);
}

}  // namespace
}  // namespace dualspec
