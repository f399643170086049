// The post-flight entry point (smoother_run.h): mode names, and for a short simulated run the
// batch and window modes' records: the smoother's own nodes and covariances in the EKF's record
// format, one update per VO row with consistent counts, timing, and accuracy against the truth.
#include "estimation/smoother/smoother_run.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "estimation/filter/ekf_runner.h"
#include "estimation/metrics/trajectory_metrics.h"
#include "estimation/sim/rendezvous_scenarios.h"

namespace dualspec::smoother {
namespace {

TEST(SmootherRun, ParsesModeNames) {
  EXPECT_EQ(ParseSmootherMode("batch"), SmootherMode::kBatch);
  EXPECT_EQ(ParseSmootherMode("window"), SmootherMode::kWindow);
  EXPECT_FALSE(ParseSmootherMode("ekf").has_value());
  EXPECT_FALSE(ParseSmootherMode("Batch").has_value());
  EXPECT_FALSE(ParseSmootherMode("").has_value());
}

class SmootherRunModes : public ::testing::TestWithParam<SmootherMode> {
 protected:
  static void SetUpTestSuite() {
    ScenarioOptions options;
    options.duration_s = 40.0;
    sim_ = new SimulatedRendezvous(SimulateRendezvous(RendezvousScenario::kNominal, 5, options));
    ekf_ = new filter::EkfRunResult(filter::RunEkf(sim_->dataset, filter::EkfRunOptions()));
  }
  static void TearDownTestSuite() {
    delete ekf_;
    delete sim_;
  }
  static SimulatedRendezvous* sim_;
  static filter::EkfRunResult* ekf_;
};
SimulatedRendezvous* SmootherRunModes::sim_ = nullptr;
filter::EkfRunResult* SmootherRunModes::ekf_ = nullptr;

TEST_P(SmootherRunModes, RecordIsTheSmoothersRunInTheEkfFormat) {
  const io::AslDataset& ds = sim_->dataset;
  const SmootherModeRun run = RunSmootherMode(ds, *ekf_, GetParam(), SmootherOptions());
  const SmootherResult& s = run.smoother;
  const filter::EkfRunResult& rec = run.record;
  const bool batch = GetParam() == SmootherMode::kBatch;
  EXPECT_EQ(s.name, batch ? "batch smoother" : "window smoother");
  EXPECT_EQ(rec.filter_name, s.name);
  EXPECT_EQ(rec.error_dim, filter::kFullErrorDim);
  EXPECT_GT(run.smoother_seconds, 0.0);
  EXPECT_TRUE(s.warnings.empty()) << s.warnings.front();

  // Nodes from the EKF's first state to the last IMU sample, each with its covariance.
  ASSERT_GE(s.nodes.size(), 80u);  // 40 s of 2 x 1 Hz VO and 0.5 s fill-ins
  ASSERT_EQ(s.node_covariances.size(), s.nodes.size());
  EXPECT_GE(s.nodes.front().t_ns, ekf_->states.front().state.t_ns);
  EXPECT_EQ(s.nodes.back().t_ns, ds.imu.back().t_ns);
  for (const Matrix15d& P : s.node_covariances) {
    ASSERT_TRUE(P.allFinite());
    EXPECT_LT((P - P.transpose()).norm(), 1e-9 * P.norm());
    EXPECT_GT(P.diagonal().minCoeff(), 0.0);
  }
  // The record: every IMU sample from the first node, through the nodes, the nodes' covariances.
  const SmootherGraph& g = s.graph;
  ASSERT_EQ(rec.states.size(), ds.imu.size() - g.node_imu.front());
  for (size_t k = 0; k < s.nodes.size(); ++k) {
    const filter::EkfStateRecord& r = rec.states[g.node_imu[k] - g.node_imu.front()];
    ASSERT_EQ(r.state.t_ns, s.nodes[k].t_ns);
    EXPECT_LT((r.state.p_T_I - s.nodes[k].p_T_I).norm(), 1e-9);
    EXPECT_LT((r.sigma - s.node_covariances[k].diagonal().cwiseSqrt()).norm(), 1e-12);
  }
  ASSERT_EQ(rec.covariances.size(), s.nodes.size());

  // One update per VO row of the dataset, and counts that add up per stream.
  EXPECT_EQ(rec.updates.size(), ds.vo[0].size() + ds.vo[1].size());
  int accepted = 0;
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const filter::EkfStreamCounts& n = rec.counts.streams[c];
    EXPECT_EQ(n.rows, static_cast<int>(ds.vo[c].size()));
    EXPECT_EQ(n.rows, n.accepted + n.rejected_gate + n.rejected_invalid + n.before_init + n.no_imu +
                          n.rejected_late + n.used_for_init);
    EXPECT_GT(n.accepted, 0);
    accepted += n.accepted;
  }
  for (const filter::VoUpdateResult& u : rec.updates) {
    if (u.status == filter::VoStatus::kAccepted) {
      EXPECT_TRUE(std::isfinite(u.nis));
    }
  }
  EXPECT_GT(accepted, 50);

  // Better than the EKF it started from, and consistent within loose bounds (one short run).
  const metrics::GroundTruthInterpolator gt(*ds.ground_truth);
  const metrics::EkfMetrics m_ekf = filter::EvaluateRun(*ekf_, gt);
  const metrics::EkfMetrics m = filter::EvaluateRun(rec, gt);
  std::printf("%s: ATE %.4f m (EKF %.4f m), NEES %.2f over %zu nodes, %.3f s\n", s.name.c_str(),
              m.ate.position_rms_m, m_ekf.ate.position_rms_m, m.nees.full.mean, s.nodes.size(),
              run.smoother_seconds);
  EXPECT_LT(m.ate.position_rms_m, m_ekf.ate.position_rms_m);
  EXPECT_GT(m.nees.full.mean, 15.0 / 3);
  EXPECT_LT(m.nees.full.mean, 15.0 * 3);
}

INSTANTIATE_TEST_SUITE_P(Modes, SmootherRunModes,
                         ::testing::Values(SmootherMode::kBatch, SmootherMode::kWindow),
                         [](const ::testing::TestParamInfo<SmootherMode>& info) {
                           return std::string(info.param == SmootherMode::kBatch ? "Batch"
                                                                                 : "Window");
                         });

TEST(SmootherRun, RefusesAnEmptyEkfRun) {
  ScenarioOptions options;
  options.duration_s = 5.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 1, options);
  const filter::EkfRunResult empty;
  EXPECT_THROW(RunSmootherMode(sim.dataset, empty, SmootherMode::kBatch, SmootherOptions()),
               filter::EkfInputError);
  EXPECT_THROW(RunSmootherMode(sim.dataset, empty, SmootherMode::kWindow, SmootherOptions()),
               filter::EkfInputError);
}

}  // namespace
}  // namespace dualspec::smoother
