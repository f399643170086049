#include "estimation/sim/vo_synthesis.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

bool IsProbability(double p) { return std::isfinite(p) && p >= 0.0 && p <= 1.0; }
bool IsNonNegative(double x) { return std::isfinite(x) && x >= 0.0; }

}  // namespace

double VoFade::Weight(double t) const {
  if (!(t >= start_s)) return 0.0;  // also when start_s is +inf
  if (t >= end_s) return 1.0;
  return (t - start_s) / (end_s - start_s);
}

std::string VoStreamConfig::Validate() const {
  std::ostringstream why;
  if (camera < 0 || camera >= io::kDatasetCameras)
    why << "camera must be 0 (visible) or 1 (thermal); ";
  if (!T_I_C.Matrix().allFinite()) why << "T_I_C has non-finite values; ";
  if (!(std::isfinite(rate_hz) && rate_hz > 0.0 && rate_hz <= 1e4))
    why << "rate_hz must be in (0, 1e4]; ";
  if (!IsNonNegative(start_offset_s)) why << "start_offset_s must be finite and >= 0; ";
  if (!std::isfinite(end_s)) why << "end_s must be finite; ";
  if (!IsNonNegative(sigma_position_base) || !IsNonNegative(sigma_position_per_metre) ||
      !IsNonNegative(sigma_rotation))
    why << "sigmas must be finite and >= 0; ";
  if (!IsProbability(dropout_probability)) why << "dropout_probability must be in [0, 1]; ";
  if (!IsProbability(outlier_probability)) why << "outlier_probability must be in [0, 1]; ";
  if (!IsNonNegative(outlier_position_m) || !IsNonNegative(outlier_rotation_rad))
    why << "outlier magnitudes must be finite and >= 0; ";
  for (size_t k = 0; k < unavailable.size(); ++k) {
    if (std::isnan(unavailable[k].begin_s) || std::isnan(unavailable[k].end_s) ||
        unavailable[k].begin_s > unavailable[k].end_s)
      why << "unavailable[" << k << "] must have begin_s <= end_s; ";
  }
  if (std::isnan(fade.start_s) || std::isnan(fade.end_s) || fade.end_s < fade.start_s)
    why << "fade must have start_s <= end_s; ";
  if (!IsNonNegative(fade.noise_scale_at_end)) why << "fade.noise_scale_at_end must be >= 0; ";
  if (!IsProbability(fade.dropout_probability_at_end))
    why << "fade.dropout_probability_at_end must be in [0, 1]; ";
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

const char* VoFrameStatusName(VoFrameStatus status) {
  switch (status) {
    case VoFrameStatus::kDelivered:
      return "delivered";
    case VoFrameStatus::kDropped:
      return "dropped";
    case VoFrameStatus::kUnavailable:
      return "unavailable";
  }
  return "?";
}

size_t VoStream::Count(VoFrameStatus status) const {
  size_t n = 0;
  for (const VoFrameTruth& frame : frames) n += frame.status == status ? 1 : 0;
  return n;
}

size_t VoStream::OutlierCount() const {
  size_t n = 0;
  for (const VoFrameTruth& frame : frames) n += frame.outlier ? 1 : 0;
  return n;
}

std::vector<bool> VoStream::OutlierFlags() const {
  std::vector<bool> flags(measurements.size(), false);
  for (const VoFrameTruth& frame : frames)
    if (frame.measurement_index >= 0) flags[frame.measurement_index] = frame.outlier;
  return flags;
}

const VoFrameTruth& VoStream::TruthOf(size_t i) const {
  CHECK_LT(i, measurements.size());
  // Frames are in time order and the measurements are a subsequence of them.
  const int64_t t_ns = measurements[i].t_ns;
  const auto it =
      std::lower_bound(frames.begin(), frames.end(), t_ns,
                       [](const VoFrameTruth& frame, int64_t t) { return frame.t_ns < t; });
  CHECK(it != frames.end() && it->measurement_index == static_cast<int>(i))
      << "stream truth out of step with its measurements at row " << i;
  return *it;
}

VoStream SynthesizeVo(const Trajectory& trajectory, const VoStreamConfig& config,
                      std::mt19937_64* rng) {
  const std::string why = config.Validate();
  CHECK(why.empty()) << "invalid VO stream config: " << why;
  CHECK(rng != nullptr);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  const auto gaussian3 = [&]() {
    // Separate statements: the order of the draws must not depend on the compiler.
    const double x = normal(*rng);
    const double y = normal(*rng);
    const double z = normal(*rng);
    return Eigen::Vector3d(x, y, z);
  };
  const auto random_direction = [&]() {
    // A normalised isotropic Gaussian is uniform on the sphere; the fallback only keeps the
    // result finite should the draw be exactly zero.
    const Eigen::Vector3d g = gaussian3();
    return g.norm() > 0.0 ? Eigen::Vector3d(g.normalized()) : Eigen::Vector3d::UnitX();
  };

  VoStream stream;
  const int64_t t0_ns = trajectory.OriginNs();
  for (int64_t k = 0;; ++k) {
    const double t_s = config.start_offset_s + static_cast<double>(k) / config.rate_hz;
    if (t_s > config.end_s) break;
    const int64_t t_ns = t0_ns + std::llround(t_s * 1e9);
    // The same draws for every frame, used or not (see the header).
    const double u_dropout = uniform(*rng);
    const double u_outlier = uniform(*rng);
    const Eigen::Vector3d n_position = gaussian3();
    const Eigen::Vector3d n_rotation = gaussian3();
    const Eigen::Vector3d jump_direction = random_direction();
    const Eigen::Vector3d jump_axis = random_direction();
    const double jump_position = config.outlier_position_m * (1.0 + uniform(*rng));
    const double jump_rotation = config.outlier_rotation_rad * (1.0 + uniform(*rng));

    const TrajectoryState state = trajectory.EvaluateNs(t_ns);
    VoFrameTruth frame;
    frame.t_ns = t_ns;
    frame.T_T_C = SE3d(state.R_T_I, state.p_T_I) * config.T_I_C;
    frame.range_m = frame.T_T_C.translation().norm();
    const double fade = config.fade.Weight(t_s);
    const double scale = 1.0 + fade * (config.fade.noise_scale_at_end - 1.0);
    frame.sigma_position =
        scale * (config.sigma_position_base + config.sigma_position_per_metre * frame.range_m);
    frame.sigma_rotation = scale * config.sigma_rotation;

    bool available = true;
    for (const TimeInterval& off : config.unavailable) available = available && !off.Contains(t_s);
    const double dropout =
        (1.0 - fade) * config.dropout_probability + fade * config.fade.dropout_probability_at_end;
    if (!available) {
      frame.status = VoFrameStatus::kUnavailable;
    } else if (u_dropout < dropout) {
      frame.status = VoFrameStatus::kDropped;
    } else {
      frame.status = VoFrameStatus::kDelivered;
      frame.outlier = u_outlier < config.outlier_probability;
      Eigen::Vector3d p_T_C = frame.T_T_C.translation() + frame.sigma_position * n_position;
      Eigen::Quaterniond q_T_C =
          frame.T_T_C.rotation() * ExpQuaternion<double>(frame.sigma_rotation * n_rotation);
      if (frame.outlier) {
        p_T_C += jump_position * jump_direction;
        q_T_C = q_T_C * ExpQuaternion<double>(jump_rotation * jump_axis);
      }
      io::VoMeasurement measurement;
      measurement.t_ns = t_ns;
      measurement.T_T_C = SE3d(q_T_C, p_T_C);
      measurement.camera = config.camera;
      frame.measurement_index = static_cast<int>(stream.measurements.size());
      stream.measurements.push_back(measurement);
    }
    stream.frames.push_back(frame);
  }
  return stream;
}

}  // namespace dualspec
