// IMU noise identification from a static log by the Allan deviation (IEEE Std 952 / 1293
// method, docs/imu-noise.md): the overlapping Allan deviation at log-spaced cluster times, and the
// figures Kalibr's imu.yaml wants, read off the curve's asymptotes:
//   white noise density N  (rad/s/sqrt(Hz), m/s^2/sqrt(Hz)): the -1/2 slope line at tau = 1 s
//   random walk K          (rad/s^2/sqrt(Hz), m/s^3/sqrt(Hz)): the +1/2 slope line at tau = 3 s
//   bias instability B     (rad/s, m/s^2): the flat minimum divided by sqrt(2 ln 2 / pi)
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "estimation/models/imu/imu_types.h"

namespace dualspec {

/// Allan deviation of one rate signal.
struct AllanCurve {
  size_t samples = 0;                 ///< n, samples of the signal
  std::vector<double> tau_s;          ///< cluster times m * tau0
  std::vector<int64_t> cluster_size;  ///< m, samples per cluster
  std::vector<double> deviation;      ///< sigma(tau), unit of the signal
  /// Relative 1-sigma uncertainty of each deviation: 1 / sqrt(2 (floor(n / m) - 1)) for n
  /// samples, the textbook figure for floor(n / m) independent clusters (conservative for the
  /// overlapping estimator, whose overlaps add some information).
  std::vector<double> relative_uncertainty;
};

/// Overlapping Allan deviation of samples y taken every sample_period_s, at cluster sizes
/// m = 1 .. (n - 1) / 2 spaced `points_per_decade` per decade (rounded, duplicates removed):
///   sigma^2(m tau0) = sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2 / (2 (m tau0)^2 (n - 2m +
///   1))
/// with theta_j = tau0 * sum_{i<j} y_i (the integrated signal). The mean of y is removed first
/// (the Allan variance ignores it; removing it keeps theta small). Empty below 3 samples.
AllanCurve OverlappingAllanDeviation(const std::vector<double>& y, double sample_period_s,
                                     int points_per_decade = 10);

/// The noise terms of one curve, from a weighted non-negative least-squares fit of
///   sigma^2(tau) = N^2 / tau + F + K^2 tau / 3
/// (white noise, a flat flicker floor, random walk) to the points with tau >= 10 tau0 and at
/// least 4 independent clusters, each weighted by its relative uncertainty (iterated with the
/// model's own values). Fitting the three asymptotes together keeps each one's reading free of
/// the others' contribution (reading N off the raw curve at tau = 1 s would include the random
/// walk's share there).
struct AllanNoiseFit {
  double white_noise_density = 0.0;  ///< N: the -1/2 line's value at tau = 1 s
  double random_walk = 0.0;          ///< K: the +1/2 line's value at tau = 3 s
  double flicker_floor = 0.0;        ///< sqrt(F), the fitted flat term
  double bias_instability = 0.0;     ///< B = min sigma / 0.6643 (sqrt(2 ln 2 / pi))
  double tau_at_minimum_s = 0.0;     ///< where the curve is lowest
  /// Where the white and random-walk lines cross (sqrt(3) N / K); infinite when K = 0.
  double tau_crossover_s = 0.0;
  /// The random walk is resolved when the curve reaches at least 3 crossover times with 4 or
  /// more clusters; otherwise K rests on few points at the curve's end (or is 0).
  bool random_walk_resolved = false;
  size_t points_used = 0;

  /// The fitted model's deviation at tau.
  double ModelDeviation(double tau_s) const;
};

/// Empty curve or no usable point: all zero, points_used = 0.
AllanNoiseFit FitAllanNoise(const AllanCurve& curve);

/// Bias instability B from a minimum deviation: sigma_min / sqrt(2 ln 2 / pi).
double BiasInstabilityFromMinimum(double min_deviation);

/// Whether one axis looks static (docs/imu-noise.md, "Static check"). Over the first decade the
/// fit uses (tau = 10 tau0 to 100 tau0), white noise dominates a static IMU's curve, which falls
/// there (slope -1/2; the flicker floor flattens it, and only a random walk whose crossover
/// sqrt(3) N / K lies below 32 tau0 could make it rise: 0.16 s at 200 Hz, where real IMUs have
/// 10 s and more). Motion adds variance growing with tau, so the curve is flat or rising there.
struct AllanStaticCheck {
  bool tested = false;           ///< the curve reaches past the decade's start with 4 clusters
  double tau_short_s = 0.0;      ///< 10 tau0
  double tau_long_s = 0.0;       ///< 100 tau0 (or the longest tau with 4 clusters, if shorter)
  double deviation_short = 0.0;  ///< sigma(tau_short_s)
  double deviation_long = 0.0;   ///< sigma(tau_long_s)
  /// d log(sigma) / d log(tau) between the two, and its 1-sigma from the points' relative
  /// uncertainties (taken as independent: the overlapping points are positively correlated, so
  /// this overstates it, and the test errs towards accepting a log).
  double slope = 0.0;
  double slope_sigma = 0.0;
  /// The slope is above 0 by more than kStaticSlopeSigmas of its sigma: the curve rises where a
  /// static IMU's falls.
  bool rising = false;
  /// The fit found no white noise (N = 0), which every real sensor has.
  bool no_white_noise = false;
  /// Largest minus smallest of the signal's 1 s averages (whole seconds of the log): evidence
  /// for the message (a static IMU's stay within a few N / sqrt(1 s) of each other).
  double one_second_mean_span = 0.0;

  bool Moved() const { return rising || no_white_noise; }
};

/// How many sigmas above 0 the slope of AllanStaticCheck must be to call the log moving (a static
/// IMU's slope is at most 0: one-sided probability 3e-7 per axis of refusing a static log).
inline constexpr double kStaticSlopeSigmas = 5.0;

/// The analysis of a static IMU log.
struct ImuAllanAnalysis {
  size_t samples = 0;
  double duration_s = 0.0;
  double sample_period_s = 0.0;    ///< median interval
  size_t irregular_intervals = 0;  ///< intervals off the median by more than half of it
  /// Axes in the order gyro x, y, z, accelerometer x, y, z; all curves share their taus.
  std::array<AllanCurve, 6> curves;
  std::array<AllanNoiseFit, 6> fits;
  std::array<AllanStaticCheck, 6> static_checks;

  /// The mean of one sensor's three per-axis fits (first_axis 0: gyroscope, 3: accelerometer),
  /// as one model line.
  AllanNoiseFit SensorMeanFit(int first_axis) const;
  /// Kalibr's four figures, each the mean over the sensor's three axes; update_rate_hz from the
  /// median interval.
  ImuNoiseParams KalibrFigures() const;
  /// Mean bias instability of the gyroscope (axes 0-2) or accelerometer (3-5).
  double GyroBiasInstability() const;
  double AccelBiasInstability() const;
};

/// Minimum log length AnalyzeImuNoise accepts, s.
inline constexpr double kMinAllanLogSeconds = 60.0;

/// The static check of one axis: its curve, its fit and its samples (taken every
/// sample_period_s).
AllanStaticCheck CheckStatic(const AllanCurve& curve, const AllanNoiseFit& fit,
                             const std::vector<double>& y, double sample_period_s);

/// The Allan analysis of every axis. Throws std::invalid_argument (what the problem is and what
/// to do) when the log is shorter than kMinAllanLogSeconds, when more than 1% of its intervals
/// are irregular (the estimator assumes uniform sampling), or when an axis fails its static check
/// (the IMU moved: naming the axes and the evidence).
ImuAllanAnalysis AnalyzeImuNoise(const std::vector<ImuSample>& imu, int points_per_decade = 10);

}  // namespace dualspec
