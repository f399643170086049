// A chaser approaching a static target, as in the thesis' TRON runs (robot arm carrying the rig
// towards a spacecraft mock-up): rest-to-rest minimum-jerk segments between waypoints (it
// decelerates into each waypoint and accelerates out of it), hold phases, the camera boresight
// kept on the target, and a small smooth attitude jitter. Every quantity is analytic and exact,
// so IMU samples synthesised from it integrate back to the same poses (docs/simulator.md).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "estimation/sim/smooth_trajectory.h"  // SinusoidTerm
#include "estimation/sim/trajectory.h"

namespace dualspec {

/// A position of I in T to reach, and how.
struct RendezvousWaypoint {
  Eigen::Vector3d p_T_I = Eigen::Vector3d::Zero();  ///< m
  /// Peak speed (m/s) of the straight segment that arrives here; ignored for the first waypoint.
  /// The segment lasts 15/8 * length / peak_speed (the peak of a minimum-jerk profile).
  double peak_speed = 0.5;
  /// Rest (s) after arriving; for the first waypoint, the rest before the first segment.
  double hold_s = 0.0;
};

/// Time t is in seconds since t0_ns.
///   p_T_I(t): straight segments between waypoints with the quintic s(u) = 10u^3 - 15u^4 + 6u^5
///             (position, velocity and acceleration continuous; at rest at every waypoint).
///   R_T_I(t) = R_T_L(t) * R_I_A^T * Exp(phi_j(t)): L is the look-at frame (x from p_T_I towards
///             p_T_aim, y = normalise(up_T x x), z = x cross y); A the same frame built in I from
///             boresight_I and up_I, so that the boresight looks at the aim point and up_I stays as
///             close to up_T as the line of sight allows; phi_j the jitter (sum of sinusoids).
/// Before the first segment and after the last one the chaser holds its position (jitter goes on).
struct RendezvousTrajectoryParams {
  int64_t t0_ns = 0;
  std::vector<RendezvousWaypoint> waypoints;
  Eigen::Vector3d p_T_aim = Eigen::Vector3d::Zero();       ///< point looked at: the target origin
  Eigen::Vector3d boresight_I = Eigen::Vector3d::UnitX();  ///< body axis pointed at the aim
  Eigen::Vector3d up_I = Eigen::Vector3d::UnitZ();         ///< body axis kept "up"
  Eigen::Vector3d up_T = Eigen::Vector3d::UnitZ();         ///< "up" in the target frame
  std::vector<SinusoidTerm> attitude_jitter;  ///< phi_j(t), rad (right perturbation, in I)

  /// The TRON-like approach of docs/simulator.md: 4.1 m to 0.55 m of range in ~98 s of motion
  /// (6 s initial rest, 11 zig-zag segments with peak speeds 0.75 m/s down to 0.1 m/s, a retreat
  /// to 1.3 m and a second approach), the +x axis of I (the cameras' boresight in
  /// data/demo/sensors.yaml) on the target, and ~1 degree of attitude jitter.
  static RendezvousTrajectoryParams TronApproach();
  /// At rest at `p_T_I` (range 2 m by default), boresight on the target, no jitter: the static
  /// log of an IMU noise identification (docs/imu-noise.md).
  static RendezvousTrajectoryParams Static(const Eigen::Vector3d& p_T_I = Eigen::Vector3d(-2.0, 0.0,
                                                                                          0.0));

  /// Empty when valid, else what is wrong: no waypoint, non-finite values, a non-positive peak
  /// speed on a segment of non-zero length, a negative hold, parallel or zero axes, a negative
  /// frequency, or a path passing within 5 cm of the aim point or looking along up_T (within
  /// 5 degrees), where the look-at frame is undefined.
  std::string Validate() const;
};

class RendezvousTrajectory : public Trajectory {
 public:
  /// CHECK-fails on invalid params (they come from code, not from files).
  explicit RendezvousTrajectory(RendezvousTrajectoryParams params);

  TrajectoryState Evaluate(double t) const override;
  int64_t OriginNs() const override { return params_.t0_ns; }

  /// Seconds from the origin to the arrival at the last waypoint (the end of the motion; its
  /// hold_s is not included since the final rest lasts forever).
  double MotionEndS() const { return motion_end_s_; }
  /// Time (s since origin) of the arrival at waypoint k (k = 0: the origin).
  double ArrivalS(size_t k) const { return arrival_s_.at(k); }
  /// Largest speed over the whole path (the largest peak_speed of a moving segment).
  double MaxSpeed() const;
  /// Bound on the angle (rad) between the boresight and the line of sight due to the jitter:
  /// the norm of the per-axis sums of the jitter amplitudes.
  double JitterBound() const;

  const RendezvousTrajectoryParams& Params() const { return params_; }

 private:
  struct Segment {
    double start_s = 0.0;
    double duration_s = 0.0;
    Eigen::Vector3d from = Eigen::Vector3d::Zero();
    Eigen::Vector3d to = Eigen::Vector3d::Zero();
  };

  RendezvousTrajectoryParams params_;
  std::vector<Segment> segments_;
  std::vector<double> arrival_s_;
  double motion_end_s_ = 0.0;
  Eigen::Matrix3d R_I_A_ = Eigen::Matrix3d::Identity();
};

}  // namespace dualspec
