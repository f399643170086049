// IMU measurement and noise description (Kalibr names, continuous-time units).
#pragma once

#include <Eigen/Core>
#include <cstdint>

namespace dualspec {

/// One IMU row: angular rate and specific force of I, expressed in I, at t_ns.
struct ImuSample {
  int64_t t_ns = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   ///< rad/s   (w_RS_S in EuRoC)
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  ///< m/s^2   (a_RS_S in EuRoC)
};

/// Continuous-time noise figures, as Kalibr's imu.yaml and our sensors.yaml name them.
struct ImuNoiseParams {
  double update_rate_hz = 200.0;
  double gyroscope_noise_density = 0.0;      ///< rad/s/sqrt(Hz)
  double gyroscope_random_walk = 0.0;        ///< rad/s^2/sqrt(Hz)
  double accelerometer_noise_density = 0.0;  ///< m/s^2/sqrt(Hz)
  double accelerometer_random_walk = 0.0;    ///< m/s^3/sqrt(Hz)
};

}  // namespace dualspec
