// Batch smoother on the rendezvous simulator: node placement, accuracy against the EKF it starts
// from, consistency of its marginals, outlier rejection, and the IMU-rate run record.
#include "estimation/smoother/batch_smoother.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>

#include "estimation/filter/chi_square.h"
#include "estimation/filter/ekf_runner.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/sim/rendezvous_scenarios.h"

namespace dualspec::smoother {
namespace {

struct Runs {
  SimulatedRendezvous sim;
  filter::EkfRunResult ekf;
  SmootherResult batch;
  filter::EkfRunResult batch_record;
  metrics::EkfMetrics ekf_metrics;
  metrics::EkfMetrics batch_metrics;
};

Runs RunBoth(RendezvousScenario scenario, uint64_t seed, SmootherOptions options = {}) {
  Runs r;
  r.sim = SimulateRendezvous(scenario, seed);
  r.ekf = filter::RunEkf(r.sim.dataset, filter::EkfRunOptions());
  r.batch = RunBatchSmoother(r.sim.dataset, r.ekf, options);
  r.batch_record = ToRunRecord(r.batch, r.sim.dataset);
  const metrics::GroundTruthInterpolator gt(*r.sim.dataset.ground_truth);
  r.ekf_metrics = filter::EvaluateRun(r.ekf, gt);
  r.batch_metrics = filter::EvaluateRun(r.batch_record, gt);
  return r;
}

TEST(SmootherGraph, NodesAtVoRowsAndAtMostTheIntervalApart) {
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kWashout, 3);
  SmootherOptions options;
  const int64_t t_start = sim.dataset.imu[100].t_ns;
  const SmootherGraph g = BuildGraph(sim.dataset, t_start, options);
  ASSERT_GE(g.node_imu.size(), 100u);
  EXPECT_EQ(g.node_imu.front(), 100u);
  EXPECT_EQ(g.node_imu.back(), sim.dataset.imu.size() - 1);
  const auto& imu = sim.dataset.imu;
  for (size_t k = 1; k < g.node_imu.size(); ++k) {
    ASSERT_GT(g.node_imu[k], g.node_imu[k - 1]);
    EXPECT_LE(imu[g.node_imu[k]].t_ns - imu[g.node_imu[k - 1]].t_ns,
              static_cast<int64_t>(options.max_node_interval_s * 1e9) + 5000000);
  }
  int attached = 0;
  for (const VoRow& row : g.rows) {
    if (row.row.t_ns < t_start) {
      EXPECT_EQ(row.status, filter::VoStatus::kBeforeInit);
      continue;
    }
    ASSERT_GE(row.node, 0);
    ++attached;
    // A row sits within the merge distance after its node, or at its nearest sample.
    const int64_t d = row.row.t_ns - imu[g.node_imu[row.node]].t_ns;
    EXPECT_LE(std::abs(d), static_cast<int64_t>(options.min_node_separation_s * 1e9) + 2500000);
  }
  EXPECT_GT(attached, 100);
}

TEST(BatchSmoother, BeatsTheEkfAndIsConsistentOnNominal) {
  const auto t0 = std::chrono::steady_clock::now();
  const Runs r = RunBoth(RendezvousScenario::kNominal, 1);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "nominal seed 1: EKF ATE %.4f m %.3f deg, batch ATE %.4f m %.3f deg; batch NEES %.2f "
      "(att %.2f pos %.2f vel %.2f) over %zu nodes; %d iterations, solve %.3f s, cov "
      "%.3f s, total with sim+EKF %.2f s\n",
      r.ekf_metrics.ate.position_rms_m, r.ekf_metrics.ate.rotation_rms_deg,
      r.batch_metrics.ate.position_rms_m, r.batch_metrics.ate.rotation_rms_deg,
      r.batch_metrics.nees.full.mean, r.batch_metrics.nees.attitude.mean,
      r.batch_metrics.nees.position.mean, r.batch_metrics.nees.velocity.mean, r.batch.nodes.size(),
      r.batch.solver_iterations, r.batch.solve_seconds, r.batch.covariance_seconds, wall);
  EXPECT_LT(r.batch_metrics.ate.position_rms_m, 0.7 * r.ekf_metrics.ate.position_rms_m);
  // One run's NEES samples are correlated; the loose bound here catches gross inconsistency, the
  // acceptance test checks the band over seeds.
  EXPECT_GT(r.batch_metrics.nees.full.mean, 15.0 / 3);
  EXPECT_LT(r.batch_metrics.nees.full.mean, 15.0 * 3);
  // The run record covers every IMU sample from the first node on, and passes through the nodes.
  ASSERT_EQ(r.batch_record.states.size(),
            r.sim.dataset.imu.size() - r.batch.graph.node_imu.front());
  for (size_t k = 0; k < r.batch.nodes.size(); k += 37) {
    const filter::EkfStateRecord& s =
        r.batch_record.states[r.batch.graph.node_imu[k] - r.batch.graph.node_imu.front()];
    EXPECT_EQ(s.state.t_ns, r.batch.nodes[k].t_ns);
    EXPECT_LT((s.state.p_T_I - r.batch.nodes[k].p_T_I).norm(), 1e-9);
  }
  // Every delivered outlier is rejected, and almost no good row.
  int outliers_kept = 0, good_rejected = 0;
  for (int c = 0; c < 2; ++c) {
    const std::vector<bool> flags = r.sim.vo[c].OutlierFlags();
    size_t i = 0;
    for (const VoRow& row : r.batch.rows) {
      if (row.row.camera != c) continue;
      const bool outlier = flags[i++];
      if (outlier && row.status == filter::VoStatus::kAccepted) ++outliers_kept;
      if (!outlier && row.status == filter::VoStatus::kRejectedGate) ++good_rejected;
    }
  }
  EXPECT_EQ(outliers_kept, 0);
  EXPECT_LE(good_rejected, 2);
  // Two passes (solve, gate + re-preintegrate, solve), a third only for a row that the last
  // check finds beyond its wider gate; then every accepted row is inside that gate.
  ASSERT_GE(r.batch.timing.passes.size(), 2u);
  ASSERT_LE(r.batch.timing.passes.size(), 3u);
  const double recheck_gate =
      filter::ChiSquareQuantile(SmootherOptions().recheck_gate_probability, 6);
  if (r.batch.timing.passes.size() == 2) {
    for (const VoRow& row : r.batch.rows)
      if (row.status == filter::VoStatus::kAccepted) {
        EXPECT_LE(row.chi2, recheck_gate);
      }
  }
}

}  // namespace
}  // namespace dualspec::smoother
