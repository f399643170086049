// Selected inversion of the chain's information (selected_inversion.h): the diagonal blocks of
// H^-1 against a dense inverse of the same H, with and without global (calibration) columns; the
// refusals (a row that skips a node, a singular H); and on a short batch problem the marginals
// against ceres::Covariance's dense inverse (DENSE_SVD) of the same Jacobian.
#include "estimation/smoother/selected_inversion.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

#include "estimation/filter/ekf_runner.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "estimation/smoother/batch_smoother.h"

namespace dualspec::smoother {
namespace {

// A Jacobian with the batch's structure: rows on one node (VO, priors), on two consecutive nodes
// (IMU, bias walk), on a node and the global columns, and on the global columns alone. Column
// scales span four decades, as the batch's do (metres of prior against bias-walk steps).
struct RandomChain {
  ceres::CRSMatrix jacobian;
  Eigen::MatrixXd dense;  // the same Jacobian
};

RandomChain MakeChain(int num_nodes, int num_global, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> log_scale(-2.0, 2.0);
  const int cols = kNodeDof * num_nodes + num_global;
  Eigen::VectorXd scale(cols);
  for (int c = 0; c < cols; ++c) scale[c] = std::pow(10.0, log_scale(rng));
  std::vector<std::vector<std::pair<int, double>>> rows;
  const auto add_rows = [&](int count, const std::vector<int>& columns) {
    for (int r = 0; r < count; ++r) {
      std::vector<std::pair<int, double>> row;
      for (int c : columns) row.push_back({c, normal(rng) * scale[c]});
      rows.push_back(row);
    }
  };
  const auto node_columns = [](int k) {
    std::vector<int> c;
    for (int i = 0; i < kNodeDof; ++i) c.push_back(kNodeDof * k + i);
    return c;
  };
  std::vector<int> global;
  for (int g = 0; g < num_global; ++g) global.push_back(kNodeDof * num_nodes + g);
  for (int k = 0; k < num_nodes; ++k) {
    add_rows(8, node_columns(k));
    if (k + 1 < num_nodes) {
      std::vector<int> both = node_columns(k);
      for (int c : node_columns(k + 1)) both.push_back(c);
      add_rows(9, both);
    }
    if (num_global > 0 && k % 3 == 0) {
      std::vector<int> with_global = node_columns(k);
      with_global.insert(with_global.end(), global.begin(), global.end());
      add_rows(6, with_global);
    }
  }
  if (num_global > 0) add_rows(num_global, global);

  RandomChain chain;
  chain.dense = Eigen::MatrixXd::Zero(static_cast<int>(rows.size()), cols);
  ceres::CRSMatrix& j = chain.jacobian;
  j.num_rows = static_cast<int>(rows.size());
  j.num_cols = cols;
  j.rows.push_back(0);
  for (size_t r = 0; r < rows.size(); ++r) {
    for (const auto& [c, v] : rows[r]) {
      j.cols.push_back(c);
      j.values.push_back(v);
      chain.dense(static_cast<int>(r), c) = v;
    }
    j.rows.push_back(static_cast<int>(j.cols.size()));
  }
  return chain;
}

double RelativeError(const Eigen::MatrixXd& a, const Eigen::MatrixXd& reference) {
  return (a - reference).norm() / reference.norm();
}

class SelectedInversion : public ::testing::TestWithParam<int> {};

TEST_P(SelectedInversion, MatchesTheDenseInverse) {
  const int num_nodes = 12;
  const int num_global = GetParam();
  const RandomChain chain = MakeChain(num_nodes, num_global, 7 + num_global);
  ChainInformation info;
  std::string error;
  ASSERT_TRUE(ChainInformationFromJacobian(chain.jacobian, num_nodes, num_global, &info, &error))
      << error;
  const Eigen::MatrixXd H = chain.dense.transpose() * chain.dense;
  const int g0 = kNodeDof * num_nodes;
  // The accumulated blocks are those of J^T J.
  for (int k = 0; k < num_nodes; ++k) {
    EXPECT_LT(RelativeError(info.diagonal[k], H.block<15, 15>(15 * k, 15 * k)), 1e-13);
    if (k + 1 < num_nodes) {
      EXPECT_LT(RelativeError(info.upper[k], H.block<15, 15>(15 * k, 15 * k + 15)), 1e-13);
    }
    if (num_global > 0 && k % 3 == 0) {
      EXPECT_LT(RelativeError(info.node_global[k], H.block(15 * k, g0, 15, num_global)), 1e-13);
    }
  }
  ChainMarginals marginals;
  ASSERT_TRUE(ChainMarginalCovariances(info, &marginals));
  const Eigen::MatrixXd covariance = H.llt().solve(Eigen::MatrixXd::Identity(H.rows(), H.cols()));
  ASSERT_EQ(marginals.node.size(), static_cast<size_t>(num_nodes));
  double worst = 0.0;
  for (int k = 0; k < num_nodes; ++k)
    worst =
        std::max(worst, RelativeError(marginals.node[k], covariance.block<15, 15>(15 * k, 15 * k)));
  EXPECT_LT(worst, 1e-9);
  ASSERT_EQ(marginals.global.rows(), num_global);
  if (num_global > 0) {
    EXPECT_LT(RelativeError(marginals.global, covariance.bottomRightCorner(num_global, num_global)),
              1e-9);
  }
}

INSTANTIATE_TEST_SUITE_P(GlobalColumns, SelectedInversion, ::testing::Values(0, 1, 7, 14));

TEST(SelectedInversionInput, RefusesRowsThatSkipANode) {
  RandomChain chain = MakeChain(4, 0, 3);
  // One more row on nodes 0 and 2.
  ceres::CRSMatrix& j = chain.jacobian;
  j.cols.push_back(0);
  j.values.push_back(1.0);
  j.cols.push_back(2 * kNodeDof);
  j.values.push_back(1.0);
  j.rows.push_back(static_cast<int>(j.cols.size()));
  ++j.num_rows;
  ChainInformation info;
  std::string error;
  EXPECT_FALSE(ChainInformationFromJacobian(j, 4, 0, &info, &error));
  EXPECT_NE(error.find("not block-tridiagonal"), std::string::npos) << error;
  EXPECT_FALSE(ChainInformationFromJacobian(j, 5, 0, &info, &error));  // wrong column count
}

TEST(SelectedInversionInput, RefusesASingularInformation) {
  const RandomChain chain = MakeChain(5, 2, 4);
  ChainInformation info;
  std::string error;
  ASSERT_TRUE(ChainInformationFromJacobian(chain.jacobian, 5, 2, &info, &error));
  ChainInformation no_node = info;
  // Node 3 unobserved: its pivot is singular.
  no_node.diagonal[3].setZero();
  no_node.upper[2].setZero();
  no_node.upper[3].setZero();
  no_node.node_global[3].setZero();
  ChainMarginals marginals;
  EXPECT_FALSE(ChainMarginalCovariances(no_node, &marginals));
  ChainInformation no_global = info;
  // A global column without information: the Schur complement is singular.
  no_global.global.row(1).setZero();
  no_global.global.col(1).setZero();
  for (NodeGlobalMatrix& c : no_global.node_global) c.col(1).setZero();
  EXPECT_FALSE(ChainMarginalCovariances(no_global, &marginals));
}

// A 20 s nominal run with T_I_C1 and td_1 estimated: the batch's marginals from the selected
// inversion against ceres::Covariance's DENSE_SVD of the same problem.
TEST(SelectedInversionBatch, MatchesCeresDenseCovarianceWithCalibration) {
  ScenarioOptions scenario;
  scenario.duration_s = 20.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 2, scenario);
  const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
  SmootherOptions options;
  options.estimate_extrinsic[1] = true;
  options.estimate_time_offset[1] = true;
  const SmootherResult fast = RunBatchSmoother(sim.dataset, ekf, options);
  options.covariance_algorithm = CovarianceAlgorithm::kCeresDenseSvd;
  const SmootherResult dense = RunBatchSmoother(sim.dataset, ekf, options);
  ASSERT_TRUE(fast.warnings.empty()) << fast.warnings.front();
  ASSERT_TRUE(dense.warnings.empty()) << dense.warnings.front();
  ASSERT_GE(fast.node_covariances.size(), 20u);
  ASSERT_EQ(fast.node_covariances.size(), dense.node_covariances.size());
  double worst = 0.0;
  for (size_t k = 0; k < fast.node_covariances.size(); ++k)
    worst = std::max(worst, RelativeError(fast.node_covariances[k], dense.node_covariances[k]));
  std::printf(
      "%zu nodes: worst relative error of a node marginal %.2e; td sigma %.4f ms / %.4f ms\n",
      fast.node_covariances.size(), worst, 1e3 * fast.time_offset_sigma_s[1],
      1e3 * dense.time_offset_sigma_s[1]);
  EXPECT_LT(worst, 1e-9);
  EXPECT_LT(RelativeError(fast.T_I_C_covariance[1], dense.T_I_C_covariance[1]), 1e-9);
  EXPECT_NEAR(fast.time_offset_sigma_s[1], dense.time_offset_sigma_s[1],
              1e-9 * dense.time_offset_sigma_s[1]);
  EXPECT_GT(fast.time_offset_sigma_s[1], 0.0);
  // Camera 0's calibration was held: nothing reported for it.
  EXPECT_EQ(fast.time_offset_sigma_s[0], 0.0);
  EXPECT_EQ(fast.T_I_C_covariance[0].norm(), 0.0);
}

}  // namespace
}  // namespace dualspec::smoother
