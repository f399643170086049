// ATE and NEES of known inputs, ground-truth interpolation, the chi-square band of a mean.
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/models/geometry/angles.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>

#include <cmath>
#include <random>
#include <vector>

#include "estimation/filter/chi_square.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::metrics {
namespace {

constexpr int64_t kMs = 1000000;

// Ground truth at 100 Hz: constant velocity and constant body rate, so interpolation is exact in
// position (linear) and attitude (slerp of a constant-rate rotation).
std::vector<io::GroundTruthState> LinearTruth(int n) {
  std::vector<io::GroundTruthState> gt;
  for (int k = 0; k < n; ++k) {
    const double t = 0.01 * k;
    io::GroundTruthState g;
    g.t_ns = 1000 * kMs + 10 * kMs * k;
    g.T_T_I = SE3d(ExpQuaternion<double>(Eigen::Vector3d(0.1, 0.2, 0.3)) *
                       ExpQuaternion<double>(t * Eigen::Vector3d(0.3, -0.1, 0.5)),
                   Eigen::Vector3d(1.0, 2.0, 3.0) + t * Eigen::Vector3d(0.5, -0.2, 0.1));
    g.v_T_I = Eigen::Vector3d(0.5, -0.2, 0.1);
    g.b_g = Eigen::Vector3d(0.001, 0.0, 0.0) * t;
    gt.push_back(g);
  }
  return gt;
}

TEST(GroundTruthInterpolator, ExactAtSamplesAndLinearInBetween) {
  const std::vector<io::GroundTruthState> truth = LinearTruth(11);
  const GroundTruthInterpolator gt(truth);
  EXPECT_TRUE(gt.Covers(truth.front().t_ns));
  EXPECT_TRUE(gt.Covers(truth.back().t_ns));
  EXPECT_FALSE(gt.Covers(truth.front().t_ns - 1));
  EXPECT_FALSE(gt.Covers(truth.back().t_ns + 1));
  EXPECT_EQ(gt.At(truth[3].t_ns).T_T_I.translation(), truth[3].T_T_I.translation());
  const io::GroundTruthState mid = gt.At(truth[3].t_ns + 2500000);  // a quarter of the way
  const Eigen::Vector3d p_expected =
      0.75 * truth[3].T_T_I.translation() + 0.25 * truth[4].T_T_I.translation();
  EXPECT_LT((mid.T_T_I.translation() - p_expected).norm(), 1e-12);
  // A constant body rate: slerp gives the exact intermediate attitude.
  const Eigen::Quaterniond q_expected =
      ExpQuaternion<double>(Eigen::Vector3d(0.1, 0.2, 0.3)) *
      ExpQuaternion<double>(0.0325 * Eigen::Vector3d(0.3, -0.1, 0.5));
  EXPECT_LT(LogQuaternion<double>(q_expected.conjugate() * mid.T_T_I.rotation()).norm(), 1e-12);
  EXPECT_NEAR(mid.b_g.x(), 0.001 * 0.0325, 1e-15);
}

TEST(Ate, ConstantOffsetsGiveTheirSize) {
  const std::vector<io::GroundTruthState> truth = LinearTruth(101);
  const GroundTruthInterpolator gt(truth);
  // Position off by (0.03, -0.04, 0) = 5 cm, attitude off by 2 degrees about an oblique axis,
  // evaluated half-way between the ground-truth samples; plus poses outside the truth.
  const Eigen::Vector3d axis = Eigen::Vector3d(1, -2, 0.5).normalized();
  std::vector<io::StampedPose> estimate;
  estimate.push_back({truth.front().t_ns - 5 * kMs, SE3d()});
  for (size_t k = 0; k + 1 < truth.size(); ++k) {
    const io::GroundTruthState g = gt.At(truth[k].t_ns + 5 * kMs);
    estimate.push_back(
        {g.t_ns, SE3d(g.T_T_I.rotation() * ExpQuaternion<double>(2.0 * kDegToRad * axis),
                      g.T_T_I.translation() + Eigen::Vector3d(0.03, -0.04, 0.0))});
  }
  estimate.push_back({truth.back().t_ns + 5 * kMs, SE3d()});
  const AteResult ate = ComputeAte(estimate, gt);
  EXPECT_EQ(ate.count, truth.size() - 1);
  EXPECT_EQ(ate.skipped, 2u);
  EXPECT_NEAR(ate.position_rms_m, 0.05, 1e-12);
  EXPECT_NEAR(ate.position_max_m, 0.05, 1e-12);
  EXPECT_NEAR(ate.rotation_rms_deg, 2.0, 1e-9);
  EXPECT_NEAR(ate.final_position_error_m, 0.05, 1e-12);
  EXPECT_EQ(ate.final_t_ns, truth[truth.size() - 2].t_ns + 5 * kMs);
}

TEST(Ate, RmsOfVaryingErrors) {
  const std::vector<io::GroundTruthState> truth = LinearTruth(4);
  const GroundTruthInterpolator gt(truth);
  // Errors of 1, 2, 3, 4 cm along x: RMS = sqrt(30/4) cm; final 4 cm.
  std::vector<io::StampedPose> estimate;
  for (int k = 0; k < 4; ++k)
    estimate.push_back({truth[k].t_ns, SE3d(truth[k].T_T_I.rotation(),
                                            truth[k].T_T_I.translation() +
                                                Eigen::Vector3d(0.01 * (k + 1), 0, 0))});
  const AteResult ate = ComputeAte(estimate, gt);
  EXPECT_NEAR(ate.position_rms_m, 0.01 * std::sqrt(7.5), 1e-12);
  EXPECT_NEAR(ate.final_position_error_m, 0.04, 1e-12);
  EXPECT_NEAR(ate.rotation_rms_deg, 0.0, 1e-9);
}

TEST(Nees, KnownErrorAndCovariance) {
  const std::vector<io::GroundTruthState> truth = LinearTruth(3);
  const GroundTruthInterpolator gt(truth);
  // Estimate = truth minus a known error e (so truth (-) estimate = e), covariance diagonal.
  Eigen::VectorXd e(15);
  e << 0.01, -0.02, 0.005, 0.1, 0.0, -0.2, 0.01, 0.02, 0.03, 1e-3, 0, 0, 0, 2e-2, 0;
  Eigen::VectorXd sigma(15);
  sigma << 0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.01, 0.01, 0.01, 1e-3, 1e-3, 1e-3, 1e-2, 1e-2, 1e-2;
  std::vector<NeesSample> samples;
  for (const io::GroundTruthState& g : truth) {
    NeesSample s;
    s.state.t_ns = g.t_ns;
    s.state.R_T_I = g.T_T_I.R() * ExpSO3<double>(-e.segment<3>(0));
    s.state.p_T_I = g.T_T_I.translation() - e.segment<3>(3);
    s.state.v_T_I = g.v_T_I - e.segment<3>(6);
    s.state.bias.b_g = g.b_g - e.segment<3>(9);
    s.state.bias.b_a = g.b_a - e.segment<3>(12);
    s.covariance = sigma.cwiseAbs2().asDiagonal();
    samples.push_back(s);
  }
  const Eigen::VectorXd back = StateError(samples[1].state, gt.At(samples[1].state.t_ns), 15);
  EXPECT_LT((back - e).norm(), 1e-12);
  const double expected_full = (e.array() / sigma.array()).square().sum();
  const double expected_att = (e.head<3>().array() / sigma.head<3>().array()).square().sum();
  const double expected_pos =
      (e.segment<3>(3).array() / sigma.segment<3>(3).array()).square().sum();
  const NeesResult r = ComputeNees(samples, gt);
  EXPECT_EQ(r.full.dof, 15);
  EXPECT_EQ(r.full.count, 3u);
  EXPECT_NEAR(r.full.mean, expected_full, 1e-9);
  EXPECT_NEAR(r.attitude.mean, expected_att, 1e-9);
  EXPECT_NEAR(r.position.mean, expected_pos, 1e-9);
  // A correlated covariance: NEES = e^T P^-1 e.
  Eigen::Matrix2d P;
  P << 2.0, 0.5, 0.5, 1.0;
  Eigen::Vector2d v(1.0, -1.0);
  EXPECT_NEAR(Nees(v, P), v.dot(P.inverse() * v), 1e-12);
  Eigen::Matrix2d singular;
  singular << 1.0, 1.0, 1.0, 1.0;
  EXPECT_TRUE(std::isnan(Nees(v, singular)));
}

TEST(Nees, GaussianSamplesAverageToTheDimension) {
  // Errors drawn from N(0, P): the mean NEES of 2000 samples is 9 within its 99.9% band.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n(0.0, 1.0);
  const std::vector<io::GroundTruthState> truth = LinearTruth(2000);
  const GroundTruthInterpolator gt(truth);
  Eigen::MatrixXd A = Eigen::MatrixXd::Random(9, 9);
  const Eigen::MatrixXd P = A * A.transpose() * 1e-4 + Eigen::MatrixXd::Identity(9, 9) * 1e-6;
  const Eigen::MatrixXd L = P.llt().matrixL();
  std::vector<NeesSample> samples;
  for (const io::GroundTruthState& g : truth) {
    Eigen::VectorXd z(9);
    for (int k = 0; k < 9; ++k) z[k] = n(rng);
    const Eigen::VectorXd e = L * z;
    NeesSample s;
    s.state.t_ns = g.t_ns;
    s.state.R_T_I = g.T_T_I.R() * ExpSO3<double>(Eigen::Vector3d(-e.segment<3>(0)));
    s.state.p_T_I = g.T_T_I.translation() - e.segment<3>(3);
    s.state.v_T_I = g.v_T_I - e.segment<3>(6);
    s.covariance = P;
    samples.push_back(s);
  }
  const NeesResult r = ComputeNees(samples, gt);
  const auto band = MeanChiSquareBand(9, samples.size(), 0.999);
  EXPECT_GT(r.full.mean, band.first);
  EXPECT_LT(r.full.mean, band.second);
  EXPECT_NEAR(r.full.fraction_in_95, 0.95, 0.02);
}

TEST(MeanChiSquareBand, MatchesTheScaledChiSquare) {
  const auto band = MeanChiSquareBand(3, 25, 0.95);
  EXPECT_NEAR(band.first, filter::ChiSquareQuantile(0.025, 75) / 25, 1e-12);
  EXPECT_NEAR(band.second, filter::ChiSquareQuantile(0.975, 75) / 25, 1e-12);
  EXPECT_LT(band.first, 3.0);
  EXPECT_GT(band.second, 3.0);
}

TEST(MetricsYaml, HasTheDocumentedKeys) {
  EkfMetrics m;
  m.ate.position_rms_m = 0.0123;
  m.nees.full.dof = 15;
  const std::string yaml = FormatMetricsYaml(m);
  for (const char* key :
       {"ate:", "position_rms_m: 0.0123", "rotation_rms_deg:", "final_position_error_m:", "nees:",
        "full:", "dof: 15", "attitude:", "position:", "velocity:", "fraction_in_95:"})
    EXPECT_NE(yaml.find(key), std::string::npos) << key;
  // Floats a YAML 1.1 reader (PyYAML) takes for floats: "1.0e-05", never "1e-05" (a string there).
  m.ate.rotation_rms_deg = 1e-5;
  m.ate.position_max_m = 2.0;
  const std::string small = FormatMetricsYaml(m);
  EXPECT_NE(small.find("rotation_rms_deg: 1.0e-05"), std::string::npos) << small;
  EXPECT_NE(small.find("position_max_m: 2.0\n"), std::string::npos) << small;
}

}  // namespace
}  // namespace dualspec::metrics
