#include "estimation/smoother/smoother_graph.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>
#include <utility>

#include "estimation/io/numbers.h"
#include "estimation/models/geometry/angles.h"

namespace dualspec::smoother {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool IsPositiveFinite(double x) { return std::isfinite(x) && x > 0.0; }

// Over one IMU interval the preintegrated position error is exactly half the interval times the
// velocity error (the same two samples' noise drives both): the factor's covariance is singular.
// Two intervals give a full-rank one.
constexpr size_t kMinImuIntervalsPerFactor = 2;
// VoPoseResidual's constant-rate step from the node's sample holds over ~50 ms (docs/smoother.md).
constexpr int64_t kMaxRowToNodeNs = 50'000'000;

// Index of the IMU sample nearest to t_ns (imu non-empty, sorted).
size_t NearestImu(const std::vector<ImuSample>& imu, int64_t t_ns) {
  const auto it = std::lower_bound(imu.begin(), imu.end(), t_ns,
                                   [](const ImuSample& s, int64_t t) { return s.t_ns < t; });
  if (it == imu.end()) return imu.size() - 1;
  const size_t i = static_cast<size_t>(it - imu.begin());
  if (i > 0 && t_ns - imu[i - 1].t_ns < it->t_ns - t_ns) return i - 1;
  return i;
}

}  // namespace

std::string SmootherOptions::Validate() const {
  std::ostringstream why;
  const struct {
    const char* name;
    double value;
  } positive[] = {{"max_node_interval_s", max_node_interval_s},
                  {"extrinsic_rotation_sigma", extrinsic_rotation_sigma},
                  {"extrinsic_position_sigma", extrinsic_position_sigma},
                  {"time_offset_sigma", time_offset_sigma},
                  {"prior_attitude_sigma", prior_attitude_sigma},
                  {"prior_position_sigma", prior_position_sigma},
                  {"prior_velocity_sigma", prior_velocity_sigma},
                  {"prior_gyro_bias_sigma", prior_gyro_bias_sigma},
                  {"prior_accel_bias_sigma", prior_accel_bias_sigma},
                  {"function_tolerance", function_tolerance},
                  {"parameter_tolerance", parameter_tolerance}};
  for (const auto& p : positive)
    if (!IsPositiveFinite(p.value)) why << p.name << " must be positive (got " << p.value << "); ";
  for (const auto& p :
       {std::pair<const char*, double>{"relinearise_gyro_bias", relinearise_gyro_bias},
        {"relinearise_accel_bias", relinearise_accel_bias}})
    if (!(std::isfinite(p.second) && p.second >= 0.0))
      why << p.first << " must be >= 0 (got " << p.second << "); ";
  if (!(std::isfinite(min_node_separation_s) && min_node_separation_s >= 0.0 &&
        min_node_separation_s < max_node_interval_s))
    why << "min_node_separation_s must be in [0, max_node_interval_s); ";
  if (!(gate_probability > 0.0 && gate_probability < 1.0))
    why << "gate_probability must be in (0, 1); ";
  if (!(recheck_gate_probability > 0.0 && recheck_gate_probability < 1.0))
    why << "recheck_gate_probability must be in (0, 1); ";
  if (max_iterations < 1) why << "max_iterations must be >= 1; ";
  if (num_threads < 1) why << "num_threads must be >= 1; ";
  if (window_size < 2) why << "window_size must be >= 2; ";
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

void CheckSmootherInput(const io::AslDataset& dataset, const filter::EkfRunResult& ekf) {
  if (dataset.imu.empty())
    throw filter::EkfInputError(
        "no IMU samples (imu0/data.csv is empty or missing): the smoothers need the IMU");
  if (ekf.states.empty())
    throw filter::EkfInputError("the EKF produced no state to initialise the smoother from");
  for (const ImuNoiseParams::NamedFigure& figure : dataset.sensors.imu.Figures()) {
    if (!(figure.value > 0.0)) {
      throw filter::EkfInputError(
          std::string("sensors.yaml: imu0.") + figure.name +
          " is 0; the window and batch smoothers weight the IMU by the inverse of its noise. "
          "Write the sensor's figure (or a small positive value), or use --mode ekf");
    }
  }
  const int64_t t_start_ns = ekf.states.front().state.t_ns;
  const int64_t max_gap_ns = static_cast<int64_t>(kMaxBridgedImuGapS * 1e9);
  for (size_t n = 1; n < dataset.imu.size(); ++n) {
    const int64_t gap = dataset.imu[n].t_ns - dataset.imu[n - 1].t_ns;
    if (dataset.imu[n - 1].t_ns >= t_start_ns && gap > max_gap_ns) {  // after the start
      // The row's time exactly as in the file (through a double it would be off by up to
      // ~0.1 us at 1.7e9 s, and could not be found by grepping the CSV).
      throw filter::EkfInputError(
          "imu0/data.csv: no IMU samples for " +
          io::FormatFixed(1e-9 * static_cast<double>(gap), 3) +
          " s before t = " + io::FormatNanosecondsAsSeconds(dataset.imu[n].t_ns) + " s (row " +
          std::to_string(n + 2) + "); the window and batch smoothers bridge at most " +
          io::FormatFixed(kMaxBridgedImuGapS, 1) +
          " s. Split the dataset at the gap, or use --mode ekf");
    }
  }
}

SmootherGraph BuildGraph(const io::AslDataset& dataset, int64_t t_start_ns,
                         const SmootherOptions& options) {
  CHECK(!dataset.imu.empty());
  const std::vector<ImuSample>& imu = dataset.imu;
  SmootherGraph g;
  for (int c = 0; c < io::kDatasetCameras; ++c)
    for (const io::VoMeasurement& m : dataset.vo[c]) g.rows.push_back({m, -1, {}, kNaN});
  std::stable_sort(g.rows.begin(), g.rows.end(),
                   [](const VoRow& a, const VoRow& b) { return a.row.t_ns < b.row.t_ns; });
  const size_t first = static_cast<size_t>(
      std::lower_bound(imu.begin(), imu.end(), t_start_ns,
                       [](const ImuSample& s, int64_t t) { return s.t_ns < t; }) -
      imu.begin());
  const int64_t min_sep_ns =
      static_cast<int64_t>(std::llround(options.min_node_separation_s * 1e9));
  const int64_t max_gap_ns = static_cast<int64_t>(std::llround(options.max_node_interval_s * 1e9));

  // Nodes at VO rows; the first state's node comes first, so that rows just after it share it.
  // Consecutive nodes are at least kMinImuIntervalsPerFactor IMU intervals apart, and a row is
  // at most `reach` from its node's sample (VoPoseResidual steps the node to the row's instant
  // with the rates of that one sample).
  const int64_t reach_ns = std::max(min_sep_ns, kMaxRowToNodeNs);
  std::vector<size_t> vo_nodes;
  if (first < imu.size()) vo_nodes.push_back(first);
  std::vector<int> row_node(g.rows.size(), -1);
  for (size_t r = 0; r < g.rows.size(); ++r) {
    VoRow& row = g.rows[r];
    const io::VoMeasurement& m = row.row;
    if (first >= imu.size() || m.t_ns < t_start_ns) {
      row.status = filter::VoStatus::kBeforeInit;
      continue;
    }
    if (m.t_ns < imu.front().t_ns || m.t_ns > imu.back().t_ns) {
      row.status = filter::VoStatus::kNoImu;
      continue;
    }
    if (m.camera < 0 || m.camera >= io::kDatasetCameras || !dataset.sensors.cams[m.camera] ||
        !m.T_T_C.translation().allFinite() || !m.T_T_C.rotation().coeffs().allFinite()) {
      row.status = filter::VoStatus::kRejectedInvalid;
      continue;
    }
    size_t n = std::max(first, NearestImu(imu, m.t_ns));
    const size_t prev = vo_nodes.back();
    const int last_node = static_cast<int>(vo_nodes.size()) - 1;
    if (n <= prev || m.t_ns - imu[prev].t_ns <= min_sep_ns) {
      row.status = filter::VoStatus::kAccepted;
      row_node[r] = last_node;
      continue;
    }
    if (n < prev + kMinImuIntervalsPerFactor) {
      // The row's sample follows the previous node's directly: after an IMU gap (or with a merge
      // distance under one IMU period). One sample later, if the row reaches it; else the
      // previous node; else no sample it reaches can carry a node of its own.
      n = prev + kMinImuIntervalsPerFactor;
      if (n >= imu.size() || imu[n].t_ns - m.t_ns > reach_ns) {
        if (m.t_ns - imu[prev].t_ns <= reach_ns) {
          row.status = filter::VoStatus::kAccepted;
          row_node[r] = last_node;
        } else {
          row.status = filter::VoStatus::kNoImu;
        }
        continue;
      }
    }
    if (std::llabs(m.t_ns - imu[n].t_ns) > reach_ns) {
      row.status = filter::VoStatus::kNoImu;  // inside an IMU gap: no sample near its instant
      continue;
    }
    row.status = filter::VoStatus::kAccepted;
    vo_nodes.push_back(n);
    row_node[r] = last_node + 1;
  }
  if (first >= imu.size()) return g;
  // The last node is the last sample, unless that follows the last VO node (or the first state)
  // by fewer intervals than a factor needs: then the VO node moves there when its rows still reach
  // it (they are then up to `reach` before their node), else the graph ends at that node and the
  // last sample is left out of the smoothed trajectory.
  size_t last_sample = imu.size() - 1;
  if (last_sample > vo_nodes.back() && last_sample < vo_nodes.back() + kMinImuIntervalsPerFactor) {
    bool rows_reach = vo_nodes.size() > 1;  // the first state's node stays where the EKF starts
    for (size_t r = 0; r < g.rows.size() && rows_reach; ++r)
      if (row_node[r] == static_cast<int>(vo_nodes.size()) - 1)
        rows_reach = imu[last_sample].t_ns - g.rows[r].row.t_ns <= reach_ns;
    if (rows_reach)
      vo_nodes.back() = last_sample;
    else
      last_sample = vo_nodes.back();
  }

  // All nodes: the VO nodes (the first state's included), and fill-ins where the gap is too
  // long, up to the last sample (as above).
  std::vector<size_t> anchors = vo_nodes;
  if (last_sample > anchors.back()) anchors.push_back(last_sample);
  g.node_imu.push_back(anchors[0]);
  for (size_t a = 1; a < anchors.size(); ++a) {
    const size_t from = anchors[a - 1];
    const size_t to = anchors[a];
    const int64_t gap = imu[to].t_ns - imu[from].t_ns;
    const int extra =
        gap > max_gap_ns ? static_cast<int>((gap + max_gap_ns - 1) / max_gap_ns) - 1 : 0;
    for (int e = 1; e <= extra; ++e) {
      const int64_t t = imu[from].t_ns + gap * e / (extra + 1);
      const size_t n = NearestImu(imu, t);
      if (n >= g.node_imu.back() + kMinImuIntervalsPerFactor && n + kMinImuIntervalsPerFactor <= to)
        g.node_imu.push_back(n);
    }
    g.node_imu.push_back(to);
  }
  // Map VO nodes to node indices.
  std::vector<int> vo_node_index(vo_nodes.size());
  for (size_t v = 0; v < vo_nodes.size(); ++v) {
    const auto it = std::lower_bound(g.node_imu.begin(), g.node_imu.end(), vo_nodes[v]);
    CHECK(it != g.node_imu.end() && *it == vo_nodes[v]);
    vo_node_index[v] = static_cast<int>(it - g.node_imu.begin());
  }
  g.node_rows.assign(g.node_imu.size(), {});
  for (size_t r = 0; r < g.rows.size(); ++r) {
    if (row_node[r] < 0) continue;
    g.rows[r].node = vo_node_index[row_node[r]];
    g.node_rows[g.rows[r].node].push_back(static_cast<int>(r));
  }
  return g;
}

filter::NavState NodeBlocks::State(int64_t t_ns) const {
  filter::NavState s;
  s.t_ns = t_ns;
  s.R_T_I = PoseBlockRotation(pose.data()).normalized().toRotationMatrix();
  s.p_T_I = PoseBlockTranslation(pose.data());
  s.v_T_I = Eigen::Vector3d(speed_bias[0], speed_bias[1], speed_bias[2]);
  s.bias.b_g = Eigen::Vector3d(speed_bias[3], speed_bias[4], speed_bias[5]);
  s.bias.b_a = Eigen::Vector3d(speed_bias[6], speed_bias[7], speed_bias[8]);
  return s;
}

void NodeBlocks::Set(const filter::NavState& s) {
  PoseToBlock(SE3d(s.R_T_I, s.p_T_I), pose.data());
  for (int k = 0; k < 3; ++k) {
    speed_bias[k] = s.v_T_I[k];
    speed_bias[3 + k] = s.bias.b_g[k];
    speed_bias[6 + k] = s.bias.b_a[k];
  }
}

std::vector<NodeBlocks> InitialNodesFromEkf(const filter::EkfRunResult& ekf,
                                            const io::AslDataset& dataset,
                                            const SmootherGraph& graph) {
  CHECK(!ekf.states.empty());
  std::vector<NodeBlocks> nodes(graph.node_imu.size());
  for (size_t k = 0; k < nodes.size(); ++k) {
    const int64_t t = dataset.imu[graph.node_imu[k]].t_ns;
    auto it = std::lower_bound(
        ekf.states.begin(), ekf.states.end(), t,
        [](const filter::EkfStateRecord& r, int64_t tt) { return r.state.t_ns < tt; });
    if (it == ekf.states.end()) --it;
    if (it != ekf.states.begin() && it->state.t_ns > t &&
        t - std::prev(it)->state.t_ns < it->state.t_ns - t)
      --it;
    nodes[k].Set(it->state);
  }
  return nodes;
}

PreintegratedImu PreintegrateInterval(const io::AslDataset& dataset, const SmootherGraph& graph,
                                      int k, const ImuBias& bias) {
  PreintegratedImu pim(dataset.sensors.Preintegration(), bias);
  for (size_t n = graph.node_imu[k]; n <= graph.node_imu[k + 1]; ++n)
    CHECK(pim.Add(dataset.imu[n]));
  return pim;
}

ceres::CostFunction* MakeVoResidual(const io::AslDataset& dataset, const SmootherGraph& graph,
                                    int r, const NodeBlocks& node_initial) {
  const VoRow& row = graph.rows[r];
  const io::CameraSensorConfig& cam = *dataset.sensors.cams[row.row.camera];
  const ImuSample& imu = dataset.imu[graph.node_imu[row.node]];
  VoPoseResidual::Measurement m;
  m.T_T_C = row.row.T_T_C;
  m.row_minus_node_s = 1e-9 * static_cast<double>(row.row.t_ns - imu.t_ns);
  m.gyro = imu.gyro;
  m.accel = imu.accel;
  m.gravity_T = dataset.sensors.gravity_T;
  m.sigma_rotation = cam.vo_sigma_rotation;
  const SE3d T_T_C_pred = PoseFromBlock(node_initial.pose.data()) * cam.T_I_C;
  m.sigma_position = cam.VoSigmaPosition(T_T_C_pred.translation().norm());
  return VoPoseResidual::Create(m);
}

ceres::CostFunction* MakeFirstStatePrior(const NodeBlocks& initial, const SmootherOptions& o) {
  Vector15d sigma;
  sigma << Eigen::Vector3d::Constant(o.prior_attitude_sigma),
      Eigen::Vector3d::Constant(o.prior_position_sigma),
      Eigen::Vector3d::Constant(o.prior_velocity_sigma),
      Eigen::Vector3d::Constant(o.prior_gyro_bias_sigma),
      Eigen::Vector3d::Constant(o.prior_accel_bias_sigma);
  const Matrix15d cov = sigma.cwiseAbs2().asDiagonal();
  return StatePriorResidual::Create(PoseFromBlock(initial.pose.data()), Vector9d::Zero(), cov);
}

filter::EkfRunResult ToRunRecord(const SmootherResult& result, const io::AslDataset& dataset) {
  filter::EkfRunResult run;
  run.filter_name = result.name;
  run.error_dim = filter::kFullErrorDim;
  run.warnings = result.warnings;
  const SmootherGraph& g = result.graph;
  const size_t num_nodes = result.nodes.size();
  const bool have_cov = result.node_covariances.size() == num_nodes;
  std::vector<Vector15d> node_sigma(num_nodes, Vector15d::Constant(kNaN));
  if (have_cov)
    for (size_t k = 0; k < num_nodes; ++k)
      node_sigma[k] = result.node_covariances[k].diagonal().cwiseMax(0.0).cwiseSqrt();
  if (num_nodes > 0) {
    run.states.reserve(g.node_imu.back() - g.node_imu.front() + 1);
    const PreintegrationParams params = dataset.sensors.Preintegration();
    for (size_t k = 0; k + 1 < num_nodes; ++k) {
      const filter::NavState& a = result.nodes[k];
      const filter::NavState& b = result.nodes[k + 1];
      PreintegratedImu pim(params, a.bias);
      ImuNavState start;
      start.R_T_I = a.R_T_I;
      start.p_T_I = a.p_T_I;
      start.v_T_I = a.v_T_I;
      // Predictions at every sample of the interval, then the mismatch at b spread linearly.
      std::vector<ImuNavState> pred;
      pred.reserve(g.node_imu[k + 1] - g.node_imu[k] + 1);
      for (size_t n = g.node_imu[k]; n <= g.node_imu[k + 1]; ++n) {
        pim.Add(dataset.imu[n]);
        pred.push_back(pim.Predict(start));
      }
      const ImuNavState& end = pred.back();
      const Eigen::Vector3d d_theta = LogSO3<double>(end.R_T_I.transpose() * b.R_T_I);
      const Eigen::Vector3d d_p = b.p_T_I - end.p_T_I;
      const Eigen::Vector3d d_v = b.v_T_I - end.v_T_I;
      const double span = static_cast<double>(b.t_ns - a.t_ns);
      for (size_t i = 0; i + 1 < pred.size(); ++i) {
        const int64_t t = dataset.imu[g.node_imu[k] + i].t_ns;
        const double w = static_cast<double>(t - a.t_ns) / span;
        filter::EkfStateRecord rec;
        rec.state.t_ns = t;
        rec.state.R_T_I = pred[i].R_T_I * ExpSO3<double>(Eigen::Vector3d(w * d_theta));
        rec.state.p_T_I = pred[i].p_T_I + w * d_p;
        rec.state.v_T_I = pred[i].v_T_I + w * d_v;
        rec.state.bias.b_g = (1.0 - w) * a.bias.b_g + w * b.bias.b_g;
        rec.state.bias.b_a = (1.0 - w) * a.bias.b_a + w * b.bias.b_a;
        rec.sigma = (1.0 - w) * node_sigma[k] + w * node_sigma[k + 1];
        run.states.push_back(std::move(rec));
      }
    }
    filter::EkfStateRecord last;
    last.state = result.nodes.back();
    last.sigma = node_sigma.back();
    run.states.push_back(std::move(last));
    if (have_cov)
      for (size_t k = 0; k < num_nodes; ++k)
        run.covariances.push_back({result.nodes[k], result.node_covariances[k]});
  }
  run.counts.imu_samples = static_cast<int>(dataset.imu.size());
  run.counts.imu_propagated = static_cast<int>(run.states.size());
  run.counts.imu_before_init =
      num_nodes > 0 ? static_cast<int>(g.node_imu.front()) : static_cast<int>(dataset.imu.size());
  run.counts.initialisations = num_nodes > 0 ? 1 : 0;
  run.counts.warnings = static_cast<int>(result.warnings.size());
  for (const VoRow& r : result.rows) {
    run.updates.push_back({r.row.t_ns, r.row.camera, r.status, r.chi2});
    filter::EkfStreamCounts& c = run.counts.streams[r.row.camera];
    ++c.rows;
    switch (r.status) {
      case filter::VoStatus::kAccepted:
        ++c.accepted;
        break;
      case filter::VoStatus::kRejectedGate:
        ++c.rejected_gate;
        break;
      case filter::VoStatus::kBeforeInit:
        ++c.before_init;
        break;
      case filter::VoStatus::kNoImu:
        ++c.no_imu;
        break;
      default:
        ++c.rejected_invalid;
        break;
    }
  }
  return run;
}

namespace {

// 1-sigmas of camera c's calibration: [rotation rad x3, position m x3, time offset s]; zero for
// what was held, NaN for what was estimated without a covariance.
Eigen::Matrix<double, 7, 1> CalibrationSigmas(const SmootherResult& r, int c) {
  Eigen::Matrix<double, 7, 1> s = Eigen::Matrix<double, 7, 1>::Zero();
  const double nan = std::numeric_limits<double>::quiet_NaN();
  if (r.extrinsic_estimated[c]) {
    s.head<6>() = r.calibration_sigma_available
                      ? Vector6d(r.T_I_C_covariance[c].diagonal().cwiseMax(0.0).cwiseSqrt())
                      : Vector6d::Constant(nan);
  }
  if (r.time_offset_estimated[c])
    s[6] = r.calibration_sigma_available ? r.time_offset_sigma_s[c] : nan;
  return s;
}

// Floats as YAML 1.1 readers (PyYAML, Kalibr) see floats, exactly, ".nan" for an unknown sigma.
std::string YamlNumber(double v) { return io::FormatYamlDouble(v); }

}  // namespace

std::string FormatCalibrationYaml(const SmootherResult& result) {
  std::ostringstream out;
  out << "# " << result.name
      << ": camera-IMU calibration as used (estimated: with 1-sigma; otherwise sensors.yaml)\n";
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const Eigen::Matrix<double, 7, 1> s = CalibrationSigmas(result, c);
    out << "cam" << c << ":\n";
    out << "  T_imu_cam_estimated: " << (result.extrinsic_estimated[c] ? "true" : "false") << "\n";
    out << "  T_imu_cam:\n";
    const Eigen::Matrix4d M = result.T_I_C[c].Matrix();
    for (int i = 0; i < 4; ++i)
      out << "  - [" << YamlNumber(M(i, 0)) << ", " << YamlNumber(M(i, 1)) << ", "
          << YamlNumber(M(i, 2)) << ", " << YamlNumber(M(i, 3)) << "]\n";
    out << "  sigma_rotation_rad: [" << YamlNumber(s[0]) << ", " << YamlNumber(s[1]) << ", "
        << YamlNumber(s[2]) << "]\n";
    out << "  sigma_position_m: [" << YamlNumber(s[3]) << ", " << YamlNumber(s[4]) << ", "
        << YamlNumber(s[5]) << "]\n";
    out << "  time_offset_estimated: " << (result.time_offset_estimated[c] ? "true" : "false")
        << "\n";
    out << "  timeshift_cam_imu_s: " << YamlNumber(result.time_offset_s[c])
        << "  # t_imu = t_cam + timeshift\n";
    out << "  timeshift_sigma_s: " << YamlNumber(s[6]) << "\n";
  }
  return out.str();
}

std::string SummarizeCalibration(const SmootherResult& result) {
  std::string text;
  char line[256];
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const Eigen::Matrix<double, 7, 1> s = CalibrationSigmas(result, c);
    if (result.extrinsic_estimated[c]) {
      const Eigen::Vector3d p = result.T_I_C[c].translation();
      std::snprintf(line, sizeof(line),
                    "  T_I_C%d estimated: p [%.4f %.4f %.4f] m (1-sigma %.2f %.2f %.2f mm), "
                    "rotation 1-sigma %.3f %.3f %.3f deg\n",
                    c, p.x(), p.y(), p.z(), 1e3 * s[3], 1e3 * s[4], 1e3 * s[5], kRadToDeg * s[0],
                    kRadToDeg * s[1], kRadToDeg * s[2]);
      text += line;
    }
    if (result.time_offset_estimated[c]) {
      std::snprintf(line, sizeof(line),
                    "  time offset cam%d: %.2f ms (1-sigma %.2f ms), t_imu = t_cam + offset\n", c,
                    1e3 * result.time_offset_s[c], 1e3 * s[6]);
      text += line;
    }
  }
  if (!text.empty() && !result.calibration_sigma_available)
    text += "  (no 1-sigma: the marginal covariances were not computed; see the warnings)\n";
  return text;
}

bool ParseCameraList(const std::string& text, std::array<bool, io::kDatasetCameras>* cameras,
                     std::string* problem) {
  cameras->fill(false);
  if (text.empty()) return true;
  size_t start = 0;
  while (true) {
    const size_t comma = text.find(',', start);
    const std::string name =
        text.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    bool known = false;
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (name == "cam" + std::to_string(c)) (*cameras)[c] = known = true;
    }
    if (!known) {
      *problem = "unknown camera '" + name + "' (cam0 or cam1, comma-separated)";
      return false;
    }
    if (comma == std::string::npos) return true;
    start = comma + 1;
  }
}

}  // namespace dualspec::smoother
