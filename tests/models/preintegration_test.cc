// Preintegration against exact IMU signals of an analytic trajectory, its Jacobians against
// finite differences and re-integration, and its covariance against Monte Carlo.
#include "estimation/models/imu/preintegration.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "estimation/models/geometry/so3.h"
#include "estimation/sim/imu_synthesis.h"
#include "estimation/sim/smooth_trajectory.h"

namespace dualspec {
namespace {

using Vector9d = Eigen::Matrix<double, 9, 1>;
using Matrix9d = Eigen::Matrix<double, 9, 9>;

constexpr int64_t kSecond = 1000000000;

// Gravity along an oblique axis of T, so that no sign or frame slip can hide behind symmetry.
Eigen::Vector3d ObliqueGravity() {
  return ExpSO3(Eigen::Vector3d(0.3, -0.2, 0.1)) * Eigen::Vector3d(0.0, 0.0, -9.81);
}

PreintegrationParams MakeParams(const Eigen::Vector3d& gravity_T, double rate_hz = 200.0,
                                double gyro_density = 0.0, double accel_density = 0.0) {
  PreintegrationParams params;
  params.gravity_T = gravity_T;
  params.noise.update_rate_hz = rate_hz;
  params.noise.gyroscope_noise_density = gyro_density;
  params.noise.accelerometer_noise_density = accel_density;
  return params;
}

std::vector<ImuSample> IdealSamples(const SmoothTrajectory& trajectory,
                                    const Eigen::Vector3d& gravity_T, int64_t t0_ns, int64_t t1_ns,
                                    double rate_hz) {
  return SynthesizeImu(trajectory, gravity_T, t0_ns, t1_ns, rate_hz, nullptr, ImuBiasModel(),
                       nullptr);
}

PreintegratedImu IntegrateAll(const PreintegrationParams& params, const ImuBias& bias,
                              const std::vector<ImuSample>& samples) {
  PreintegratedImu pim(params, bias);
  for (const ImuSample& s : samples) EXPECT_TRUE(pim.Add(s));
  return pim;
}

ImuNavState TrueState(const SmoothTrajectory& trajectory, int64_t t_ns) {
  const TrajectoryState s = trajectory.EvaluateNs(t_ns);
  ImuNavState x;
  x.R_T_I = s.R_T_I;
  x.p_T_I = s.p_T_I;
  x.v_T_I = s.v_T_I;
  return x;
}

// [Log(a.R^T b.R), b.v - a.v, b.p - a.p]: the error-state order of the preintegration.
Vector9d DeltaError(const PreintegratedDelta& a, const PreintegratedDelta& b) {
  Vector9d e;
  e << LogSO3<double>(a.delta_R.transpose() * b.delta_R), b.delta_v - a.delta_v,
      b.delta_p - a.delta_p;
  return e;
}

struct EndError {
  double rotation_rad, velocity_mps, position_m;
};

EndError PredictionError(const ImuNavState& predicted, const ImuNavState& truth) {
  return {LogSO3<double>(truth.R_T_I.transpose() * predicted.R_T_I).norm(),
          (predicted.v_T_I - truth.v_T_I).norm(), (predicted.p_T_I - truth.p_T_I).norm()};
}

EndError MidpointEndError(const SmoothTrajectoryParams& motion, double rate_hz,
                          int64_t duration_ns) {
  const SmoothTrajectory trajectory(motion);
  const Eigen::Vector3d g = ObliqueGravity();
  const auto samples = IdealSamples(trajectory, g, 0, duration_ns, rate_hz);
  const PreintegratedImu pim = IntegrateAll(MakeParams(g, rate_hz), ImuBias(), samples);
  EXPECT_EQ(pim.EndTimeNs(), duration_ns);
  return PredictionError(pim.Predict(TrueState(trajectory, 0)),
                         TrueState(trajectory, pim.EndTimeNs()));
}

// ---------------------------------------------------------------------------------------------
// Accuracy on exact signals.

TEST(PreintegrationTest, ExactSignalsReproduceTenSecondsAt200Hz) {
  // The midpoint scheme's error is O(dt^2) with a coefficient set by the angular acceleration
  // (gravity tilted by the trapezoid's rotation error, docs/imu.md): the 1e-4 m requirement holds
  // for motions up to ~0.2 rad/s^2, such as Gentle() (a radian of turn on every axis in 10 s).
  const EndError e = MidpointEndError(SmoothTrajectoryParams::Gentle(), 200.0, 10 * kSecond);
  std::printf("Gentle, 10 s at 200 Hz: rotation %.3e rad, velocity %.3e m/s, position %.3e m\n",
              e.rotation_rad, e.velocity_mps, e.position_m);
  constexpr double kT = 10.0, kPositionBudget = 1e-4;
  EXPECT_LE(e.position_m, kPositionBudget);
  // Velocity and rotation errors that, growing linearly from zero, would by themselves use the
  // whole position budget: p = e_v T / 2, and e_v = g e_R T / 2.
  const double velocity_budget = 2.0 * kPositionBudget / kT;
  EXPECT_LE(e.velocity_mps, velocity_budget);
  EXPECT_LE(e.rotation_rad, 2.0 * velocity_budget / (9.81 * kT));
}

TEST(PreintegrationTest, MidpointIsSecondOrder) {
  // Global error of the midpoint scheme is O(dt^2): doubling the rate divides it by ~4. On the
  // brisk motion (1.7 rad/s^2) the 200 Hz, 10 s error is ~1e-3 m: printed for docs/imu.md.
  for (const auto& motion : {SmoothTrajectoryParams::Brisk(), SmoothTrajectoryParams::Gentle()}) {
    const EndError e100 = MidpointEndError(motion, 100.0, 10 * kSecond);
    const EndError e200 = MidpointEndError(motion, 200.0, 10 * kSecond);
    const EndError e400 = MidpointEndError(motion, 400.0, 10 * kSecond);
    std::printf("position error 100/200/400 Hz: %.3e %.3e %.3e m; rotation %.3e %.3e %.3e rad\n",
                e100.position_m, e200.position_m, e400.position_m, e100.rotation_rad,
                e200.rotation_rad, e400.rotation_rad);
    for (const auto& [coarse, fine] : {std::pair{e100, e200}, std::pair{e200, e400}}) {
      EXPECT_NEAR(coarse.position_m / fine.position_m, 4.0, 0.6);
      EXPECT_NEAR(coarse.velocity_mps / fine.velocity_mps, 4.0, 0.6);
      EXPECT_NEAR(coarse.rotation_rad / fine.rotation_rad, 4.0, 0.6);
    }
  }
}

TEST(PreintegrationTest, EulerOnTheSameSignalsMissesTheBound) {
  // Shows that the 1e-4 m bound above discriminates: first-order (Euler) integration of the
  // same samples, R_{k+1} = R_k Exp(w_k dt), v += R_k f_k dt, p += v dt + R_k f_k dt^2 / 2.
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Gentle());
  const Eigen::Vector3d g = ObliqueGravity();
  const auto samples = IdealSamples(trajectory, g, 0, 10 * kSecond, 200.0);
  PreintegratedDelta d;
  for (size_t k = 0; k + 1 < samples.size(); ++k) {
    const double dt = 1e-9 * static_cast<double>(samples[k + 1].t_ns - samples[k].t_ns);
    const Eigen::Vector3d a = d.delta_R * samples[k].accel;
    d.delta_p += d.delta_v * dt + 0.5 * dt * dt * a;
    d.delta_v += a * dt;
    d.delta_R = d.delta_R * ExpSO3<double>(samples[k].gyro * dt);
  }
  const ImuNavState i = TrueState(trajectory, 0);
  const ImuNavState j = TrueState(trajectory, samples.back().t_ns);
  const double T = 1e-9 * static_cast<double>(samples.back().t_ns);
  const Eigen::Vector3d p_euler = i.p_T_I + i.v_T_I * T + 0.5 * T * T * g + i.R_T_I * d.delta_p;
  std::printf("Gentle, Euler position error: %.3e m\n", (p_euler - j.p_T_I).norm());
  EXPECT_GT((p_euler - j.p_T_I).norm(), 1e-3);
}

TEST(PreintegrationTest, StationaryAndFreeFall) {
  // At rest the accelerometer reads -R^T g; in free fall it reads zero. Both must predict the
  // state exactly (constant signals: midpoint is exact).
  const Eigen::Vector3d g = ObliqueGravity();
  const Eigen::Matrix3d R_T_I = ExpSO3(Eigen::Vector3d(0.4, 1.0, -0.7));
  const Eigen::Vector3d p(1.0, 2.0, 3.0), v0(0.5, -0.25, 0.125);
  for (const bool free_fall : {false, true}) {
    PreintegratedImu pim(MakeParams(g), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero());
    for (int k = 0; k <= 2000; ++k) {
      ImuSample s;
      s.t_ns = k * 5000000LL;
      s.accel = free_fall ? Eigen::Vector3d::Zero() : Eigen::Vector3d(-(R_T_I.transpose() * g));
      ASSERT_TRUE(pim.Add(s));
    }
    EXPECT_DOUBLE_EQ(pim.DeltaT(), 10.0);
    EXPECT_EQ(pim.NumIntervals(), 2000);
    const Eigen::Vector3d v = free_fall ? v0 : Eigen::Vector3d::Zero();
    const ImuNavState j = pim.Predict(R_T_I, p, v);
    const Eigen::Vector3d p_expected = free_fall ? Eigen::Vector3d(p + 10.0 * v + 50.0 * g) : p;
    const Eigen::Vector3d v_expected = free_fall ? Eigen::Vector3d(v + 10.0 * g) : v;
    EXPECT_LT((j.p_T_I - p_expected).norm(), 1e-9) << "free_fall=" << free_fall;
    EXPECT_LT((j.v_T_I - v_expected).norm(), 1e-10) << "free_fall=" << free_fall;
    EXPECT_LT((j.R_T_I - R_T_I).norm(), 1e-12);
  }
}

TEST(PreintegrationTest, RejectsBadInput) {
  PreintegratedImu pim(MakeParams(ObliqueGravity()), Eigen::Vector3d::Zero(),
                       Eigen::Vector3d::Zero());
  ImuSample a, b, c;
  a.t_ns = 100;
  b.t_ns = 200;
  c.t_ns = 300;
  a.accel = b.accel = c.accel = Eigen::Vector3d(0.0, 0.0, 9.81);
  EXPECT_FALSE(pim.Integrate(b, a));  // backwards
  EXPECT_FALSE(pim.Integrate(a, a));  // zero length
  EXPECT_TRUE(pim.Empty());
  ASSERT_TRUE(pim.Integrate(a, b));
  const PreintegratedDelta before = pim.Delta();
  const Matrix9d cov_before = pim.Covariance();
  EXPECT_FALSE(pim.Integrate(a, c));  // overlaps the integrated interval
  ImuSample b2 = b;
  b2.t_ns = 250;
  EXPECT_FALSE(pim.Integrate(b2, c));  // leaves a gap
  EXPECT_FALSE(pim.Add(b));            // repeated timestamp
  ImuSample early = a;
  EXPECT_FALSE(pim.Add(early));  // older timestamp
  ImuSample nan = c;
  nan.gyro.x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(pim.Add(nan));
  EXPECT_FALSE(pim.Integrate(b, nan));
  EXPECT_EQ(pim.NumIntervals(), 1);
  EXPECT_EQ(pim.EndTimeNs(), 200);
  EXPECT_EQ(DeltaError(before, pim.Delta()).norm(), 0.0);
  EXPECT_EQ((cov_before - pim.Covariance()).norm(), 0.0);
  EXPECT_TRUE(pim.Integrate(b, c));
  EXPECT_EQ(pim.StartTimeNs(), 100);
  EXPECT_EQ(pim.EndTimeNs(), 300);
  // Add() and Integrate() build the same result.
  PreintegratedImu streamed(pim.Params(), pim.LinearizationBias());
  for (const ImuSample& s : {a, b, c}) ASSERT_TRUE(streamed.Add(s));
  EXPECT_LT(DeltaError(pim.Delta(), streamed.Delta()).norm(), 1e-15);
}

TEST(PreintegrationParamsTest, Validate) {
  PreintegrationParams params = MakeParams(ObliqueGravity(), 200.0, 1e-3, 1e-2);
  EXPECT_EQ(params.Validate(), "");
  params.gravity_T.z() = std::numeric_limits<double>::infinity();
  EXPECT_NE(params.Validate().find("gravity_T"), std::string::npos);
  params = MakeParams(Eigen::Vector3d::Zero());
  params.noise.accelerometer_noise_density = -1.0;
  EXPECT_NE(params.Validate().find("accelerometer_noise_density"), std::string::npos);
  params.noise.accelerometer_noise_density = 0.0;
  params.noise.update_rate_hz = 0.0;
  EXPECT_NE(params.Validate().find("update_rate"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Jacobians.

TEST(PreintegrationTest, StepJacobiansMatchFiniteDifferences) {
  // A long step with large rates, so that every second- and third-order term of A, B, C matters.
  std::mt19937_64 rng(7);
  std::normal_distribution<double> normal;
  auto random3 = [&](double scale) -> Eigen::Vector3d {
    return Eigen::Vector3d(normal(rng), normal(rng), normal(rng)) * scale;
  };
  for (int trial = 0; trial < 5; ++trial) {
    PreintegratedDelta d0;
    d0.delta_R = ExpSO3(random3(1.0));
    d0.delta_v = random3(1.0);
    d0.delta_p = random3(1.0);
    const Eigen::Vector3d w_a = random3(1.5), w_b = random3(1.5);
    const Eigen::Vector3d f_a = random3(5.0), f_b = random3(5.0);
    const double dt = 0.2;
    MidpointStepJacobians J;
    const PreintegratedDelta d1 = IntegrateMidpointStep(d0, w_a, w_b, f_a, f_b, dt, &J);

    // Input vector: [error of d0 (9), noise of a (6), noise of b (6)].
    auto step = [&](const Eigen::Matrix<double, 21, 1>& x) {
      PreintegratedDelta d = d0;
      d.delta_R = d0.delta_R * ExpSO3<double>(x.segment<3>(0));
      d.delta_v += x.segment<3>(3);
      d.delta_p += x.segment<3>(6);
      return DeltaError(d1,
                        IntegrateMidpointStep(d, w_a + x.segment<3>(9), w_b + x.segment<3>(15),
                                              f_a + x.segment<3>(12), f_b + x.segment<3>(18), dt));
    };
    Eigen::Matrix<double, 9, 21> numeric, analytic;
    analytic << J.A, J.B, J.C;
    const double eps = 1e-6;
    for (int c = 0; c < 21; ++c) {
      Eigen::Matrix<double, 21, 1> x = Eigen::Matrix<double, 21, 1>::Zero();
      x[c] = eps;
      const Vector9d plus = step(x);
      x[c] = -eps;
      numeric.col(c) = (plus - step(x)) / (2 * eps);
    }
    const double err = (numeric - analytic).cwiseAbs().maxCoeff();
    std::printf("step Jacobians: max |numeric - analytic| = %.2e (max entry %.2f)\n", err,
                analytic.cwiseAbs().maxCoeff());
    // Central differences: truncation ~ eps^2 * third derivative, round-off ~ 1e-16 / eps.
    EXPECT_LT(err, 1e-7) << "trial " << trial << "\nnumeric\n"
                         << numeric << "\nanalytic\n"
                         << analytic;
  }
}

struct BiasCase {
  SmoothTrajectory trajectory{SmoothTrajectoryParams::Brisk()};
  Eigen::Vector3d g = ObliqueGravity();
  std::vector<ImuSample> samples = IdealSamples(trajectory, g, 0, 2 * kSecond, 200.0);
  PreintegrationParams params = MakeParams(g);
  ImuBias bias_lin = [] {
    ImuBias b;
    b.b_g = Eigen::Vector3d(0.01, -0.02, 0.015);
    b.b_a = Eigen::Vector3d(-0.05, 0.1, 0.08);
    return b;
  }();
  PreintegratedImu pim = IntegrateAll(params, bias_lin, samples);

  PreintegratedDelta Reintegrated(const Eigen::Matrix<double, 6, 1>& db) const {
    ImuBias b = bias_lin;
    b.b_g += db.head<3>();
    b.b_a += db.tail<3>();
    return IntegrateAll(params, b, samples).Delta();
  }
};

TEST(PreintegrationTest, BiasJacobiansMatchReintegration) {
  const BiasCase c;
  Eigen::Matrix<double, 9, 6> numeric;
  const double eps = 1e-6;
  for (int k = 0; k < 6; ++k) {
    Eigen::Matrix<double, 6, 1> db = Eigen::Matrix<double, 6, 1>::Zero();
    db[k] = eps;
    numeric.col(k) = DeltaError(c.Reintegrated(-db), c.Reintegrated(db)) / (2 * eps);
  }
  const Eigen::Matrix<double, 9, 6>& analytic = c.pim.BiasJacobian();
  const double err = (numeric - analytic).cwiseAbs().maxCoeff();
  std::printf(
      "bias Jacobians vs central differences of re-integration: max error %.2e "
      "(max entry %.2f)\n",
      err, analytic.cwiseAbs().maxCoeff());
  EXPECT_LT(err, 1e-6);
  // The zero blocks: dR/dba.
  EXPECT_EQ((analytic.block<3, 3>(0, 3).norm()), 0.0);
  EXPECT_EQ(((analytic.block<3, 3>(0, 0) - c.pim.dR_dbg()).norm()), 0.0);
  EXPECT_EQ(((analytic.block<3, 3>(3, 0) - c.pim.dv_dbg()).norm()), 0.0);
  EXPECT_EQ(((analytic.block<3, 3>(3, 3) - c.pim.dv_dba()).norm()), 0.0);
  EXPECT_EQ(((analytic.block<3, 3>(6, 0) - c.pim.dp_dbg()).norm()), 0.0);
  EXPECT_EQ(((analytic.block<3, 3>(6, 3) - c.pim.dp_dba()).norm()), 0.0);
}

TEST(PreintegrationTest, BiasCorrectionErrorIsSecondOrder) {
  // Corrected(b + s u) against re-integration at b + s u: the first-order correction leaves an
  // O(s^2) error (halving s quarters it), while not correcting leaves O(s).
  const BiasCase c;
  Eigen::Matrix<double, 6, 1> u;
  u << 0.02, -0.03, 0.025, 0.2, 0.15, -0.1;  // rad/s and m/s^2: typical bias magnitudes
  std::vector<double> corrected_err, uncorrected_err;
  for (const double s : {1.0, 0.5, 0.25, 0.125}) {
    const Eigen::Matrix<double, 6, 1> db = s * u;
    const PreintegratedDelta truth = c.Reintegrated(db);
    const PreintegratedDelta corrected =
        c.pim.Corrected(c.bias_lin.b_g + db.head<3>(), c.bias_lin.b_a + db.tail<3>());
    corrected_err.push_back(DeltaError(truth, corrected).norm());
    uncorrected_err.push_back(DeltaError(truth, c.pim.Delta()).norm());
  }
  for (size_t k = 0; k + 1 < corrected_err.size(); ++k) {
    std::printf("bias step %zu: corrected error %.3e, uncorrected %.3e, ratio to next %.2f\n", k,
                corrected_err[k], uncorrected_err[k], corrected_err[k] / corrected_err[k + 1]);
    EXPECT_NEAR(corrected_err[k] / corrected_err[k + 1], 4.0, 0.4);
    EXPECT_NEAR(uncorrected_err[k] / uncorrected_err[k + 1], 2.0, 0.2);
    EXPECT_LT(corrected_err[k], 0.1 * uncorrected_err[k]);
  }
  // Correction at the linearisation biases is the identity.
  EXPECT_EQ(DeltaError(c.pim.Delta(), c.pim.Corrected(c.bias_lin)).norm(), 0.0);
}

TEST(PreintegrationTest, PredictWithBiasUsesTheCorrection) {
  // Signals carrying a constant bias, preintegrated at zero bias, predicted with the true bias.
  const BiasCase c;
  ImuBias true_bias;
  true_bias.b_g = Eigen::Vector3d(0.002, -0.001, 0.0015);
  true_bias.b_a = Eigen::Vector3d(0.02, -0.01, 0.03);
  ImuBiasModel model;
  model.initial = true_bias;
  const auto biased = CorruptImu(c.samples, 0.005, nullptr, model, nullptr);
  const PreintegratedImu pim = IntegrateAll(c.params, ImuBias(), biased);
  const ImuNavState i = TrueState(c.trajectory, 0);
  const ImuNavState j = TrueState(c.trajectory, pim.EndTimeNs());
  const EndError uncorrected = PredictionError(pim.Predict(i), j);
  const EndError corrected = PredictionError(pim.Predict(i, true_bias), j);
  std::printf("2 s with bias: position error uncorrected %.3e m, corrected %.3e m\n",
              uncorrected.position_m, corrected.position_m);
  // The residual is the second-order term: (|db| / |u| above)^2 * that test's error.
  EXPECT_LT(corrected.position_m, 1e-2 * uncorrected.position_m);
  EXPECT_LT(corrected.rotation_rad, 1e-2 * uncorrected.rotation_rad);
}

// ---------------------------------------------------------------------------------------------
// Covariance against Monte Carlo.

struct MonteCarloResult {
  Matrix9d propagated;  // from the noise-free run
  Matrix9d sample;      // of the errors of the noisy runs
  double mean_nees = 0.0;
  int runs = 0;
};

// Injects independent white noise per sample (sigma_d = sigma_c / sqrt(dt)), as CorruptImu does
// and as a real IMU delivers; each sample's noise is shared by its two adjacent intervals.
MonteCarloResult RunMonteCarlo(const std::vector<ImuSample>& ideal,
                               const PreintegrationParams& params, int runs, uint64_t seed) {
  MonteCarloResult r;
  r.runs = runs;
  const PreintegratedImu reference = IntegrateAll(params, ImuBias(), ideal);
  r.propagated = reference.Covariance();
  std::mt19937_64 rng(seed);
  ImuBiasModel no_bias;
  no_bias.random_walk = false;
  std::vector<Vector9d> errors;
  errors.reserve(runs);
  for (int run = 0; run < runs; ++run) {
    const auto noisy = CorruptImu(ideal, params.noise.SamplePeriod(), &params.noise, no_bias, &rng);
    errors.push_back(DeltaError(reference.Delta(), IntegrateAll(params, ImuBias(), noisy).Delta()));
  }
  Vector9d mean = Vector9d::Zero();
  for (const Vector9d& e : errors) mean += e / runs;
  r.sample.setZero();
  for (const Vector9d& e : errors) r.sample += (e - mean) * (e - mean).transpose() / (runs - 1);
  const Eigen::LLT<Matrix9d> llt(r.propagated);
  EXPECT_EQ(llt.info(), Eigen::Success);
  for (const Vector9d& e : errors) r.mean_nees += e.dot(llt.solve(e)) / runs;
  return r;
}

// Eigenvalues of P^-1/2 S P^-1/2 (1 when S == P), computed on correlation-scaled matrices
// because the blocks of P differ by orders of magnitude.
Eigen::Matrix<double, 9, 1> WhitenedEigenvalues(const Matrix9d& P, const Matrix9d& S) {
  const Vector9d scale = P.diagonal().cwiseSqrt().cwiseInverse();
  const Matrix9d Pn = scale.asDiagonal() * P * scale.asDiagonal();
  const Matrix9d Sn = scale.asDiagonal() * S * scale.asDiagonal();
  const Eigen::LLT<Matrix9d> llt(Pn);
  const Matrix9d L_inv = llt.matrixL().solve(Matrix9d::Identity());
  const Matrix9d W = L_inv * Sn * L_inv.transpose();
  return Eigen::SelfAdjointEigenSolver<Matrix9d>(0.5 * (W + W.transpose())).eigenvalues();
}

void ExpectCovarianceMatches(const MonteCarloResult& r, double diagonal_tolerance) {
  const int n = r.runs;
  std::printf("MC %d runs: sample/propagated variance ratios:", n);
  for (int k = 0; k < 9; ++k) std::printf(" %.3f", r.sample(k, k) / r.propagated(k, k));
  std::printf("\n");
  for (int k = 0; k < 9; ++k)
    EXPECT_NEAR(r.sample(k, k) / r.propagated(k, k), 1.0, diagonal_tolerance) << "entry " << k;
  // Whole matrix 1: mean NEES of a 9-dof Gaussian is 9 with standard error sqrt(18 / n).
  const double nees_sigma = std::sqrt(18.0 / n);
  std::printf("MC mean NEES %.3f (expected 9 +- %.3f)\n", r.mean_nees, nees_sigma);
  EXPECT_NEAR(r.mean_nees, 9.0, 4.0 * nees_sigma);
  // Whole matrix 2: eigenvalues of the whitened sample covariance; for n samples of dimension
  // p they spread over (1 +- sqrt(p/n))^2 (Marchenko-Pastur), so 3 sqrt(p/n) leaves a margin.
  const Eigen::Matrix<double, 9, 1> ev = WhitenedEigenvalues(r.propagated, r.sample);
  const double spread = 3.0 * std::sqrt(9.0 / n);
  std::printf("MC whitened eigenvalues in [%.3f, %.3f] (allowed 1 +- %.3f)\n", ev.minCoeff(),
              ev.maxCoeff(), spread);
  EXPECT_GT(ev.minCoeff(), 1.0 - spread);
  EXPECT_LT(ev.maxCoeff(), 1.0 + spread);
}

TEST(PreintegrationTest, CovarianceMatchesMonteCarloOverOneSecond) {
  // 1 s at 200 Hz on the tumbling trajectory with gravity. Noise large enough that gyro noise
  // dominates the velocity and position spread through gravity (the cross terms are tested),
  // small enough (~0.01 rad) that the first-order propagation holds to well below 1%.
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  const Eigen::Vector3d g = ObliqueGravity();
  const auto ideal = IdealSamples(trajectory, g, 0, kSecond, 200.0);
  const PreintegrationParams params = MakeParams(g, 200.0, 1e-2, 5e-2);
  // 4000 runs: the relative standard error of a sample variance is sqrt(2/4000) = 2.2%, so the
  // 10% bound on the diagonal is 4.5 standard errors.
  const MonteCarloResult r = RunMonteCarlo(ideal, params, 4000, 42);
  ExpectCovarianceMatches(r, 0.10);
  // Sanity: symmetric and the continuous-time rotation figure sigma_g^2 T (to O(1/N)).
  EXPECT_EQ((r.propagated - r.propagated.transpose()).norm(), 0.0);
  EXPECT_NEAR((r.propagated.block<3, 3>(0, 0).trace() / 3.0), 1e-4, 0.02e-4);
}

TEST(PreintegrationTest, CovarianceCountsSharedSampleNoiseOnce) {
  // Over 3 intervals (4 samples) the sharing of each interior sample's noise between two
  // intervals is a large effect: treating the noise of every interval's first sample as fresh
  // gives the interior samples half their variance. 200000 runs: standard error 0.3% of a variance.
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  const Eigen::Vector3d g = ObliqueGravity();
  const auto ideal = IdealSamples(trajectory, g, kSecond, kSecond + 3 * 5000000LL, 200.0);
  ASSERT_EQ(ideal.size(), 4u);
  const PreintegrationParams params = MakeParams(g, 200.0, 1e-2, 5e-2);
  const MonteCarloResult r = RunMonteCarlo(ideal, params, 200000, 43);
  ExpectCovarianceMatches(r, 0.02);

  // The same samples fed as independent intervals (an `a` that is not the previous `b` counts as
  // a fresh sample): clearly inconsistent with the Monte Carlo, so the test above discriminates.
  PreintegratedImu fresh(params, ImuBias());
  for (size_t k = 0; k + 1 < ideal.size(); ++k) {
    ImuSample a = ideal[k];
    a.gyro.x() = std::nextafter(a.gyro.x(), 1e9);  // differs from the previous b by one ulp
    ASSERT_TRUE(fresh.Integrate(a, ideal[k + 1]));
  }
  const double ratio = fresh.Covariance()(0, 0) / r.sample(0, 0);
  std::printf("rotation variance, fresh-noise model / MC: %.3f\n", ratio);
  EXPECT_LT(ratio, 0.8);
}

}  // namespace
}  // namespace dualspec
