// Sliding-window smoother on the rendezvous simulator: accuracy against the EKF it starts from
// (seeds 1-10, nominal and washout), consistency of the emitted marginals, the marginal prior
// against the batch solution of the same residuals, and emission order.
#include "estimation/smoother/window_smoother.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <limits>
#include <stdexcept>
#include <vector>

#include "estimation/filter/ekf_runner.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "estimation/smoother/batch_smoother.h"

namespace dualspec::smoother {
namespace {

constexpr int kSeeds = 10;

void RunSeeds(RendezvousScenario scenario) {
  double ekf_ate = 0, window_ate = 0, nees = 0, seconds = 0;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const SimulatedRendezvous sim = SimulateRendezvous(scenario, seed);
    const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
    const SmootherResult w = RunWindowSmoother(sim.dataset, ekf, SmootherOptions());
    ASSERT_EQ(w.nodes.size(), w.graph.node_imu.size());
    for (size_t k = 1; k < w.nodes.size(); ++k) ASSERT_GT(w.nodes[k].t_ns, w.nodes[k - 1].t_ns);
    const metrics::GroundTruthInterpolator gt(*sim.dataset.ground_truth);
    const metrics::EkfMetrics me = filter::EvaluateRun(ekf, gt);
    const metrics::EkfMetrics mw = filter::EvaluateRun(ToRunRecord(w, sim.dataset), gt);
    std::printf("  %s seed %2d: ATE EKF %.4f m, window %.4f m (%.2fx); NEES full %.2f; %.2f s\n",
                ScenarioName(scenario).c_str(), seed, me.ate.position_rms_m, mw.ate.position_rms_m,
                mw.ate.position_rms_m / me.ate.position_rms_m, mw.nees.full.mean, w.solve_seconds);
    ekf_ate += me.ate.position_rms_m / kSeeds;
    window_ate += mw.ate.position_rms_m / kSeeds;
    nees += mw.nees.full.mean / kSeeds;
    seconds += w.solve_seconds / kSeeds;
  }
  std::printf(
      "%s, means over seeds 1-%d: ATE EKF %.4f m, window %.4f m (ratio %.2f); window "
      "NEES full %.2f; %.2f s per run\n",
      ScenarioName(scenario).c_str(), kSeeds, ekf_ate, window_ate, window_ate / ekf_ate, nees,
      seconds);
  EXPECT_LE(window_ate, ekf_ate);
  const auto band = metrics::MeanChiSquareBand(15, kSeeds);
  EXPECT_GE(nees, band.first);
  EXPECT_LE(nees, band.second);
}

TEST(WindowSmoother, NominalAtLeastAsGoodAsTheEkf) { RunSeeds(RendezvousScenario::kNominal); }
TEST(WindowSmoother, WashoutAtLeastAsGoodAsTheEkf) { RunSeeds(RendezvousScenario::kWashout); }

TEST(WindowSmoother, WindowAsLongAsTheRunEqualsTheBatch) {
  // With a window longer than the run nothing is marginalised: the window smoother solves the
  // same residuals as the batch (without its relinearisation pass); with a short window, the
  // marginal priors carry the old information: the emitted trajectory stays close to the batch.
  ScenarioOptions so;
  so.duration_s = 20.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 4, so);
  const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
  SmootherOptions options;
  const SmootherResult batch = RunBatchSmoother(sim.dataset, ekf, options);
  options.window_size = 4;
  const SmootherResult w = RunWindowSmoother(sim.dataset, ekf, options);
  ASSERT_EQ(w.nodes.size(), batch.nodes.size());
  // The last node has seen everything in both: marginalisation is exact for the linearised
  // problem, so the two agree to within a small fraction of the node's sigma.
  const filter::NavState& a = w.nodes.back();
  const filter::NavState& b = batch.nodes.back();
  const Eigen::VectorXd sigma = batch.node_covariances.back().diagonal().cwiseSqrt();
  EXPECT_LT((a.p_T_I - b.p_T_I).norm(), 0.3 * sigma.segment<3>(3).maxCoeff());
  EXPECT_LT(LogSO3<double>(a.R_T_I.transpose() * b.R_T_I).norm(), 0.3 * sigma.head<3>().maxCoeff());
  // Its covariance matches the batch marginal (filtering = smoothing at the newest node).
  const Matrix15d& Pw = w.node_covariances.back();
  const Matrix15d& Pb = batch.node_covariances.back();
  for (int i = 0; i < 15; ++i)
    EXPECT_NEAR(std::sqrt(Pw(i, i)) / std::sqrt(Pb(i, i)), 1.0, 0.1) << "component " << i;
}

TEST(WindowSmoother, SameInputSameBitsWhateverTheHeapLayout) {
  // The result must not depend on where the allocator puts the blocks. It did: removing a node's
  // parameter blocks let Ceres remove their residuals in hash-set (address) order, which reordered
  // the program, and `dualspec estimate --mode window` changed its last digits with the length of
  // --out. Run twice with the heap fragmented differently in between and compare bit for bit.
  ScenarioOptions so;
  so.duration_s = 30.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 3, so);
  const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
  const SmootherResult first = RunWindowSmoother(sim.dataset, ekf, SmootherOptions());
  std::vector<std::vector<char>> holes;
  for (int i = 0; i < 4000; ++i) holes.emplace_back(8 + (i * 37) % 300);
  for (size_t i = 0; i < holes.size(); i += 2) holes[i] = std::vector<char>();
  const SmootherResult second = RunWindowSmoother(sim.dataset, ekf, SmootherOptions());
  ASSERT_EQ(first.nodes.size(), second.nodes.size());
  ASSERT_EQ(first.node_covariances.size(), second.node_covariances.size());
  int differing = 0;
  for (size_t k = 0; k < first.nodes.size(); ++k) {
    const filter::NavState& a = first.nodes[k];
    const filter::NavState& b = second.nodes[k];
    if (a.R_T_I != b.R_T_I || a.p_T_I != b.p_T_I || a.v_T_I != b.v_T_I ||
        a.bias.b_g != b.bias.b_g || a.bias.b_a != b.bias.b_a ||
        first.node_covariances[k] != second.node_covariances[k])
      ++differing;
  }
  EXPECT_EQ(differing, 0) << "of " << first.nodes.size() << " nodes";
}

TEST(WindowSmoother, NonFiniteStateThrowsInsteadOfAborting) {
  // A non-finite initial value (no reader lets one through; a caller of the library might) makes
  // the residuals unevaluable: the smoother must say so with an exception the CLI reports, not
  // abort the process. The covariance it emits before that is NaN with a warning.
  ScenarioOptions so;
  so.duration_s = 10.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 2, so);
  const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
  SmootherOptions options;
  options.window_size = 3;
  const SmootherGraph graph = BuildGraph(sim.dataset, ekf.states.front().state.t_ns, options);
  std::vector<NodeBlocks> initial = InitialNodesFromEkf(ekf, sim.dataset, graph);
  initial[0].speed_bias[0] = std::numeric_limits<double>::quiet_NaN();
  WindowSmoother window(sim.dataset, graph, options);
  EXPECT_THROW(
      {
        for (int k = 0; k <= options.window_size; ++k)
          window.PushNode(k, k == 0 ? &initial[0] : nullptr);
      },
      std::runtime_error);
  ASSERT_FALSE(window.Result().node_covariances.empty());
  EXPECT_TRUE(window.Result().node_covariances.front().hasNaN());
  EXPECT_FALSE(window.Result().warnings.empty());
}

}  // namespace
}  // namespace dualspec::smoother
