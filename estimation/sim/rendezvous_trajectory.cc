#include "estimation/sim/rendezvous_trajectory.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <sstream>
#include <utility>

#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;
constexpr double kDegree = kTwoPi / 360.0;
// Peak of the minimum-jerk speed profile s'(u) = 30u^2 - 60u^3 + 30u^4, at u = 1/2.
constexpr double kMinimumJerkPeak = 15.0 / 8.0;
// Geometry the look-at frame needs: away from the aim point and not looking along up_T.
constexpr double kMinAimDistance = 0.05;  // m
constexpr double kMinUpAngle = 5.0 * kDegree;

// The orthonormal frame [x y z] with x along `forward` and y = normalise(up x forward).
Eigen::Matrix3d LookFrame(const Eigen::Vector3d& forward, const Eigen::Vector3d& up) {
  const Eigen::Vector3d x = forward.normalized();
  const Eigen::Vector3d y = up.cross(x).normalized();
  Eigen::Matrix3d R;
  R << x, y, x.cross(y);
  return R;
}

// Sine of the angle between up and the line of sight from p towards the aim (its norm of the
// cross product), or -1 when p is too close to the aim to define a line of sight.
double UpClearance(const Eigen::Vector3d& p, const RendezvousTrajectoryParams& params) {
  const Eigen::Vector3d r = params.p_T_aim - p;
  if (r.norm() < kMinAimDistance) return -1.0;
  return params.up_T.normalized().cross(r.normalized()).norm();
}

}  // namespace

RendezvousTrajectoryParams RendezvousTrajectoryParams::TronApproach() {
  RendezvousTrajectoryParams p;
  // The chaser starts 4 m out on the -x side of the target and zig-zags in (the lateral moves
  // make the pointing attitude turn, so that every gyro axis sees motion), slowing down as the
  // range shrinks, retreats to ~1.3 m and approaches again to 0.55 m.
  p.waypoints = {
      {Eigen::Vector3d(-4.0, 0.6, 0.3), 0.0, 6.0},
      {Eigen::Vector3d(-3.0, -0.5, 0.1), 0.75, 3.0},
      {Eigen::Vector3d(-2.5, 0.9, -0.2), 0.45, 3.0},
      {Eigen::Vector3d(-2.0, -0.6, 0.25), 0.45, 3.0},
      {Eigen::Vector3d(-1.5, 0.5, -0.1), 0.35, 3.0},
      {Eigen::Vector3d(-1.1, -0.35, 0.15), 0.3, 3.0},
      {Eigen::Vector3d(-0.8, 0.25, -0.05), 0.25, 3.0},
      {Eigen::Vector3d(-0.6, -0.1, 0.05), 0.2, 4.0},
      {Eigen::Vector3d(-1.2, 0.4, 0.2), 0.3, 3.0},
      {Eigen::Vector3d(-0.9, -0.45, -0.1), 0.25, 3.0},
      {Eigen::Vector3d(-0.7, 0.15, 0.0), 0.2, 3.0},
      {Eigen::Vector3d(-0.55, 0.0, 0.0), 0.1, 0.0},
  };
  // A robot arm's slow sway plus a faster, smaller vibration: ~1 degree at most.
  SinusoidTerm sway, vibration;
  sway.amplitude = Eigen::Vector3d(0.010, 0.008, 0.012);
  sway.frequency_hz = Eigen::Vector3d(0.11, 0.17, 0.07);
  sway.phase_rad = Eigen::Vector3d(0.4, 1.9, 3.1);
  vibration.amplitude = Eigen::Vector3d(0.003, 0.002, 0.003);
  vibration.frequency_hz = Eigen::Vector3d(0.9, 1.3, 0.7);
  vibration.phase_rad = Eigen::Vector3d(2.2, 0.3, 1.0);
  p.attitude_jitter = {sway, vibration};
  return p;
}

RendezvousTrajectoryParams RendezvousTrajectoryParams::Static(const Eigen::Vector3d& p_T_I) {
  RendezvousTrajectoryParams p;
  p.waypoints = {{p_T_I, 0.0, 0.0}};
  return p;
}

std::string RendezvousTrajectoryParams::Validate() const {
  std::ostringstream why;
  if (waypoints.empty()) why << "no waypoint; ";
  for (size_t k = 0; k < waypoints.size(); ++k) {
    const RendezvousWaypoint& w = waypoints[k];
    if (!w.p_T_I.allFinite() || !std::isfinite(w.peak_speed) || !std::isfinite(w.hold_s)) {
      why << "waypoints[" << k << "] has non-finite values; ";
      continue;
    }
    if (w.hold_s < 0.0) why << "waypoints[" << k << "].hold_s is negative; ";
    if (k > 0 && (w.p_T_I - waypoints[k - 1].p_T_I).norm() > 0.0 && !(w.peak_speed > 0.0))
      why << "waypoints[" << k << "].peak_speed must be positive; ";
  }
  if (!p_T_aim.allFinite() || !boresight_I.allFinite() || !up_I.allFinite() || !up_T.allFinite())
    why << "aim point or axes have non-finite values; ";
  else if (boresight_I.norm() == 0.0 || up_I.norm() == 0.0 || up_T.norm() == 0.0)
    why << "boresight_I, up_I and up_T must be non-zero; ";
  else if (boresight_I.normalized().cross(up_I.normalized()).norm() < std::sin(kMinUpAngle))
    why << "boresight_I and up_I must not be parallel; ";
  for (size_t k = 0; k < attitude_jitter.size(); ++k) {
    const SinusoidTerm& term = attitude_jitter[k];
    if (!term.amplitude.allFinite() || !term.frequency_hz.allFinite() ||
        !term.phase_rad.allFinite())
      why << "attitude_jitter[" << k << "] has non-finite values; ";
    else if ((term.frequency_hz.array() < 0.0).any())
      why << "attitude_jitter[" << k << "] has a negative frequency; ";
  }
  if (why.str().empty()) {
    // The path is made of straight lines: samples along each show where the look-at frame
    // would be undefined (at the aim, or looking along up_T).
    for (size_t k = 0; k < waypoints.size(); ++k) {
      const Eigen::Vector3d from = waypoints[k == 0 ? 0 : k - 1].p_T_I;
      const Eigen::Vector3d to = waypoints[k].p_T_I;
      constexpr int kSamples = 200;
      for (int i = 0; i <= kSamples; ++i) {
        const Eigen::Vector3d p = from + (to - from) * (static_cast<double>(i) / kSamples);
        const double clearance = UpClearance(p, *this);
        if (clearance < 0.0) {
          why << "the segment into waypoints[" << k << "] passes within " << kMinAimDistance
              << " m of the aim point; ";
          break;
        }
        if (clearance < std::sin(kMinUpAngle)) {
          why << "the segment into waypoints[" << k << "] looks along up_T; ";
          break;
        }
      }
    }
  }
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);  // drop the trailing "; "
  return s;
}

RendezvousTrajectory::RendezvousTrajectory(RendezvousTrajectoryParams params)
    : params_(std::move(params)) {
  const std::string why = params_.Validate();
  CHECK(why.empty()) << "invalid rendezvous trajectory: " << why;
  double t = params_.waypoints.front().hold_s;
  arrival_s_.push_back(0.0);
  for (size_t k = 1; k < params_.waypoints.size(); ++k) {
    const RendezvousWaypoint& w = params_.waypoints[k];
    Segment segment;
    segment.from = params_.waypoints[k - 1].p_T_I;
    segment.to = w.p_T_I;
    segment.start_s = t;
    const double length = (segment.to - segment.from).norm();
    segment.duration_s = length > 0.0 ? kMinimumJerkPeak * length / w.peak_speed : 0.0;
    t += segment.duration_s;
    arrival_s_.push_back(t);
    motion_end_s_ = t;
    t += w.hold_s;
    if (segment.duration_s > 0.0) segments_.push_back(segment);
  }
  R_I_A_ = LookFrame(params_.boresight_I, params_.up_I);
}

TrajectoryState RendezvousTrajectory::Evaluate(double t) const {
  // Position on the active segment, or at rest at the last waypoint reached.
  Eigen::Vector3d p = params_.waypoints.front().p_T_I;
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  Eigen::Vector3d a = Eigen::Vector3d::Zero();
  const auto after =
      std::upper_bound(segments_.begin(), segments_.end(), t,
                       [](double time, const Segment& segment) { return time < segment.start_s; });
  if (after != segments_.begin()) {
    const Segment& s = *(after - 1);
    const double u = (t - s.start_s) / s.duration_s;
    const Eigen::Vector3d delta = s.to - s.from;
    if (u >= 1.0) {
      p = s.to;
    } else {
      const double u2 = u * u;
      const double u3 = u2 * u;
      const double shape = u3 * (10.0 - 15.0 * u + 6.0 * u2);
      const double shape_d = 30.0 * u2 * (1.0 - 2.0 * u + u2);
      const double shape_dd = 60.0 * u * (1.0 - 3.0 * u + 2.0 * u2);
      p = s.from + delta * shape;
      v = delta * (shape_d / s.duration_s);
      a = delta * (shape_dd / (s.duration_s * s.duration_s));
    }
  }

  // Look-at frame L and its exact rate: x = r / |r| with r = p_aim - p, dr/dt = -v.
  const Eigen::Vector3d r = params_.p_T_aim - p;
  const double range = r.norm();
  const Eigen::Vector3d x = r / range;
  const Eigen::Vector3d x_dot = (Eigen::Matrix3d::Identity() - x * x.transpose()) * (-v) / range;
  const Eigen::Vector3d up = params_.up_T.normalized();
  const Eigen::Vector3d w = up.cross(x);
  const double w_norm = w.norm();
  const Eigen::Vector3d y = w / w_norm;
  const Eigen::Vector3d y_dot =
      (Eigen::Matrix3d::Identity() - y * y.transpose()) * up.cross(x_dot) / w_norm;
  const Eigen::Vector3d z = x.cross(y);
  const Eigen::Vector3d z_dot = x_dot.cross(y) + x.cross(y_dot);
  Eigen::Matrix3d R_T_L, R_T_L_dot;
  R_T_L << x, y, z;
  R_T_L_dot << x_dot, y_dot, z_dot;
  // R^T dR/dt is skew for any rotation path; Vee keeps its antisymmetric part.
  const Eigen::Vector3d omega_L = Vee<double>(R_T_L.transpose() * R_T_L_dot);

  const SinusoidSum jitter = EvaluateSinusoids(params_.attitude_jitter, t);
  const Eigen::Vector3d& phi_j = jitter.value;
  const Eigen::Vector3d& phi_j_dot = jitter.rate;
  const Eigen::Matrix3d R_jitter = ExpSO3(phi_j);
  // R_T_I = R_T_L C J with C = R_I_A^T, J = Exp(phi_j):
  // R^T dR/dt = [(C J)^T omega_L]x + [Jr(phi_j) phi_j_dot]x.
  const Eigen::Matrix3d R_L_I = R_I_A_.transpose() * R_jitter;

  TrajectoryState state;
  state.t = t;
  state.p_T_I = p;
  state.v_T_I = v;
  state.a_T_I = a;
  state.R_T_I = R_T_L * R_L_I;
  state.omega_I = R_L_I.transpose() * omega_L + RightJacobianSO3(phi_j) * phi_j_dot;
  state.phi = LogSO3(state.R_T_I);
  // omega = Jr(phi) phi_dot for the rotation vector of R_T_I itself.
  state.phi_dot = RightJacobianInverseSO3(state.phi) * state.omega_I;
  return state;
}

double RendezvousTrajectory::MaxSpeed() const {
  double v = 0.0;
  for (const Segment& s : segments_)
    v = std::max(v, kMinimumJerkPeak * (s.to - s.from).norm() / s.duration_s);
  return v;
}

double RendezvousTrajectory::JitterBound() const {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const SinusoidTerm& term : params_.attitude_jitter) sum += term.amplitude.cwiseAbs();
  return sum.norm();
}

}  // namespace dualspec
