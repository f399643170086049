// IMU measurement and noise description (Kalibr names, continuous-time units), and the
// discretisation of the continuous noise figures (docs/imu.md).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <string>

namespace dualspec {

/// One IMU row: angular rate and specific force of I, expressed in I, at t_ns.
struct ImuSample {
  int64_t t_ns = 0;
  Eigen::Vector3d gyro = Eigen::Vector3d::Zero();   ///< rad/s   (w_RS_S in EuRoC)
  Eigen::Vector3d accel = Eigen::Vector3d::Zero();  ///< m/s^2   (a_RS_S in EuRoC)
};

/// Sensor biases, expressed in I: measurement = truth + bias + white noise.
struct ImuBias {
  Eigen::Vector3d b_g = Eigen::Vector3d::Zero();  ///< gyroscope bias, rad/s
  Eigen::Vector3d b_a = Eigen::Vector3d::Zero();  ///< accelerometer bias, m/s^2
};

/// Standard deviation of one sample of a white noise of density sigma_c (unit/sqrt(Hz)) whose
/// samples are dt seconds apart: sigma_d = sigma_c / sqrt(dt). The sample average over dt of
/// continuous white noise has exactly this spread.
inline double DiscreteWhiteNoiseSigma(double sigma_c, double dt) { return sigma_c / std::sqrt(dt); }

/// Standard deviation of the increment over dt of a random walk driven by white noise of
/// density sigma_c: sigma_c * sqrt(dt).
inline double RandomWalkIncrementSigma(double sigma_c, double dt) {
  return sigma_c * std::sqrt(dt);
}

/// Continuous-time noise figures, as Kalibr's imu.yaml and our sensors.yaml name them.
/// 6-vectors and 6x6 matrices below are ordered [gyroscope; accelerometer].
struct ImuNoiseParams {
  double update_rate_hz = 200.0;
  double gyroscope_noise_density = 0.0;      ///< rad/s/sqrt(Hz)
  double gyroscope_random_walk = 0.0;        ///< rad/s^2/sqrt(Hz)
  double accelerometer_noise_density = 0.0;  ///< m/s^2/sqrt(Hz)
  double accelerometer_random_walk = 0.0;    ///< m/s^3/sqrt(Hz)

  /// Nominal sample period, s.
  double SamplePeriod() const { return 1.0 / update_rate_hz; }

  /// Per-sample white-noise sigma for samples dt apart (rad/s, m/s^2).
  double GyroDiscreteSigma(double dt) const {
    return DiscreteWhiteNoiseSigma(gyroscope_noise_density, dt);
  }
  double AccelDiscreteSigma(double dt) const {
    return DiscreteWhiteNoiseSigma(accelerometer_noise_density, dt);
  }
  /// Sigma of the bias change over dt (rad/s, m/s^2).
  double GyroBiasIncrementSigma(double dt) const {
    return RandomWalkIncrementSigma(gyroscope_random_walk, dt);
  }
  double AccelBiasIncrementSigma(double dt) const {
    return RandomWalkIncrementSigma(accelerometer_random_walk, dt);
  }

  /// Power spectral density of the measurement white noise: diag(sigma_g^2 I, sigma_a^2 I).
  Eigen::Matrix<double, 6, 6> ContinuousNoiseCovariance() const {
    return Diagonal6(gyroscope_noise_density, accelerometer_noise_density);
  }
  /// Power spectral density of the noise driving the bias random walks.
  Eigen::Matrix<double, 6, 6> ContinuousBiasCovariance() const {
    return Diagonal6(gyroscope_random_walk, accelerometer_random_walk);
  }
  /// Covariance of the white noise of one sample, samples dt apart: Q_c / dt.
  Eigen::Matrix<double, 6, 6> DiscreteNoiseCovariance(double dt) const {
    return ContinuousNoiseCovariance() / dt;
  }
  /// Covariance of the bias change [delta b_g; delta b_a] over dt: Q_bc * dt.
  Eigen::Matrix<double, 6, 6> BiasRandomWalkCovariance(double dt) const {
    return ContinuousBiasCovariance() * dt;
  }

  /// The four noise figures with their Kalibr names (for checks and messages).
  struct NamedFigure {
    const char* name;
    double value;
  };
  std::array<NamedFigure, 4> Figures() const {
    return {{{"gyroscope_noise_density", gyroscope_noise_density},
             {"gyroscope_random_walk", gyroscope_random_walk},
             {"accelerometer_noise_density", accelerometer_noise_density},
             {"accelerometer_random_walk", accelerometer_random_walk}}};
  }

  /// Smallest non-zero figure: far below any real IMU. Smaller ones give informations beyond
  /// 1e24 (a subnormal one, once squared, a zero variance), which the smoothers cannot evaluate.
  static constexpr double kMinNonZeroFigure = 1e-12;

  /// Empty when valid, else what is wrong: every figure must be finite and either zero (an ideal
  /// sensor) or at least kMinNonZeroFigure, the update rate finite and positive.
  std::string Validate() const {
    std::ostringstream why;
    if (!(std::isfinite(update_rate_hz) && update_rate_hz > 0.0))
      why << "update_rate must be a positive rate in Hz (got " << update_rate_hz << "); ";
    for (const NamedFigure& f : Figures()) {
      if (!(std::isfinite(f.value) && f.value >= 0.0))
        why << f.name << " must be finite and non-negative (got " << f.value << "); ";
      else if (f.value > 0.0 && f.value < kMinNonZeroFigure)
        why << f.name << " is below any real IMU (got " << f.value << ", at least "
            << kMinNonZeroFigure << " or 0); ";
    }
    std::string s = why.str();
    if (!s.empty()) s.resize(s.size() - 2);  // drop the trailing "; "
    return s;
  }

 private:
  static Eigen::Matrix<double, 6, 6> Diagonal6(double sigma_first3, double sigma_last3) {
    Eigen::Matrix<double, 6, 1> d;
    d << Eigen::Vector3d::Constant(sigma_first3 * sigma_first3),
        Eigen::Vector3d::Constant(sigma_last3 * sigma_last3);
    return d.asDiagonal();
  }
};

}  // namespace dualspec
