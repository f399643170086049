// Smoother residuals: Jacobians against finite differences (ceres::GradientChecker, through the
// manifolds), zero at the truth, bias correction, time offset, and whitening (Monte Carlo of the
// residual covariance against I).
#include "estimation/smoother/residuals.h"

#include <ceres/manifold.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include "estimation/sim/imu_synthesis.h"
#include "estimation/sim/smooth_trajectory.h"

namespace dualspec::smoother {
namespace {

constexpr int64_t kSecond = 1000000000;
constexpr int64_t kT0 = 1700000000LL * kSecond;

Eigen::Vector3d Gravity() { return Eigen::Vector3d(0.0, 0.0, -9.81); }

ImuNoiseParams Noise() {
  ImuNoiseParams n;
  n.update_rate_hz = 200.0;
  n.gyroscope_noise_density = 1.7e-4;
  n.gyroscope_random_walk = 2e-5;
  n.accelerometer_noise_density = 2e-3;
  n.accelerometer_random_walk = 3e-4;
  return n;
}

PreintegrationParams Params() {
  PreintegrationParams p;
  p.noise = Noise();
  p.gravity_T = Gravity();
  return p;
}

SmoothTrajectory Motion() {
  SmoothTrajectoryParams p = SmoothTrajectoryParams::Brisk();
  p.t0_ns = kT0;
  return SmoothTrajectory(p);
}

struct StateBlocks {
  std::array<double, kPoseBlockSize> pose;
  std::array<double, kSpeedBiasSize> speed_bias;
};

StateBlocks TrueBlocks(const Trajectory& trajectory, int64_t t_ns, const ImuBias& bias) {
  const TrajectoryState s = trajectory.EvaluateNs(t_ns);
  StateBlocks b;
  PoseToBlock(SE3d(s.R_T_I, s.p_T_I), b.pose.data());
  for (int k = 0; k < 3; ++k) {
    b.speed_bias[k] = s.v_T_I[k];
    b.speed_bias[3 + k] = bias.b_g[k];
    b.speed_bias[6 + k] = bias.b_a[k];
  }
  return b;
}

// Evaluates a cost function at the given blocks.
template <int N>
Eigen::Matrix<double, N, 1> Evaluate(const ceres::CostFunction& cost,
                                     const std::vector<const double*>& blocks) {
  Eigen::Matrix<double, N, 1> r;
  EXPECT_TRUE(cost.Evaluate(blocks.data(), r.data(), nullptr));
  return r;
}

// Jacobians in the tangent spaces (the cost function's ambient Jacobian times the manifold's
// PlusJacobian, as the solver uses them) against central differences of the residual through
// Plus(x, +-h e_k). The tolerance is relative to the largest entry of each block.
void ExpectJacobiansMatchFiniteDifferences(const ceres::CostFunction& cost,
                                           const std::vector<const ceres::Manifold*>& manifolds,
                                           const std::vector<const double*>& blocks,
                                           double tolerance) {
  const int num_residuals = cost.num_residuals();
  const std::vector<int32_t>& sizes = cost.parameter_block_sizes();
  ASSERT_EQ(sizes.size(), blocks.size());
  std::vector<std::vector<double>> jac_storage(blocks.size());
  std::vector<double*> jac_ptrs(blocks.size());
  for (size_t b = 0; b < blocks.size(); ++b) {
    jac_storage[b].resize(num_residuals * sizes[b]);
    jac_ptrs[b] = jac_storage[b].data();
  }
  Eigen::VectorXd r0(num_residuals);
  ASSERT_TRUE(cost.Evaluate(blocks.data(), r0.data(), jac_ptrs.data()));
  for (size_t b = 0; b < blocks.size(); ++b) {
    const int ambient = sizes[b];
    const int tangent = manifolds[b] ? manifolds[b]->TangentSize() : ambient;
    const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
        J_ambient(jac_storage[b].data(), num_residuals, ambient);
    Eigen::MatrixXd plus_jacobian = Eigen::MatrixXd::Identity(ambient, tangent);
    if (manifolds[b]) {
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> pj(ambient, tangent);
      ASSERT_TRUE(manifolds[b]->PlusJacobian(blocks[b], pj.data()));
      plus_jacobian = pj;
    }
    const Eigen::MatrixXd J = J_ambient * plus_jacobian;
    Eigen::MatrixXd J_numeric(num_residuals, tangent);
    const double h = 1e-6;
    for (int k = 0; k < tangent; ++k) {
      Eigen::VectorXd r_side[2];
      for (int side = 0; side < 2; ++side) {
        Eigen::VectorXd delta = Eigen::VectorXd::Zero(tangent);
        delta[k] = side == 0 ? h : -h;
        std::vector<double> x(ambient);
        if (manifolds[b]) {
          ASSERT_TRUE(manifolds[b]->Plus(blocks[b], delta.data(), x.data()));
        } else {
          for (int a = 0; a < ambient; ++a) x[a] = blocks[b][a] + delta[a];
        }
        std::vector<const double*> perturbed = blocks;
        perturbed[b] = x.data();
        r_side[side].resize(num_residuals);
        ASSERT_TRUE(cost.Evaluate(perturbed.data(), r_side[side].data(), nullptr));
      }
      J_numeric.col(k) = (r_side[0] - r_side[1]) / (2.0 * h);
    }
    const double scale = std::max(1.0, J_numeric.cwiseAbs().maxCoeff());
    EXPECT_LT((J - J_numeric).cwiseAbs().maxCoeff() / scale, tolerance)
        << "block " << b << "\nanalytic/autodiff:\n"
        << J << "\nnumeric:\n"
        << J_numeric;
  }
}

class ImuResidualTest : public ::testing::Test {
 protected:
  ImuResidualTest() : trajectory_(Motion()) {}
  // Exact (noise-free) samples over [t0, t1] with a constant bias added.
  std::vector<ImuSample> Samples(int64_t t0, int64_t t1, const ImuBias& bias) const {
    ImuBiasModel model;
    model.initial = bias;
    model.random_walk = false;
    return SynthesizeImu(trajectory_, Gravity(), t0, t1, 200.0, nullptr, model, nullptr);
  }
  SmoothTrajectory trajectory_;
};

ImuBias SomeBias() {
  ImuBias b;
  b.b_g = Eigen::Vector3d(2e-3, -1e-3, 1.5e-3);
  b.b_a = Eigen::Vector3d(0.03, -0.02, 0.04);
  return b;
}

TEST_F(ImuResidualTest, ZeroAtTheTruthAndJacobiansMatchFiniteDifferences) {
  const int64_t t0 = kT0 + 2 * kSecond;
  const int64_t t1 = t0 + kSecond / 2;
  const ImuBias bias = SomeBias();
  PreintegratedImu pim(Params(), bias);
  for (const ImuSample& s : Samples(t0, t1, bias)) ASSERT_TRUE(pim.Add(s));
  std::unique_ptr<ceres::CostFunction> cost(ImuPreintegrationResidual::Create(pim));
  StateBlocks i = TrueBlocks(trajectory_, t0, bias);
  StateBlocks j = TrueBlocks(trajectory_, t1, bias);
  const std::vector<const double*> blocks = {i.pose.data(), i.speed_bias.data(), j.pose.data(),
                                             j.speed_bias.data()};
  // Midpoint integration error over 0.5 s of Brisk() motion is ~1e-5 m against a whitened sigma
  // of ~1e-4 m: well below 0.1 whitened units.
  const Vector9d r = Evaluate<9>(*cost, blocks);
  EXPECT_LT(r.cwiseAbs().maxCoeff(), 0.1) << r.transpose();

  // Away from the truth (residuals of order one), the Jacobians still match.
  PoseManifold pose_manifold;
  const std::vector<const ceres::Manifold*> manifolds = {&pose_manifold, nullptr, &pose_manifold,
                                                         nullptr};
  j.pose[4] += 0.01;
  j.speed_bias[0] -= 0.02;
  i.speed_bias[3] += 1e-3;
  i.speed_bias[8] -= 0.02;
  ExpectJacobiansMatchFiniteDifferences(*cost, manifolds, blocks, 1e-6);
}

TEST_F(ImuResidualTest, BiasCorrectionIsFirstOrder) {
  // Linearised at a bias off by db, evaluated with the true bias in the state: the first-order
  // correction leaves an error quadratic in db, so halving db divides it by about four.
  const int64_t t0 = kT0 + 3 * kSecond;
  const int64_t t1 = t0 + kSecond;
  const ImuBias truth = SomeBias();
  const std::vector<ImuSample> samples = Samples(t0, t1, truth);
  const StateBlocks i = TrueBlocks(trajectory_, t0, truth);
  const StateBlocks j = TrueBlocks(trajectory_, t1, truth);
  const std::vector<const double*> blocks = {i.pose.data(), i.speed_bias.data(), j.pose.data(),
                                             j.speed_bias.data()};
  ImuBias lin_exact = truth;
  PreintegratedImu exact(Params(), lin_exact);
  for (const ImuSample& s : samples) ASSERT_TRUE(exact.Add(s));
  std::unique_ptr<ceres::CostFunction> exact_cost(ImuPreintegrationResidual::Create(exact));
  const Vector9d r_exact = Evaluate<9>(*exact_cost, blocks);
  std::array<double, 2> errors;
  for (int h = 0; h < 2; ++h) {
    const double scale = h == 0 ? 1.0 : 0.5;
    ImuBias lin = truth;
    lin.b_g += scale * Eigen::Vector3d(0.02, -0.015, 0.01);
    lin.b_a += scale * Eigen::Vector3d(0.3, 0.2, -0.25);
    PreintegratedImu pim(Params(), lin);
    for (const ImuSample& s : samples) ASSERT_TRUE(pim.Add(s));
    std::unique_ptr<ceres::CostFunction> cost(ImuPreintegrationResidual::Create(pim));
    errors[h] = (Evaluate<9>(*cost, blocks) - r_exact).norm();
  }
  EXPECT_GT(errors[0] / errors[1], 3.5);
  EXPECT_LT(errors[0] / errors[1], 4.5);
}

TEST_F(ImuResidualTest, WhitenedResidualHasUnitCovariance) {
  // Monte Carlo over the measurement noise (biases known): the whitened residual at the true
  // states has covariance I. 1000 runs: a variance's standard error is sqrt(2/1000) = 4.5%.
  const int64_t t0 = kT0 + kSecond;
  const int64_t t1 = t0 + kSecond / 2;
  const ImuBias bias = SomeBias();
  ImuBiasModel model;
  model.initial = bias;
  model.random_walk = false;
  const ImuNoiseParams noise = Noise();
  const std::vector<ImuSample> ideal =
      SynthesizeImu(trajectory_, Gravity(), t0, t1, 200.0, nullptr, ImuBiasModel(), nullptr);
  const StateBlocks i = TrueBlocks(trajectory_, t0, bias);
  const StateBlocks j = TrueBlocks(trajectory_, t1, bias);
  const std::vector<const double*> blocks = {i.pose.data(), i.speed_bias.data(), j.pose.data(),
                                             j.speed_bias.data()};
  std::mt19937_64 rng(7);
  constexpr int kRuns = 1000;
  Matrix9d second_moment = Matrix9d::Zero();
  for (int run = 0; run < kRuns; ++run) {
    PreintegratedImu pim(Params(), bias);
    for (const ImuSample& s : CorruptImu(ideal, 1.0 / 200.0, &noise, model, &rng))
      ASSERT_TRUE(pim.Add(s));
    std::unique_ptr<ceres::CostFunction> cost(ImuPreintegrationResidual::Create(pim));
    const Vector9d r = Evaluate<9>(*cost, blocks);
    second_moment += r * r.transpose() / kRuns;
  }
  const Eigen::SelfAdjointEigenSolver<Matrix9d> eig(second_moment);
  // Eigenvalues of a 9x9 sample covariance of 1000 draws spread by about +-2 sqrt(9/1000).
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.75) << eig.eigenvalues().transpose();
  EXPECT_LT(eig.eigenvalues().maxCoeff(), 1.25) << eig.eigenvalues().transpose();
  EXPECT_NEAR(second_moment.trace() / 9.0, 1.0, 0.06);
}

TEST(BiasWalkResidual, WhitenedAndJacobiansMatch) {
  const ImuNoiseParams noise = Noise();
  const double dt = 0.7;
  std::unique_ptr<ceres::CostFunction> cost(ImuBiasWalkResidual::Create(noise, dt));
  std::mt19937_64 rng(3);
  std::normal_distribution<double> n01;
  constexpr int kRuns = 4000;
  Eigen::Matrix<double, 6, 6> second_moment = Eigen::Matrix<double, 6, 6>::Zero();
  std::array<double, 9> a{}, b{};
  for (int run = 0; run < kRuns; ++run) {
    for (int k = 0; k < 9; ++k) a[k] = b[k] = n01(rng);
    for (int k = 0; k < 3; ++k) {
      b[3 + k] = a[3 + k] + noise.GyroBiasIncrementSigma(dt) * n01(rng);
      b[6 + k] = a[6 + k] + noise.AccelBiasIncrementSigma(dt) * n01(rng);
    }
    const Vector6d r = Evaluate<6>(*cost, {a.data(), b.data()});
    second_moment += r * r.transpose() / kRuns;
  }
  EXPECT_LT((second_moment - Matrix6d::Identity()).cwiseAbs().maxCoeff(), 0.1);
  ExpectJacobiansMatchFiniteDifferences(*cost, {nullptr, nullptr}, {a.data(), b.data()}, 1e-7);
}

class VoResidualTest : public ::testing::Test {
 protected:
  VoResidualTest() : trajectory_(Motion()) { PoseToBlock(T_I_C_, extrinsic_.data()); }
  // A row stamped t_row_cam (camera clock), attached to the node at t_node.
  VoPoseResidual::Measurement Row(int64_t t_node, int64_t t_row_cam, const SE3d& T_T_C) const {
    const ImuSample imu = IdealImuSample(trajectory_, Gravity(), t_node);
    VoPoseResidual::Measurement m;
    m.T_T_C = T_T_C;
    m.row_minus_node_s = 1e-9 * static_cast<double>(t_row_cam - t_node);
    m.gyro = imu.gyro + bias_.b_g;
    m.accel = imu.accel + bias_.b_a;
    m.gravity_T = Gravity();
    m.sigma_rotation = 0.004;
    m.sigma_position = 0.02;
    return m;
  }
  SE3d TrueCameraPose(int64_t t_ns) const {
    const TrajectoryState s = trajectory_.EvaluateNs(t_ns);
    return SE3d(s.R_T_I, s.p_T_I) * T_I_C_;
  }
  SmoothTrajectory trajectory_;
  ImuBias bias_ = SomeBias();
  SE3d T_I_C_ =
      SE3d(ExpSO3<double>(Eigen::Vector3d(1.2, -1.2, 1.2)), Eigen::Vector3d(0.05, 0.03, 0));
  std::array<double, 7> extrinsic_;
};

TEST_F(VoResidualTest, ZeroAtTheTruthWithTimeOffsetAndJacobiansMatch) {
  // A row stamped t_cam on the camera clock was taken at IMU time t_cam + td; its node sits
  // 3 ms away. With the right td the residual is zero to second order in the offset.
  const double td = -0.04;
  const int64_t t_node = kT0 + 4 * kSecond;
  const int64_t t_cam = t_node + 3000000;
  const int64_t t_imu = t_cam + static_cast<int64_t>(td * 1e9);
  std::unique_ptr<ceres::CostFunction> cost(
      VoPoseResidual::Create(Row(t_node, t_cam, TrueCameraPose(t_imu))));
  StateBlocks x = TrueBlocks(trajectory_, t_node, bias_);
  double offset = td;
  const std::vector<const double*> blocks = {x.pose.data(), x.speed_bias.data(), extrinsic_.data(),
                                             &offset};
  // Brisk(): angular acceleration ~1.7 rad/s^2 over 37 ms gives ~1e-3 rad against 0.004 rad.
  EXPECT_LT(Evaluate<6>(*cost, blocks).cwiseAbs().maxCoeff(), 0.5);
  // Without the offset the same row is several sigma off: the offset is observable.
  double zero = 0.0;
  EXPECT_GT(
      Evaluate<6>(*cost, {x.pose.data(), x.speed_bias.data(), extrinsic_.data(), &zero}).norm(),
      3.0);
  PoseManifold pose_manifold;
  x.pose[5] += 0.03;
  x.speed_bias[4] += 0.01;
  offset = 0.02;
  ExpectJacobiansMatchFiniteDifferences(*cost, {&pose_manifold, nullptr, &pose_manifold, nullptr},
                                        blocks, 1e-6);
}

TEST_F(VoResidualTest, WhitenedUnderTheVoNoiseModel) {
  // Rows drawn as the simulator draws them (R_meas = R Exp(sigma_rot n), p_meas = p + sigma n):
  // the residual at the truth has covariance I.
  const int64_t t = kT0 + 5 * kSecond;
  const StateBlocks x = TrueBlocks(trajectory_, t, bias_);
  double zero = 0.0;
  std::mt19937_64 rng(11);
  std::normal_distribution<double> n01;
  constexpr int kRuns = 4000;
  Matrix6d second_moment = Matrix6d::Zero();
  for (int run = 0; run < kRuns; ++run) {
    const SE3d truth = TrueCameraPose(t);
    const Eigen::Vector3d n_r(n01(rng), n01(rng), n01(rng));
    const Eigen::Vector3d n_p(n01(rng), n01(rng), n01(rng));
    const SE3d meas(truth.R() * ExpSO3<double>(Eigen::Vector3d(0.004 * n_r)),
                    truth.translation() + 0.02 * n_p);
    std::unique_ptr<ceres::CostFunction> cost(VoPoseResidual::Create(Row(t, t, meas)));
    const Vector6d r =
        Evaluate<6>(*cost, {x.pose.data(), x.speed_bias.data(), extrinsic_.data(), &zero});
    second_moment += r * r.transpose() / kRuns;
  }
  EXPECT_LT((second_moment - Matrix6d::Identity()).cwiseAbs().maxCoeff(), 0.1);
}

TEST(PriorResiduals, ZeroAtThePriorWhitenedAndJacobiansMatch) {
  const SE3d prior(ExpSO3<double>(Eigen::Vector3d(0.3, 0.2, -0.1)), Eigen::Vector3d(1, -2, 0.5));
  Matrix15d cov = Matrix15d::Identity() * 1e-2;
  cov(0, 3) = cov(3, 0) = 4e-3;  // a correlated attitude/position pair
  cov.block<3, 3>(9, 9) *= 1e-4;
  Vector9d sb0;
  sb0 << 0.1, 0.2, 0.3, 1e-3, 2e-3, 3e-3, 0.01, 0.02, 0.03;
  std::unique_ptr<ceres::CostFunction> state(StatePriorResidual::Create(prior, sb0, cov));
  std::array<double, 7> pose;
  PoseToBlock(prior, pose.data());
  std::array<double, 9> sb;
  for (int k = 0; k < 9; ++k) sb[k] = sb0[k];
  EXPECT_LT((Evaluate<15>(*state, {pose.data(), sb.data()})).norm(), 1e-12);

  // Whitening: a draw x = x_0 (+) e, e ~ N(0, cov), gives r ~ N(0, I).
  PoseManifold manifold;
  const Eigen::LLT<Matrix15d> llt(cov);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> n01;
  constexpr int kRuns = 4000;
  Matrix15d second_moment = Matrix15d::Zero();
  std::array<double, 7> prior_block = pose;
  for (int run = 0; run < kRuns; ++run) {
    Vector15d z;
    for (int k = 0; k < 15; ++k) z[k] = n01(rng);
    const Vector15d e = llt.matrixL() * z;
    const Vector6d e_pose = e.head<6>();
    ASSERT_TRUE(manifold.Plus(prior_block.data(), e_pose.data(), pose.data()));
    for (int k = 0; k < 9; ++k) sb[k] = sb0[k] + e[6 + k];
    const Vector15d r = Evaluate<15>(*state, {pose.data(), sb.data()});
    second_moment += r * r.transpose() / kRuns;
  }
  EXPECT_LT((second_moment - Matrix15d::Identity()).cwiseAbs().maxCoeff(), 0.1);
  ExpectJacobiansMatchFiniteDifferences(*state, {&manifold, nullptr}, {pose.data(), sb.data()},
                                        1e-6);

  std::unique_ptr<ceres::CostFunction> pose_prior(
      PosePriorResidual::Create(prior, cov.topLeftCorner<6, 6>()));
  ExpectJacobiansMatchFiniteDifferences(*pose_prior, {&manifold}, {pose.data()}, 1e-6);
  std::unique_ptr<ceres::CostFunction> scalar(ScalarPriorResidual::Create(0.01, 0.1));
  double x = 0.05;
  EXPECT_NEAR(Evaluate<1>(*scalar, {&x})[0], 0.4, 1e-12);
  ExpectJacobiansMatchFiniteDifferences(*scalar, {nullptr}, {&x}, 1e-7);
}

TEST(SqrtInformation, CholeskyWhenRegularAndFiniteWhenSingular) {
  // Regular: W = L^-1, so W Sigma W^T = I.
  PreintegratedImu pim(Params(), ImuBias());
  ImuSample a, b, c;
  a.t_ns = 0;
  b.t_ns = 5000000;
  c.t_ns = 10000000;
  a.gyro = b.gyro = c.gyro = Eigen::Vector3d(0.1, -0.2, 0.3);
  a.accel = b.accel = c.accel = Eigen::Vector3d(0.2, 0.1, 9.8);
  ASSERT_TRUE(pim.Add(a));
  ASSERT_TRUE(pim.Add(b));
  // One interval: the position error is half the interval times the velocity error, exactly, so
  // the covariance has rank 6 (smoother_graph.h never builds such a factor; this is the net).
  const Matrix9d one = pim.Covariance();
  ASSERT_TRUE(pim.Add(c));
  const Matrix9d two = pim.Covariance();
  const Matrix9d W2 = SqrtInformation<9>(two);
  EXPECT_LT((W2 * two * W2.transpose() - Matrix9d::Identity()).norm(), 1e-9);
  const Eigen::LLT<Matrix9d> llt(two);
  EXPECT_LT((W2 - llt.matrixL().solve(Matrix9d::Identity())).norm(), 1e-12 * W2.norm());

  const Matrix9d W1 = SqrtInformation<9>(one);
  ASSERT_TRUE(W1.allFinite());
  // Unit in the six directions the covariance spans, ~0 in the three it says are exact.
  const Matrix9d whitened = W1 * one * W1.transpose();
  const Eigen::Matrix<double, 9, 1> ev =
      Eigen::SelfAdjointEigenSolver<Matrix9d>(0.5 * (whitened + whitened.transpose()))
          .eigenvalues();
  for (int k = 0; k < 3; ++k) EXPECT_LT(ev(k), 1e-3) << ev.transpose();
  for (int k = 3; k < 9; ++k) EXPECT_NEAR(ev(k), 1.0, 1e-6) << ev.transpose();
  // The exact directions are weighted 1e6 times their sigma: stiff, not 1e16.
  EXPECT_LT(W1.norm(), 1e7 * W2.norm());

  Matrix9d bad = two;
  bad(4, 4) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(SqrtInformation<9>(bad), std::invalid_argument);
  bad = two;
  bad(2, 2) = 0.0;
  EXPECT_THROW(SqrtInformation<9>(bad), std::invalid_argument);
  // Indefinite (a correlation of 2): a wrong covariance, not a singular one.
  bad = two;
  bad(0, 1) = bad(1, 0) = 2.0 * std::sqrt(two(0, 0) * two(1, 1));
  EXPECT_THROW(SqrtInformation<9>(bad), std::invalid_argument);
}

}  // namespace
}  // namespace dualspec::smoother
