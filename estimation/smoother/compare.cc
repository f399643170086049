#include "estimation/smoother/compare.h"

#include <glog/logging.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "estimation/io/numbers.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/smoother/smoother_run.h"

namespace dualspec::smoother {
namespace {

double WallSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::vector<io::StampedPose> Poses(const filter::EkfRunResult& run) {
  std::vector<io::StampedPose> poses;
  poses.reserve(run.states.size());
  for (const filter::EkfStateRecord& r : run.states)
    poses.push_back({r.state.t_ns, r.state.T_T_I()});
  return poses;
}

std::string Num(double x, const char* format = "%.6g") {
  if (!std::isfinite(x)) return "nan";
  char buf[48];
  std::snprintf(buf, sizeof(buf), format, x);
  return buf;
}

/// For metrics.csv: the shortest text that reads back exactly; "nan" where the figure needs
/// ground truth (pandas and numpy read it as missing).
std::string Exact(double x) { return std::isfinite(x) ? io::FormatDouble(x) : "nan"; }

struct Row {
  std::string mode;
  double ate_pos = NAN, ate_rot = NAN, rpe1 = NAN, rpe10 = NAN, nees = NAN, runtime = NAN;
  size_t nees_dof = 15;
};

std::vector<Row> Rows(const ComparisonResult& result) {
  std::vector<Row> rows;
  for (const ModeComparison& m : result.modes) {
    Row r;
    r.mode = m.mode;
    r.runtime = m.runtime_s;
    if (m.metrics) {
      r.ate_pos = m.metrics->ate.position_rms_m;
      r.ate_rot = m.metrics->ate.rotation_rms_deg;
      r.nees = m.metrics->nees.full.count > 0 ? m.metrics->nees.full.mean : NAN;
    }
    if (m.rpe_1s && m.rpe_1s->count > 0) r.rpe1 = m.rpe_1s->translation_rms_m;
    if (m.rpe_10s && m.rpe_10s->count > 0) r.rpe10 = m.rpe_10s->translation_rms_m;
    rows.push_back(r);
  }
  return rows;
}

}  // namespace

RpeResult ComputeRpe(const std::vector<io::StampedPose>& estimate,
                     const metrics::GroundTruthInterpolator& ground_truth, double dt_s) {
  RpeResult r;
  r.dt_s = dt_s;
  const int64_t dt_ns = static_cast<int64_t>(std::llround(dt_s * 1e9));
  const int64_t tolerance_ns = 5000000;  // one IMU period at 200 Hz
  double st = 0.0, sr = 0.0;
  size_t j = 0;
  for (size_t i = 0; i < estimate.size(); ++i) {
    const int64_t target = estimate[i].t_ns + dt_ns;
    while (j < estimate.size() && estimate[j].t_ns < target) ++j;
    if (j >= estimate.size()) break;
    if (estimate[j].t_ns - target > tolerance_ns) continue;
    if (!ground_truth.Covers(estimate[i].t_ns) || !ground_truth.Covers(estimate[j].t_ns)) continue;
    const SE3d gt_rel =
        ground_truth.At(estimate[i].t_ns).T_T_I.inverse() * ground_truth.At(estimate[j].t_ns).T_T_I;
    const SE3d est_rel = estimate[i].pose.inverse() * estimate[j].pose;
    const auto [angle, distance] = PoseDistance(gt_rel, est_rel);
    st += distance * distance;
    sr += angle * angle;
    ++r.count;
  }
  if (r.count > 0) {
    r.translation_rms_m = std::sqrt(st / r.count);
    r.rotation_rms_deg = std::sqrt(sr / r.count) * kRadToDeg;
  }
  return r;
}

ComparisonResult RunComparison(const io::AslDataset& dataset, const filter::EkfRunOptions& ekf,
                               const SmootherOptions& smoother) {
  ComparisonResult result;
  ModeComparison e;
  e.mode = "ekf";
  auto t0 = std::chrono::steady_clock::now();
  e.run = filter::RunEkf(dataset, ekf);
  e.runtime_s = WallSince(t0);
  for (const SmootherMode mode : {SmootherMode::kWindow, SmootherMode::kBatch}) {
    ModeComparison m;
    m.mode = mode == SmootherMode::kWindow ? "window" : "batch";
    t0 = std::chrono::steady_clock::now();
    m.run = RunSmootherMode(dataset, e.run, mode, smoother).record;
    m.runtime_s = WallSince(t0);
    result.modes.push_back(std::move(m));
  }
  result.modes.insert(result.modes.begin(), std::move(e));
  if (dataset.ground_truth && !dataset.ground_truth->empty()) {
    const metrics::GroundTruthInterpolator gt(*dataset.ground_truth);
    for (ModeComparison& m : result.modes) {
      m.metrics = filter::EvaluateRun(m.run, gt);
      const std::vector<io::StampedPose> poses = Poses(m.run);
      m.rpe_1s = ComputeRpe(poses, gt, 1.0);
      m.rpe_10s = ComputeRpe(poses, gt, 10.0);
    }
  }
  return result;
}

std::string FormatComparisonCsv(const ComparisonResult& result) {
  std::string s =
      "mode,ate_position_rms [m],ate_rotation_rms [deg],rpe_1s_translation_rms [m],"
      "rpe_10s_translation_rms [m],nees_full_mean,runtime [s]\n";
  for (const Row& r : Rows(result))
    s += r.mode + "," + Exact(r.ate_pos) + "," + Exact(r.ate_rot) + "," + Exact(r.rpe1) + "," +
         Exact(r.rpe10) + "," + Exact(r.nees) + "," + Exact(r.runtime) + "\n";
  return s;
}

std::string FormatComparisonMarkdown(const ComparisonResult& result) {
  const auto cell = [](double x, const char* f) {
    return std::isfinite(x) ? Num(x, f) : std::string("n/a");
  };
  std::string s =
      "| mode | ATE position RMS [m] | ATE rotation RMS [deg] | RPE 1 s [m] | RPE 10 s [m] | "
      "NEES (15 dof) | runtime [s] |\n|---|---|---|---|---|---|---|\n";
  for (const Row& r : Rows(result))
    s += "| " + r.mode + " | " + cell(r.ate_pos, "%.4f") + " | " + cell(r.ate_rot, "%.3f") + " | " +
         cell(r.rpe1, "%.4f") + " | " + cell(r.rpe10, "%.4f") + " | " + cell(r.nees, "%.2f") +
         " | " + cell(r.runtime, "%.3f") + " |\n";
  return s;
}

std::string ComparisonReportJson(const ComparisonResult& result, const io::AslDataset& dataset) {
  std::ostringstream j;
  j.precision(9);
  const bool has_gt = dataset.ground_truth && !dataset.ground_truth->empty();
  std::optional<metrics::GroundTruthInterpolator> gt;
  if (has_gt) gt.emplace(*dataset.ground_truth);
  const int64_t t0 = dataset.imu.empty() ? 0 : dataset.imu.front().t_ns;
  const auto sec = [t0](int64_t t) { return 1e-9 * static_cast<double>(t - t0); };
  const auto num = [](double x) { return std::isfinite(x) ? Num(x, "%.9g") : std::string("null"); };
  j << "{\"has_ground_truth\": " << (has_gt ? "true" : "false") << ", \"modes\": [";
  for (size_t m = 0; m < result.modes.size(); ++m) {
    const ModeComparison& mc = result.modes[m];
    j << (m ? ", " : "") << "{\"name\": \"" << mc.mode << "\", \"t\": [";
    std::ostringstream p, s, g;
    int64_t last = 0;
    bool first = true;
    for (const filter::EkfStateRecord& r : mc.run.states) {
      if (!first && r.state.t_ns - last < 100000000) continue;  // 10 Hz
      last = r.state.t_ns;
      const std::string sep = first ? "" : ", ";
      first = false;
      j << sep << num(sec(r.state.t_ns));
      p << sep << "[" << num(r.state.p_T_I.x()) << ", " << num(r.state.p_T_I.y()) << ", "
        << num(r.state.p_T_I.z()) << "]";
      const double sx = r.sigma.size() >= 6 ? r.sigma[3] : NAN;
      const double sy = r.sigma.size() >= 6 ? r.sigma[4] : NAN;
      const double sz = r.sigma.size() >= 6 ? r.sigma[5] : NAN;
      s << sep << "[" << num(sx) << ", " << num(sy) << ", " << num(sz) << "]";
      if (gt && gt->Covers(r.state.t_ns)) {
        const Eigen::Vector3d q = gt->At(r.state.t_ns).T_T_I.translation();
        g << sep << "[" << num(q.x()) << ", " << num(q.y()) << ", " << num(q.z()) << "]";
      } else {
        g << sep << "null";
      }
    }
    j << "], \"position\": [" << p.str() << "], \"sigma_position\": [" << s.str()
      << "], \"ground_truth\": [" << g.str() << "], \"vo_accepted\": [";
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      j << (c ? ", " : "") << "[";
      bool f = true;
      for (const filter::VoUpdateResult& u : mc.run.updates) {
        if (u.stream != c || u.status != filter::VoStatus::kAccepted) continue;
        j << (f ? "" : ", ") << num(sec(u.t_ns));
        f = false;
      }
      j << "]";
    }
    j << "]}";
  }
  j << "], \"table_markdown\": \"";
  for (char c : FormatComparisonMarkdown(result)) {
    if (c == '\n')
      j << "\\n";
    else if (c == '"')
      j << "\\\"";
    else if (c == '\\')
      j << "\\\\";
    else
      j << c;
  }
  j << "\", \"rows\": [";
  const std::vector<Row> rows = Rows(result);
  for (size_t r = 0; r < rows.size(); ++r)
    j << (r ? ", " : "") << "{\"mode\": \"" << rows[r].mode
      << "\", \"ate_position_m\": " << num(rows[r].ate_pos)
      << ", \"ate_rotation_deg\": " << num(rows[r].ate_rot)
      << ", \"rpe_1s_m\": " << num(rows[r].rpe1) << ", \"rpe_10s_m\": " << num(rows[r].rpe10)
      << ", \"nees\": " << num(rows[r].nees) << ", \"runtime_s\": " << num(rows[r].runtime) << "}";
  j << "]}\n";
  return j.str();
}

}  // namespace dualspec::smoother
