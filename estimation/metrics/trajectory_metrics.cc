#include "estimation/metrics/trajectory_metrics.h"

#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "estimation/filter/chi_square.h"
#include "estimation/io/numbers.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::metrics {
namespace {

double SafeRms(double sum_sq, size_t n) { return n == 0 ? 0.0 : std::sqrt(sum_sq / n); }

struct NeesAccumulator {
  int dof = 0;
  size_t count = 0;
  double sum = 0.0;
  size_t inside = 0;
  double lo = 0.0, hi = 0.0;

  explicit NeesAccumulator(int d) : dof(d) {
    lo = filter::ChiSquareQuantile(0.025, d);
    hi = filter::ChiSquareQuantile(0.975, d);
  }
  void Add(double nees) {
    ++count;
    sum += nees;
    if (nees >= lo && nees <= hi) ++inside;
  }
  NeesStats Stats() const {
    NeesStats s;
    s.dof = dof;
    s.count = count;
    s.mean = count == 0 ? 0.0 : sum / count;
    s.fraction_in_95 = count == 0 ? 0.0 : static_cast<double>(inside) / count;
    return s;
  }
};

}  // namespace

GroundTruthInterpolator::GroundTruthInterpolator(std::vector<io::GroundTruthState> states)
    : states_(std::move(states)) {
  for (size_t k = 1; k < states_.size(); ++k)
    CHECK_GT(states_[k].t_ns, states_[k - 1].t_ns) << "ground truth not strictly increasing";
}

bool GroundTruthInterpolator::Covers(int64_t t_ns) const {
  return !states_.empty() && t_ns >= states_.front().t_ns && t_ns <= states_.back().t_ns;
}

io::GroundTruthState GroundTruthInterpolator::At(int64_t t_ns) const {
  CHECK(Covers(t_ns)) << "ground truth does not cover t = " << t_ns << " ns";
  const auto it =
      std::lower_bound(states_.begin(), states_.end(), t_ns,
                       [](const io::GroundTruthState& s, int64_t t) { return s.t_ns < t; });
  if (it->t_ns == t_ns) return *it;
  const io::GroundTruthState& b = *it;
  const io::GroundTruthState& a = *(it - 1);
  const double w = static_cast<double>(t_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  io::GroundTruthState s;
  s.t_ns = t_ns;
  s.T_T_I = SE3d(a.T_T_I.rotation().slerp(w, b.T_T_I.rotation()),
                 (1.0 - w) * a.T_T_I.translation() + w * b.T_T_I.translation());
  s.v_T_I = (1.0 - w) * a.v_T_I + w * b.v_T_I;
  s.b_g = (1.0 - w) * a.b_g + w * b.b_g;
  s.b_a = (1.0 - w) * a.b_a + w * b.b_a;
  return s;
}

AteResult ComputeAte(const std::vector<io::StampedPose>& estimate,
                     const GroundTruthInterpolator& ground_truth) {
  AteResult r;
  double sum_p = 0.0, sum_r = 0.0;
  for (const io::StampedPose& e : estimate) {
    if (!ground_truth.Covers(e.t_ns)) {
      ++r.skipped;
      continue;
    }
    const io::GroundTruthState g = ground_truth.At(e.t_ns);
    // Position error in T (not the translation of est^-1 * true, which is in the estimate's
    // frame and mixes in the attitude error through the lever of p).
    const double distance = (g.T_T_I.translation() - e.pose.translation()).norm();
    const double angle_deg =
        LogQuaternion<double>(e.pose.rotation().conjugate() * g.T_T_I.rotation()).norm() *
        kRadToDeg;
    ++r.count;
    sum_p += distance * distance;
    sum_r += angle_deg * angle_deg;
    r.position_max_m = std::max(r.position_max_m, distance);
    r.rotation_max_deg = std::max(r.rotation_max_deg, angle_deg);
    r.final_t_ns = e.t_ns;
    r.final_position_error_m = distance;
    r.final_rotation_error_deg = angle_deg;
  }
  r.position_rms_m = SafeRms(sum_p, r.count);
  r.rotation_rms_deg = SafeRms(sum_r, r.count);
  return r;
}

Eigen::VectorXd StateError(const filter::NavState& estimate, const io::GroundTruthState& truth,
                           int dim) {
  CHECK(dim == filter::kNavErrorDim || dim == filter::kFullErrorDim) << "dim " << dim;
  Eigen::VectorXd e(dim);
  e.segment<3>(filter::kTheta) = LogSO3<double>(estimate.R_T_I.transpose() * truth.T_T_I.R());
  e.segment<3>(filter::kPos) = truth.T_T_I.translation() - estimate.p_T_I;
  e.segment<3>(filter::kVel) = truth.v_T_I - estimate.v_T_I;
  if (dim == filter::kFullErrorDim) {
    e.segment<3>(filter::kBg) = truth.b_g - estimate.bias.b_g;
    e.segment<3>(filter::kBa) = truth.b_a - estimate.bias.b_a;
  }
  return e;
}

double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& covariance) {
  CHECK_EQ(error.size(), covariance.rows());
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(covariance);
  if (ldlt.info() != Eigen::Success || !ldlt.isPositive() || (ldlt.vectorD().array() <= 0.0).any())
    return std::numeric_limits<double>::quiet_NaN();
  return error.dot(ldlt.solve(error));
}

NeesResult ComputeNees(const std::vector<NeesSample>& samples,
                       const GroundTruthInterpolator& ground_truth) {
  NeesResult result;
  if (samples.empty()) return result;
  const int dim = static_cast<int>(samples.front().covariance.rows());
  NeesAccumulator full(dim), att(3), pos(3), vel(3);
  for (const NeesSample& s : samples) {
    if (s.covariance.rows() != dim || s.covariance.cols() != dim ||
        !ground_truth.Covers(s.state.t_ns)) {
      ++result.skipped;
      continue;
    }
    const Eigen::VectorXd e = StateError(s.state, ground_truth.At(s.state.t_ns), dim);
    const double n_full = Nees(e, s.covariance);
    const double n_att = Nees(e.segment<3>(filter::kTheta),
                              s.covariance.block<3, 3>(filter::kTheta, filter::kTheta));
    const double n_pos =
        Nees(e.segment<3>(filter::kPos), s.covariance.block<3, 3>(filter::kPos, filter::kPos));
    const double n_vel =
        Nees(e.segment<3>(filter::kVel), s.covariance.block<3, 3>(filter::kVel, filter::kVel));
    if (!std::isfinite(n_full) || !std::isfinite(n_att) || !std::isfinite(n_pos) ||
        !std::isfinite(n_vel)) {
      ++result.skipped;
      continue;
    }
    full.Add(n_full);
    att.Add(n_att);
    pos.Add(n_pos);
    vel.Add(n_vel);
  }
  result.full = full.Stats();
  result.attitude = att.Stats();
  result.position = pos.Stats();
  result.velocity = vel.Stats();
  return result;
}

std::pair<double, double> MeanChiSquareBand(int dof, size_t n, double probability) {
  CHECK_GT(n, 0u);
  const double total = static_cast<double>(dof) * static_cast<double>(n);
  const double tail = 0.5 * (1.0 - probability);
  return {filter::ChiSquareQuantile(tail, total) / n,
          filter::ChiSquareQuantile(1.0 - tail, total) / n};
}

std::string FormatMetricsYaml(const EkfMetrics& m) {
  // Floats as YAML 1.1 readers see floats ("1.0e-05", not "1e-05"), exactly.
  const auto number = [](double v) { return io::FormatYamlDouble(v); };
  std::ostringstream o;
  const AteResult& a = m.ate;
  o << "# dualspec estimate: accuracy against ground truth (docs/ekf.md, \"Outputs\").\n"
    << "# No alignment: T is the target frame and the estimate is absolute in it.\n"
    << "ate:\n"
    << "  poses: " << a.count << "\n"
    << "  poses_outside_ground_truth: " << a.skipped << "\n"
    << "  position_rms_m: " << number(a.position_rms_m) << "\n"
    << "  position_max_m: " << number(a.position_max_m) << "\n"
    << "  rotation_rms_deg: " << number(a.rotation_rms_deg) << "\n"
    << "  rotation_max_deg: " << number(a.rotation_max_deg) << "\n"
    << "  final_timestamp_ns: " << a.final_t_ns << "\n"
    << "  final_position_error_m: " << number(a.final_position_error_m) << "\n"
    << "  final_rotation_error_deg: " << number(a.final_rotation_error_deg) << "\n";
  const auto block = [&o, &number](const char* name, const NeesStats& s) {
    o << "  " << name << ":\n"
      << "    dof: " << s.dof << "\n"
      << "    samples: " << s.count << "\n"
      << "    mean: " << number(s.mean) << "\n"
      << "    fraction_in_95: " << number(s.fraction_in_95) << "\n";
  };
  o << "nees:\n"
    << "  skipped: " << m.nees.skipped << "\n";
  block("full", m.nees.full);
  block("attitude", m.nees.attitude);
  block("position", m.nees.position);
  block("velocity", m.nees.velocity);
  return o.str();
}

}  // namespace dualspec::metrics
