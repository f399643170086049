#include "estimation/sim/smooth_trajectory.h"

#include <cmath>
#include <sstream>
#include <utility>

#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

constexpr double kTwoPi = 6.283185307179586476925286766559;

// Value and first two time derivatives of c0 + c1 t + c2 t^2 / 2 + sum of sinusoids.
struct Signal3 {
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  Eigen::Vector3d dx = Eigen::Vector3d::Zero();
  Eigen::Vector3d ddx = Eigen::Vector3d::Zero();
};

Signal3 EvaluateSignal(const Eigen::Vector3d& c0, const Eigen::Vector3d& c1,
                       const Eigen::Vector3d& c2, const std::vector<SinusoidTerm>& terms,
                       double t) {
  const SinusoidSum sum = EvaluateSinusoids(terms, t);
  Signal3 s;
  s.x = c0 + c1 * t + 0.5 * t * t * c2 + sum.value;
  s.dx = c1 + t * c2 + sum.rate;
  s.ddx = c2 + sum.acceleration;
  return s;
}

void CheckTerms(const char* what, const std::vector<SinusoidTerm>& terms, std::ostringstream* why) {
  for (size_t k = 0; k < terms.size(); ++k) {
    const SinusoidTerm& term = terms[k];
    if (!term.amplitude.allFinite() || !term.frequency_hz.allFinite() ||
        !term.phase_rad.allFinite())
      *why << what << "[" << k << "] has non-finite values; ";
    else if ((term.frequency_hz.array() < 0.0).any())
      *why << what << "[" << k << "] has a negative frequency; ";
  }
}

}  // namespace

SinusoidSum EvaluateSinusoids(const std::vector<SinusoidTerm>& terms, double t) {
  SinusoidSum sum;
  for (const SinusoidTerm& term : terms) {
    for (int axis = 0; axis < 3; ++axis) {
      const double w = kTwoPi * term.frequency_hz[axis];
      const double arg = w * t + term.phase_rad[axis];
      const double a = term.amplitude[axis];
      const double sin_arg = std::sin(arg);
      sum.value[axis] += a * sin_arg;
      sum.rate[axis] += a * w * std::cos(arg);
      sum.acceleration[axis] -= a * w * w * sin_arg;
    }
  }
  return sum;
}

SmoothTrajectoryParams SmoothTrajectoryParams::Brisk() {
  SmoothTrajectoryParams p;
  p.p0 = Eigen::Vector3d(1.0, -0.5, 2.0);
  p.v0 = Eigen::Vector3d(0.10, 0.05, -0.02);
  p.a0 = Eigen::Vector3d(0.01, -0.005, 0.0);
  SinusoidTerm slow_p, fast_p;
  slow_p.amplitude = Eigen::Vector3d(0.5, 0.4, 0.3);
  slow_p.frequency_hz = Eigen::Vector3d(0.20, 0.25, 0.15);
  slow_p.phase_rad = Eigen::Vector3d(0.0, 0.5, 1.0);
  fast_p.amplitude = Eigen::Vector3d(0.05, 0.08, 0.04);
  fast_p.frequency_hz = Eigen::Vector3d(0.70, 0.55, 0.90);
  fast_p.phase_rad = Eigen::Vector3d(0.3, 1.1, 2.0);
  p.position_terms = {slow_p, fast_p};

  p.phi0 = Eigen::Vector3d(0.1, -0.2, 0.3);
  p.phi_rate = Eigen::Vector3d(0.0, 0.0, 0.1);
  SinusoidTerm slow_r, fast_r;
  slow_r.amplitude = Eigen::Vector3d(0.4, 0.3, 0.5);
  slow_r.frequency_hz = Eigen::Vector3d(0.15, 0.22, 0.10);
  slow_r.phase_rad = Eigen::Vector3d(0.3, 0.0, 1.2);
  fast_r.amplitude = Eigen::Vector3d(0.05, 0.04, 0.06);
  fast_r.frequency_hz = Eigen::Vector3d(0.60, 0.80, 0.45);
  fast_r.phase_rad = Eigen::Vector3d(1.5, 0.7, 0.2);
  p.rotation_terms = {slow_r, fast_r};
  return p;
}

SmoothTrajectoryParams SmoothTrajectoryParams::Gentle() {
  SmoothTrajectoryParams p;
  p.p0 = Eigen::Vector3d(1.0, -0.5, 2.0);
  p.v0 = Eigen::Vector3d(0.10, 0.05, -0.02);
  p.a0 = Eigen::Vector3d(0.01, -0.005, 0.0);
  SinusoidTerm slow_p, fast_p;
  slow_p.amplitude = Eigen::Vector3d(0.5, 0.4, 0.3);
  slow_p.frequency_hz = Eigen::Vector3d(0.05, 0.06, 0.04);
  slow_p.phase_rad = Eigen::Vector3d(0.0, 0.5, 1.0);
  fast_p.amplitude = Eigen::Vector3d(0.05, 0.08, 0.04);
  fast_p.frequency_hz = Eigen::Vector3d(0.18, 0.14, 0.22);
  fast_p.phase_rad = Eigen::Vector3d(0.3, 1.1, 2.0);
  p.position_terms = {slow_p, fast_p};

  p.phi0 = Eigen::Vector3d(0.1, -0.2, 0.3);
  p.phi_rate = Eigen::Vector3d(0.0, 0.0, 0.15);
  SinusoidTerm slow_r, fast_r;
  slow_r.amplitude = Eigen::Vector3d(0.6, 0.45, 0.75);
  slow_r.frequency_hz = Eigen::Vector3d(0.04, 0.055, 0.025);
  slow_r.phase_rad = Eigen::Vector3d(0.3, 0.0, 1.2);
  fast_r.amplitude = Eigen::Vector3d(0.075, 0.06, 0.09);
  fast_r.frequency_hz = Eigen::Vector3d(0.15, 0.20, 0.11);
  fast_r.phase_rad = Eigen::Vector3d(1.5, 0.7, 0.2);
  p.rotation_terms = {slow_r, fast_r};
  return p;
}

std::string SmoothTrajectoryParams::Validate() const {
  std::ostringstream why;
  if (!p0.allFinite() || !v0.allFinite() || !a0.allFinite())
    why << "position polynomial has non-finite values; ";
  if (!phi0.allFinite() || !phi_rate.allFinite())
    why << "rotation polynomial has non-finite values; ";
  CheckTerms("position_terms", position_terms, &why);
  CheckTerms("rotation_terms", rotation_terms, &why);
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

SmoothTrajectory::SmoothTrajectory(SmoothTrajectoryParams params) : params_(std::move(params)) {}

TrajectoryState SmoothTrajectory::Evaluate(double t) const {
  const Signal3 p = EvaluateSignal(params_.p0, params_.v0, params_.a0, params_.position_terms, t);
  const Signal3 phi = EvaluateSignal(params_.phi0, params_.phi_rate, Eigen::Vector3d::Zero(),
                                     params_.rotation_terms, t);
  TrajectoryState s;
  s.t = t;
  s.p_T_I = p.x;
  s.v_T_I = p.dx;
  s.a_T_I = p.ddx;
  s.phi = phi.x;
  s.phi_dot = phi.dx;
  s.R_T_I = ExpSO3(phi.x);
  // Exp(phi + phi_dot dt) = Exp(phi) Exp(Jr(phi) phi_dot dt) + O(dt^2): exact body rate.
  s.omega_I = RightJacobianSO3(phi.x) * phi.dx;
  return s;
}

}  // namespace dualspec
