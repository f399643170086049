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
#include <optional>
#include <sstream>
#include <stdexcept>

#include "estimation/io/json_writer.h"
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
  const bool has_gt = dataset.ground_truth && !dataset.ground_truth->empty();
  std::optional<metrics::GroundTruthInterpolator> gt;
  if (has_gt) gt.emplace(*dataset.ground_truth);
  const int64_t t0 = dataset.imu.empty() ? 0 : dataset.imu.front().t_ns;
  const auto sec = [t0](int64_t t) { return 1e-9 * static_cast<double>(t - t0); };
  const auto vector3 = [](io::JsonWriter* j, const Eigen::Vector3d& v) {
    j->Numbers({v.x(), v.y(), v.z()});
  };
  io::JsonWriter j;
  j.Begin('{').Key("has_ground_truth").Bool(has_gt).Key("modes").Begin('[');
  for (const ModeComparison& mc : result.modes) {
    // The states at 10 Hz: enough for the plots.
    std::vector<const filter::EkfStateRecord*> shown;
    for (const filter::EkfStateRecord& r : mc.run.states)
      if (shown.empty() || r.state.t_ns - shown.back()->state.t_ns >= 100000000)
        shown.push_back(&r);
    j.Begin('{').Key("name").String(mc.mode).Key("t").Begin('[');
    for (const filter::EkfStateRecord* r : shown) j.Number(sec(r->state.t_ns));
    j.End(']').Key("position").Begin('[');
    for (const filter::EkfStateRecord* r : shown) vector3(&j, r->state.p_T_I);
    j.End(']').Key("sigma_position").Begin('[');
    for (const filter::EkfStateRecord* r : shown)
      vector3(&j, r->sigma.size() >= 6 ? Eigen::Vector3d(r->sigma.segment<3>(3))
                                       : Eigen::Vector3d::Constant(NAN));
    j.End(']').Key("ground_truth").Begin('[');
    for (const filter::EkfStateRecord* r : shown) {
      if (gt && gt->Covers(r->state.t_ns))
        vector3(&j, gt->At(r->state.t_ns).T_T_I.translation());
      else
        j.Null();
    }
    j.End(']').Key("vo_accepted").Begin('[');
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      j.Begin('[');
      for (const filter::VoUpdateResult& u : mc.run.updates)
        if (u.stream == c && u.status == filter::VoStatus::kAccepted) j.Number(sec(u.t_ns));
      j.End(']');
    }
    j.End(']').End('}');
  }
  j.End(']').Key("table_markdown").String(FormatComparisonMarkdown(result)).Key("rows").Begin('[');
  for (const Row& r : Rows(result)) {
    j.Begin('{').Key("mode").String(r.mode);
    j.Key("ate_position_m").Number(r.ate_pos).Key("ate_rotation_deg").Number(r.ate_rot);
    j.Key("rpe_1s_m").Number(r.rpe1).Key("rpe_10s_m").Number(r.rpe10);
    j.Key("nees").Number(r.nees).Key("runtime_s").Number(r.runtime).End('}');
  }
  j.End(']').End('}');
  return j.str() + "\n";
}

}  // namespace dualspec::smoother
