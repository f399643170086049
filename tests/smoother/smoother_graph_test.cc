// Node placement and the IMU-rate run record of the smoothers (smoother_graph.h): a node near
// every VO row, no gap longer than the interval (blind periods included), rows within the merge
// distance sharing a node, the row statuses before the start and without a camera, and
// ToRunRecord passing through the nodes with their sigmas.
#include "estimation/smoother/smoother_graph.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "estimation/filter/ekf_runner.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "estimation/smoother/batch_smoother.h"
#include "estimation/smoother/window_smoother.h"

namespace dualspec::smoother {
namespace {

constexpr int64_t kMs = 1000000;

io::AslDataset ShortDataset(double seconds, uint64_t seed) {
  ScenarioOptions options;
  options.duration_s = seconds;
  return SimulateRendezvous(RendezvousScenario::kNominal, seed, options).dataset;
}

int64_t ImuPeriodNs(const io::AslDataset& ds) { return ds.imu[1].t_ns - ds.imu[0].t_ns; }

TEST(SmootherGraph, ANodeNearEveryRowAndNoGapLongerThanTheInterval) {
  io::AslDataset ds = ShortDataset(30.0, 4);
  // A blind period: no VO of either camera in [10 s, 14 s) after the first IMU sample.
  const int64_t t0 = ds.imu.front().t_ns;
  for (auto& stream : ds.vo)
    stream.erase(std::remove_if(stream.begin(), stream.end(),
                                [&](const io::VoMeasurement& m) {
                                  return m.t_ns >= t0 + 10000 * kMs && m.t_ns < t0 + 14000 * kMs;
                                }),
                 stream.end());
  SmootherOptions options;
  const int64_t t_start = ds.imu[50].t_ns;
  const SmootherGraph g = BuildGraph(ds, t_start, options);
  const int64_t period = ImuPeriodNs(ds);
  const int64_t max_gap = static_cast<int64_t>(options.max_node_interval_s * 1e9);
  const int64_t merge = static_cast<int64_t>(options.min_node_separation_s * 1e9);

  ASSERT_GE(g.node_imu.size(), 30u);
  EXPECT_EQ(g.node_imu.front(), 50u);
  EXPECT_EQ(g.node_imu.back(), ds.imu.size() - 1);
  int nodes_in_blind_period = 0;
  for (size_t k = 1; k < g.node_imu.size(); ++k) {
    ASSERT_GT(g.node_imu[k], g.node_imu[k - 1]);
    const int64_t gap = ds.imu[g.node_imu[k]].t_ns - ds.imu[g.node_imu[k - 1]].t_ns;
    // Fill-in nodes sit at the sample nearest to the evenly spaced instant: half a period off.
    EXPECT_LE(gap, max_gap + period) << "nodes " << k - 1 << ", " << k;
    const int64_t t = ds.imu[g.node_imu[k]].t_ns - t0;
    if (t > 10000 * kMs && t < 14000 * kMs) ++nodes_in_blind_period;
  }
  EXPECT_GE(nodes_in_blind_period, 7);  // 4 s at <= 0.5 s

  // Every usable row has a node at its nearest sample, or shares an earlier node it follows
  // within the merge distance.
  ASSERT_EQ(g.node_rows.size(), g.node_imu.size());
  int attached = 0;
  for (size_t r = 0; r < g.rows.size(); ++r) {
    const VoRow& row = g.rows[r];
    if (row.row.t_ns < t_start) {
      EXPECT_EQ(row.status, filter::VoStatus::kBeforeInit);
      EXPECT_EQ(row.node, -1);
      continue;
    }
    EXPECT_EQ(row.status, filter::VoStatus::kAccepted);
    ASSERT_GE(row.node, 0);
    ++attached;
    const int64_t d = row.row.t_ns - ds.imu[g.node_imu[row.node]].t_ns;
    EXPECT_GE(d, -period / 2 - 1) << "row " << r;
    EXPECT_LE(d, merge + period / 2 + 1) << "row " << r;
    const std::vector<int>& of_node = g.node_rows[row.node];
    EXPECT_NE(std::find(of_node.begin(), of_node.end(), static_cast<int>(r)), of_node.end());
  }
  EXPECT_GT(attached, 40);
  // Rows sorted by time, and node_rows lists exactly the attached rows.
  for (size_t r = 1; r < g.rows.size(); ++r) EXPECT_LE(g.rows[r - 1].row.t_ns, g.rows[r].row.t_ns);
  size_t listed = 0;
  for (const std::vector<int>& rows : g.node_rows) listed += rows.size();
  EXPECT_EQ(listed, static_cast<size_t>(attached));
}

TEST(SmootherGraph, RowsWithinTheMergeDistanceShareANode) {
  io::AslDataset ds = ShortDataset(20.0, 2);
  // Thermal rows 20 ms after the visible ones (within 50 ms) and a second visible stream copy
  // 120 ms later (beyond): the first share the visible row's node, the others get their own.
  ds.vo[1] = ds.vo[0];
  for (io::VoMeasurement& m : ds.vo[1]) {
    m.camera = 1;
    m.t_ns += 20 * kMs;
  }
  std::vector<io::VoMeasurement> late = ds.vo[0];
  for (io::VoMeasurement& m : late) m.t_ns += 120 * kMs;
  ds.vo[0].insert(ds.vo[0].end(), late.begin(), late.end());
  std::sort(ds.vo[0].begin(), ds.vo[0].end(),
            [](const io::VoMeasurement& a, const io::VoMeasurement& b) { return a.t_ns < b.t_ns; });
  const SmootherGraph g = BuildGraph(ds, ds.imu.front().t_ns, SmootherOptions());
  int shared = 0, separate = 0;
  for (size_t r = 0; r < g.rows.size(); ++r) {
    const VoRow& row = g.rows[r];
    if (row.node < 0) continue;
    const int64_t d = row.row.t_ns - ds.imu[g.node_imu[row.node]].t_ns;
    if (row.row.camera == 1) {
      // 20 ms after a visible row: on that row's node.
      EXPECT_NEAR(static_cast<double>(d), 20.0 * kMs, ImuPeriodNs(ds)) << "row " << r;
      ++shared;
    } else {
      // Visible rows, at 0 and +120 ms: each on its own node at its nearest sample.
      EXPECT_LE(std::abs(d), ImuPeriodNs(ds) / 2 + 1) << "row " << r;
      ++separate;
    }
  }
  EXPECT_GT(shared, 10);
  EXPECT_GT(separate, 20);
  // Nodes of VO rows are never closer than the merge distance.
  for (size_t k = 1; k < g.node_imu.size(); ++k) {
    if (g.node_rows[k].empty() || g.node_rows[k - 1].empty()) continue;
    EXPECT_GT(ds.imu[g.node_imu[k]].t_ns - ds.imu[g.node_imu[k - 1]].t_ns, 50 * kMs);
  }
}

// Both smoothers give every node a finite marginal covariance; returns the EKF run they start
// from.
filter::EkfRunResult ExpectFiniteMarginalsFromBothSmoothers(const io::AslDataset& ds) {
  const filter::EkfRunResult ekf = filter::RunEkf(ds, filter::EkfRunOptions());
  for (const SmootherResult& result : {RunBatchSmoother(ds, ekf, SmootherOptions()),
                                       RunWindowSmoother(ds, ekf, SmootherOptions())}) {
    EXPECT_EQ(result.node_covariances.size(), result.nodes.size()) << result.name;
    for (const Matrix15d& P : result.node_covariances) EXPECT_TRUE(P.allFinite()) << result.name;
  }
  return ekf;
}

TEST(SmootherGraph, EveryImuFactorSpansTwoIntervalsAtTheEndsAndAcrossAGap) {
  // Over a single IMU interval the preintegration covariance is singular, which had cost the
  // batch its sigma.csv ("rank-deficient") and the window its whole output when the last VO row
  // fell one sample before the end of the log. Three places made such a node pair: a row just
  // after the first state, the last row one sample before the last sample, and a row just after
  // an IMU gap (the sample after the gap follows the previous node directly).
  io::AslDataset ds = ShortDataset(12.0, 5);
  const int64_t period = ImuPeriodNs(ds);
  std::vector<ImuSample>& imu = ds.imu;
  // A 0.3 s IMU gap at 6 s, with a visible row 10 ms before the first sample after it.
  const int64_t gap_from = imu.front().t_ns + 6000 * kMs, gap_to = gap_from + 300 * kMs;
  imu.erase(
      std::remove_if(imu.begin(), imu.end(),
                     [&](const ImuSample& x) { return x.t_ns > gap_from && x.t_ns < gap_to; }),
      imu.end());
  std::vector<io::VoMeasurement>& vis = ds.vo[0];
  auto near = [&](int64_t t) {
    return *std::min_element(vis.begin(), vis.end(), [&](const auto& a, const auto& b) {
      return std::llabs(a.t_ns - t) < std::llabs(b.t_ns - t);
    });
  };
  io::VoMeasurement after_gap = near(gap_to);
  after_gap.t_ns = gap_to - 10 * kMs;
  // The IMU ends one sample after the last row's nearest sample.
  const int64_t last_row = std::max(ds.vo[0].back().t_ns, ds.vo[1].back().t_ns);
  while (imu.size() > 2 && imu[imu.size() - 2].t_ns > last_row + period / 2) imu.pop_back();
  // A row one sample after the first state.
  const size_t first = 40;
  io::VoMeasurement after_start = near(imu[first].t_ns);
  after_start.t_ns = imu[first + 1].t_ns;
  vis.push_back(after_gap);
  vis.push_back(after_start);
  std::sort(vis.begin(), vis.end(),
            [](const io::VoMeasurement& a, const io::VoMeasurement& b) { return a.t_ns < b.t_ns; });

  const SmootherGraph g = BuildGraph(ds, imu[first].t_ns, SmootherOptions());
  EXPECT_EQ(g.node_imu.front(), first);
  EXPECT_EQ(g.node_imu.back(), imu.size() - 1);
  for (size_t k = 1; k < g.node_imu.size(); ++k)
    EXPECT_GE(g.node_imu[k], g.node_imu[k - 1] + 2) << "nodes " << k - 1 << ", " << k;
  // Every row after the start is on a node within 50 ms of it, except one inside the gap (more
  // than 50 ms from every sample), which has no IMU to place it by.
  int accepted = 0, in_gap = 0;
  for (const VoRow& row : g.rows) {
    if (row.status == filter::VoStatus::kBeforeInit) continue;
    const bool inside_gap = row.row.t_ns > gap_from + 50 * kMs && row.row.t_ns < gap_to - 50 * kMs;
    if (inside_gap) {
      EXPECT_EQ(row.status, filter::VoStatus::kNoImu);
      ++in_gap;
      continue;
    }
    EXPECT_EQ(row.status, filter::VoStatus::kAccepted) << "row at " << row.row.t_ns;
    ++accepted;
    ASSERT_GE(row.node, 0);
    EXPECT_LE(std::llabs(row.row.t_ns - imu[g.node_imu[row.node]].t_ns), 50 * kMs);
  }
  EXPECT_GT(accepted, 20);
  std::printf("rows on nodes %d, inside the gap %d\n", accepted, in_gap);

  ExpectFiniteMarginalsFromBothSmoothers(ds);
}

TEST(SmootherGraph, TheGraphEndsAtTheLastRowsNodeWhenTheyCannotReachTheLastSample) {
  // A 230 ms IMU dropout just before the end, three samples after it, and a row 42 ms before the
  // first of them: its node is the second (the first directly follows the previous node), and the
  // last sample is one interval later but 52 ms after the row. Then the graph ends at the row's
  // node (the last sample is left out) instead of a one-interval factor to it.
  io::AslDataset ds = ShortDataset(12.0, 6);
  std::vector<ImuSample>& imu = ds.imu;
  const size_t k = imu.size() - 400;  // 2 s before the end
  const int64_t t_k = imu[k].t_ns;
  imu.resize(k + 1);
  for (int j = 0; j < 3; ++j) {
    ImuSample s = imu[k];
    s.t_ns = t_k + 230 * kMs + j * 5 * kMs;
    imu.push_back(s);
  }
  for (std::vector<io::VoMeasurement>& stream : ds.vo)
    stream.erase(std::remove_if(stream.begin(), stream.end(),
                                [&](const io::VoMeasurement& m) { return m.t_ns > t_k; }),
                 stream.end());
  io::VoMeasurement at_k = ds.vo[0].back(), late = ds.vo[0].back();
  at_k.t_ns = t_k;
  late.t_ns = t_k + 230 * kMs - 42 * kMs;
  ds.vo[0].push_back(at_k);
  ds.vo[0].push_back(late);
  if (ds.ground_truth) {
    std::vector<io::GroundTruthState>& gt = *ds.ground_truth;
    gt.erase(std::remove_if(gt.begin(), gt.end(),
                            [&](const io::GroundTruthState& x) { return x.t_ns > t_k; }),
             gt.end());
  }

  const SmootherGraph g = BuildGraph(ds, imu[40].t_ns, SmootherOptions());
  for (size_t j = 1; j < g.node_imu.size(); ++j)
    EXPECT_GE(g.node_imu[j], g.node_imu[j - 1] + 2) << "nodes " << j - 1 << ", " << j;
  EXPECT_EQ(g.node_imu.back(), k + 2);
  ASSERT_EQ(g.rows.back().row.t_ns, late.t_ns);
  EXPECT_EQ(g.rows.back().status, filter::VoStatus::kAccepted);
  EXPECT_EQ(g.rows.back().node, static_cast<int>(g.node_imu.size()) - 1);

  const filter::EkfRunResult ekf = ExpectFiniteMarginalsFromBothSmoothers(ds);

  // The EKF starting one sample before the end leaves nothing to smooth: refused, saying so.
  try {
    io::AslDataset tiny = ds;
    filter::EkfRunResult late_ekf = ekf;
    late_ekf.states.front().state.t_ns = imu[imu.size() - 2].t_ns;
    RunBatchSmoother(tiny, late_ekf, SmootherOptions());
    ADD_FAILURE() << "no error";
  } catch (const filter::EkfInputError& e) {
    EXPECT_NE(std::string(e.what()).find("fewer than three IMU samples"), std::string::npos)
        << e.what();
  }
}

TEST(SmootherGraph, RowsOfACameraWithoutSensorsSectionAreInvalid) {
  io::AslDataset ds = ShortDataset(10.0, 1);
  ds.sensors.cams[1].reset();
  const SmootherGraph g = BuildGraph(ds, ds.imu.front().t_ns, SmootherOptions());
  int thermal = 0;
  for (const VoRow& row : g.rows) {
    if (row.row.camera != 1) continue;
    ++thermal;
    EXPECT_EQ(row.status, filter::VoStatus::kRejectedInvalid);
    EXPECT_EQ(row.node, -1);
  }
  EXPECT_GT(thermal, 0);
}

// A SmootherResult from the EKF's states at the nodes (no solve needed to check the record).
TEST(SmootherGraph, RunRecordPassesThroughTheNodes) {
  const io::AslDataset ds = ShortDataset(15.0, 3);
  const filter::EkfRunResult ekf = filter::RunEkf(ds, filter::EkfRunOptions());
  SmootherResult result;
  result.name = "test smoother";
  result.graph = BuildGraph(ds, ekf.states.front().state.t_ns, SmootherOptions());
  result.rows = result.graph.rows;
  const std::vector<NodeBlocks> blocks = InitialNodesFromEkf(ekf, ds, result.graph);
  for (size_t k = 0; k < blocks.size(); ++k) {
    filter::NavState s = blocks[k].State(ds.imu[result.graph.node_imu[k]].t_ns);
    // Offsets a propagation alone would not produce, so that the record must bend to the nodes.
    s.p_T_I += Eigen::Vector3d(0.01, -0.02, 0.005) * static_cast<double>(k % 3);
    result.nodes.push_back(s);
    Vector15d sigma = Vector15d::Constant(0.01 * (1.0 + static_cast<double>(k % 4)));
    result.node_covariances.push_back(Matrix15d(sigma.cwiseAbs2().asDiagonal()));
  }
  const filter::EkfRunResult run = ToRunRecord(result, ds);
  const SmootherGraph& g = result.graph;
  EXPECT_EQ(run.filter_name, "test smoother");
  ASSERT_EQ(run.states.size(), ds.imu.size() - g.node_imu.front());
  for (size_t i = 0; i < run.states.size(); ++i)
    ASSERT_EQ(run.states[i].state.t_ns, ds.imu[g.node_imu.front() + i].t_ns);
  for (size_t k = 0; k < result.nodes.size(); ++k) {
    const filter::EkfStateRecord& rec = run.states[g.node_imu[k] - g.node_imu.front()];
    const filter::NavState& n = result.nodes[k];
    EXPECT_LT((rec.state.p_T_I - n.p_T_I).norm(), 1e-9) << "node " << k;
    EXPECT_LT((rec.state.v_T_I - n.v_T_I).norm(), 1e-9) << "node " << k;
    EXPECT_LT((rec.state.R_T_I.transpose() * n.R_T_I - Eigen::Matrix3d::Identity()).norm(), 1e-9);
    EXPECT_LT((rec.state.bias.b_g - n.bias.b_g).norm(), 1e-12);
    EXPECT_LT((rec.sigma - result.node_covariances[k].diagonal().cwiseSqrt()).norm(), 1e-12);
  }
  // Between nodes the sigmas lie between the nodes' sigmas (linear interpolation).
  for (size_t k = 0; k + 1 < result.nodes.size(); ++k) {
    const double a = std::sqrt(result.node_covariances[k](0, 0));
    const double b = std::sqrt(result.node_covariances[k + 1](0, 0));
    for (size_t n = g.node_imu[k]; n < g.node_imu[k + 1]; ++n) {
      const double s = run.states[n - g.node_imu.front()].sigma[0];
      EXPECT_GE(s, std::min(a, b) - 1e-15);
      EXPECT_LE(s, std::max(a, b) + 1e-15);
    }
  }
  // The nodes' covariances are the NEES samples; one update per row.
  ASSERT_EQ(run.covariances.size(), result.nodes.size());
  EXPECT_EQ(run.updates.size(), result.rows.size());
  EXPECT_EQ(run.counts.streams[0].rows + run.counts.streams[1].rows,
            static_cast<int>(result.rows.size()));
  EXPECT_EQ(run.counts.imu_before_init, static_cast<int>(g.node_imu.front()));
}

TEST(SmootherGraph, ZeroImuNoiseIsRefusedWithWhatToDo) {
  // sensors.yaml may say 0 (an ideal sensor; imu-noise gives it for a constant log); the EKF takes
  // it, the smoothers whiten by its inverse and must refuse it clearly instead of aborting.
  ScenarioOptions so;
  so.duration_s = 5.0;
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 3, so);
  const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
  EXPECT_NO_THROW(CheckSmootherInput(sim.dataset, ekf));
  sim.dataset.sensors.imu.gyroscope_random_walk = 0.0;
  try {
    CheckSmootherInput(sim.dataset, ekf);
    ADD_FAILURE() << "zero gyroscope_random_walk accepted";
  } catch (const filter::EkfInputError& e) {
    EXPECT_NE(std::string(e.what()).find("imu0.gyroscope_random_walk is 0"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("--mode ekf"), std::string::npos) << e.what();
  }
  EXPECT_THROW(RunBatchSmoother(sim.dataset, ekf, SmootherOptions()), filter::EkfInputError);
  EXPECT_THROW(RunWindowSmoother(sim.dataset, ekf, SmootherOptions()), filter::EkfInputError);
}

TEST(SmootherGraph, ImuGapLongerThanItBridgesIsRefused) {
  // The IMU powered down for 2 s mid-run: nothing links the states on its two sides, so the
  // smoothers say where and what to do instead of returning NaN.
  // The first sample after the gap is at 1700000026.995000000 s, which the message must give
  // exactly as in the CSV (through a double it printed 1700000026.995000124).
  ScenarioOptions so;
  so.duration_s = 8.0;
  so.t0_ns = 1700000020'995'000'000;
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 3, so);
  std::vector<ImuSample>& imu = sim.dataset.imu;
  const int64_t cut_from = imu.front().t_ns + 4'000'000'000, cut_to = cut_from + 2'000'000'000;
  const size_t after_gap_row =
      2 + static_cast<size_t>(std::count_if(imu.begin(), imu.end(), [&](const ImuSample& s) {
        return s.t_ns <= cut_from;
      }));  // the header is line 1
  imu.erase(
      std::remove_if(imu.begin(), imu.end(),
                     [&](const ImuSample& s) { return s.t_ns > cut_from && s.t_ns < cut_to; }),
      imu.end());
  const filter::EkfRunResult ekf = filter::RunEkf(sim.dataset, filter::EkfRunOptions());
  try {
    CheckSmootherInput(sim.dataset, ekf);
    ADD_FAILURE() << "a 2 s IMU gap accepted";
  } catch (const filter::EkfInputError& e) {
    EXPECT_NE(std::string(e.what()).find("no IMU samples for 2.000 s before t = "
                                         "1700000026.995000000 s (row " +
                                         std::to_string(after_gap_row) + ")"),
              std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find("Split the dataset"), std::string::npos) << e.what();
  }
}

TEST(CalibrationYaml, FloatsAreYamlFloatsAndRoundTripExactly) {
  // PyYAML (Kalibr) reads "1e-05" as a string and "0" as an integer: every number is written as
  // a float with a '.' and a signed exponent, shortest exact text; an unknown sigma is .nan.
  SmootherResult r;
  r.name = "batch smoother";
  r.T_I_C[1] = SE3d(Eigen::Quaterniond(Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitZ())),
                    Eigen::Vector3d(0.1, -0.02, 1e-5));
  r.extrinsic_estimated[1] = true;
  r.time_offset_estimated[1] = true;
  r.time_offset_s[1] = -0.0401234567891;
  r.time_offset_sigma_s[1] = 1e-5;
  r.calibration_sigma_available = true;
  r.T_I_C_covariance[1] = Matrix6d::Identity() * 1e-8;
  const std::string yaml = FormatCalibrationYaml(r);
  for (const char* expected :
       {"  - [1.0, 0.0, 0.0, 0.0]", "timeshift_cam_imu_s: -0.0401234567891", "1.0e-05]",
        "timeshift_sigma_s: 1.0e-05", "sigma_rotation_rad: [1.0e-04, 1.0e-04, 1.0e-04]",
        "timeshift_cam_imu_s: 0.0  #"})
    EXPECT_NE(yaml.find(expected), std::string::npos) << expected << "\n" << yaml;
  EXPECT_EQ(yaml.find(" 1e-"), std::string::npos) << yaml;
  r.calibration_sigma_available = false;  // the covariances failed
  const std::string unknown = FormatCalibrationYaml(r);
  EXPECT_NE(unknown.find("sigma_rotation_rad: [.nan, .nan, .nan]"), std::string::npos) << unknown;
}

TEST(SmootherOptions, ValidateNamesEveryBadOption) {
  EXPECT_EQ(SmootherOptions().Validate(), "");
  SmootherOptions o;
  o.gate_probability = 1.0;
  EXPECT_NE(o.Validate().find("gate_probability must be in (0, 1)"), std::string::npos);
  o = SmootherOptions();
  o.recheck_gate_probability = 1.0;
  EXPECT_NE(o.Validate().find("recheck_gate_probability must be in (0, 1)"), std::string::npos);
  o.recheck_gate_probability = o.gate_probability;  // the former rule: one gate throughout
  EXPECT_EQ(o.Validate(), "");
  o.gate_probability = 0.99999;  // above the re-check gate: allowed, the larger one applies
  EXPECT_EQ(o.Validate(), "");
  o.function_tolerance = 0.0;
  o.relinearise_gyro_bias = -1e-4;
  EXPECT_NE(o.Validate().find("function_tolerance must be positive"), std::string::npos);
  EXPECT_NE(o.Validate().find("relinearise_gyro_bias must be >= 0"), std::string::npos);
  o = SmootherOptions();
  o.window_size = 1;
  o.max_iterations = 0;
  const std::string why = o.Validate();
  EXPECT_NE(why.find("window_size"), std::string::npos) << why;
  EXPECT_NE(why.find("max_iterations"), std::string::npos) << why;
}

}  // namespace
}  // namespace dualspec::smoother
