// Acceptance of the batch smoother (issue 6) over the rendezvous simulator, seeds 1-10:
//   - ATE at most 0.7x the EKF's (the EKF it was initialised from) in nominal and washout,
//     as the mean over seeds;
//   - NEES of the node marginals: the mean over seeds of each run's mean NEES inside the 95% band
//     of the mean of 10 chi-square values (full 15 dof, and the attitude / position blocks).
// Figures are printed for docs/smoother.md.
#include <gtest/gtest.h>

#include <cstdio>
#include <vector>

#include "estimation/filter/ekf_runner.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "estimation/smoother/batch_smoother.h"

namespace dualspec::smoother {
namespace {

constexpr int kSeeds = 10;

struct Totals {
  double ekf_ate = 0, batch_ate = 0, ekf_rot = 0, batch_rot = 0;
  double nees_full = 0, nees_att = 0, nees_pos = 0, nees_vel = 0;
  double solve_s = 0, cov_s = 0;
};

Totals RunSeeds(RendezvousScenario scenario) {
  Totals t;
  for (int seed = 1; seed <= kSeeds; ++seed) {
    const SimulatedRendezvous sim = SimulateRendezvous(scenario, seed);
    const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
    const SmootherResult batch = RunBatchSmoother(sim.dataset, ekf, SmootherOptions());
    const metrics::GroundTruthInterpolator gt(*sim.dataset.ground_truth);
    const metrics::EkfMetrics me = filter::EvaluateRun(ekf, gt);
    const metrics::EkfMetrics mb = filter::EvaluateRun(ToRunRecord(batch, sim.dataset), gt);
    std::printf(
        "  %s seed %2d: ATE EKF %.4f m / batch %.4f m (%.2fx); NEES full %.2f att %.2f "
        "pos %.2f; %zu nodes, solve %.2f s, covariance %.2f s\n",
        ScenarioName(scenario).c_str(), seed, me.ate.position_rms_m, mb.ate.position_rms_m,
        mb.ate.position_rms_m / me.ate.position_rms_m, mb.nees.full.mean, mb.nees.attitude.mean,
        mb.nees.position.mean, batch.nodes.size(), batch.solve_seconds, batch.covariance_seconds);
    t.ekf_ate += me.ate.position_rms_m / kSeeds;
    t.batch_ate += mb.ate.position_rms_m / kSeeds;
    t.ekf_rot += me.ate.rotation_rms_deg / kSeeds;
    t.batch_rot += mb.ate.rotation_rms_deg / kSeeds;
    t.nees_full += mb.nees.full.mean / kSeeds;
    t.nees_att += mb.nees.attitude.mean / kSeeds;
    t.nees_pos += mb.nees.position.mean / kSeeds;
    t.nees_vel += mb.nees.velocity.mean / kSeeds;
    t.solve_s += batch.solve_seconds / kSeeds;
    t.cov_s += batch.covariance_seconds / kSeeds;
  }
  std::printf(
      "%s, means over seeds 1-%d: ATE position EKF %.4f m, batch %.4f m (ratio %.2f); "
      "rotation EKF %.3f deg, batch %.3f deg; batch NEES full %.2f, attitude %.2f, "
      "position %.2f, velocity %.2f; solve %.2f s, covariance %.2f s\n",
      ScenarioName(scenario).c_str(), kSeeds, t.ekf_ate, t.batch_ate, t.batch_ate / t.ekf_ate,
      t.ekf_rot, t.batch_rot, t.nees_full, t.nees_att, t.nees_pos, t.nees_vel, t.solve_s, t.cov_s);
  return t;
}

void ExpectAccepted(const Totals& t) {
  EXPECT_LE(t.batch_ate, 0.7 * t.ekf_ate);
  const auto band15 = metrics::MeanChiSquareBand(15, kSeeds);
  const auto band3 = metrics::MeanChiSquareBand(3, kSeeds);
  EXPECT_GE(t.nees_full, band15.first);
  EXPECT_LE(t.nees_full, band15.second);
  EXPECT_GE(t.nees_att, band3.first);
  EXPECT_LE(t.nees_att, band3.second);
  EXPECT_GE(t.nees_pos, band3.first);
  EXPECT_LE(t.nees_pos, band3.second);
}

TEST(BatchAcceptance, Nominal) { ExpectAccepted(RunSeeds(RendezvousScenario::kNominal)); }

TEST(BatchAcceptance, Washout) { ExpectAccepted(RunSeeds(RendezvousScenario::kWashout)); }

}  // namespace
}  // namespace dualspec::smoother
