#include "estimation/metrics/allan_deviation.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "estimation/io/numbers.h"
#include "estimation/models/geometry/angles.h"

namespace dualspec {
namespace {

// Points used by the fit: past the first decade of cluster sizes (an IMU's anti-alias filter
// colours the noise there) and with at least this many independent clusters.
constexpr int64_t kMinFitClusterSize = 10;
constexpr int64_t kMinClusters = 4;
constexpr int kReweightIterations = 8;

int64_t Clusters(size_t samples, int64_t m) { return static_cast<int64_t>(samples) / m; }

// Three significant digits ("0.00251", "1.19e-05"), for messages.
std::string FormatSignificant(double value) {
  std::ostringstream text;
  text << std::setprecision(3) << value;
  return text.str();
}

// Weighted least squares on the columns in `mask` (bit j: column j); false when a coefficient
// comes out negative.
bool SolveSubset(const Eigen::MatrixXd& A, const Eigen::VectorXd& b, unsigned mask,
                 Eigen::Vector3d* x, double* cost) {
  std::vector<int> columns;
  for (int j = 0; j < 3; ++j)
    if (mask & (1u << j)) columns.push_back(j);
  Eigen::MatrixXd As(A.rows(), static_cast<Eigen::Index>(columns.size()));
  for (size_t j = 0; j < columns.size(); ++j)
    As.col(static_cast<Eigen::Index>(j)) = A.col(columns[j]);
  // Columns span many decades (1/tau vs tau): equilibrate them before the QR.
  Eigen::VectorXd scale = As.colwise().norm().transpose();
  for (Eigen::Index j = 0; j < scale.size(); ++j) {
    if (!(scale[j] > 0.0)) return false;
    As.col(j) /= scale[j];
  }
  const Eigen::VectorXd xs = As.colPivHouseholderQr().solve(b).cwiseQuotient(scale);
  x->setZero();
  for (size_t j = 0; j < columns.size(); ++j) {
    if (!(xs[static_cast<Eigen::Index>(j)] >= 0.0)) return false;
    (*x)[columns[j]] = xs[static_cast<Eigen::Index>(j)];
  }
  *cost = (A * *x - b).squaredNorm();
  return true;
}

}  // namespace

AllanCurve OverlappingAllanDeviation(const std::vector<double>& y, double sample_period_s,
                                     int points_per_decade) {
  AllanCurve curve;
  const size_t n = y.size();
  curve.samples = n;
  if (n < 3 || !(sample_period_s > 0.0) || points_per_decade < 1) return curve;
  double mean = 0.0;
  for (double v : y) mean += v;
  mean /= static_cast<double>(n);
  // theta_j = tau0 sum_{i<j} (y_i - mean), j = 0..n.
  std::vector<double> theta(n + 1, 0.0);
  for (size_t i = 0; i < n; ++i) theta[i + 1] = theta[i] + sample_period_s * (y[i] - mean);

  const int64_t max_m = static_cast<int64_t>((n - 1) / 2);
  int64_t previous = 0;
  for (int j = 0;; ++j) {
    const int64_t m = std::llround(std::pow(10.0, static_cast<double>(j) / points_per_decade));
    if (m > max_m) break;
    if (m == previous) continue;
    previous = m;
    const size_t terms = n - 2 * static_cast<size_t>(m) + 1;
    // Four partial sums: independent additions pipeline (and the sum is a little more exact).
    double partial[4] = {0.0, 0.0, 0.0, 0.0};
    const double* a = theta.data();
    const double* b = theta.data() + m;
    const double* c = theta.data() + 2 * m;
    size_t k = 0;
    for (; k + 4 <= terms; k += 4) {
      for (size_t j = 0; j < 4; ++j) {
        const double d = c[k + j] - 2.0 * b[k + j] + a[k + j];
        partial[j] += d * d;
      }
    }
    for (; k < terms; ++k) {
      const double d = c[k] - 2.0 * b[k] + a[k];
      partial[0] += d * d;
    }
    const double sum = (partial[0] + partial[1]) + (partial[2] + partial[3]);
    const double tau = static_cast<double>(m) * sample_period_s;
    curve.tau_s.push_back(tau);
    curve.cluster_size.push_back(m);
    curve.deviation.push_back(std::sqrt(sum / (2.0 * tau * tau * static_cast<double>(terms))));
    const int64_t clusters = Clusters(n, m);
    curve.relative_uncertainty.push_back(
        clusters > 1 ? 1.0 / std::sqrt(2.0 * static_cast<double>(clusters - 1))
                     : std::numeric_limits<double>::infinity());
  }
  return curve;
}

double BiasInstabilityFromMinimum(double min_deviation) {
  return min_deviation / std::sqrt(2.0 * std::log(2.0) / kPi);
}

double AllanNoiseFit::ModelDeviation(double tau_s) const {
  return std::sqrt(white_noise_density * white_noise_density / tau_s +
                   flicker_floor * flicker_floor + random_walk * random_walk * tau_s / 3.0);
}

AllanNoiseFit FitAllanNoise(const AllanCurve& curve) {
  AllanNoiseFit fit;
  std::vector<size_t> used;
  for (size_t i = 0; i < curve.tau_s.size(); ++i) {
    if (curve.cluster_size[i] >= kMinFitClusterSize &&
        Clusters(curve.samples, curve.cluster_size[i]) >= kMinClusters && curve.deviation[i] > 0.0)
      used.push_back(i);
  }
  // Short curves: fall back to every point of at least two clusters.
  if (used.size() < 3) {
    used.clear();
    for (size_t i = 0; i < curve.tau_s.size(); ++i) {
      if (Clusters(curve.samples, curve.cluster_size[i]) >= 2 && curve.deviation[i] > 0.0)
        used.push_back(i);
    }
  }
  if (used.empty()) return fit;
  fit.points_used = used.size();

  // Minimum of the curve over the points with enough clusters.
  double min_dev = std::numeric_limits<double>::infinity();
  for (size_t i : used) {
    if (curve.deviation[i] < min_dev) {
      min_dev = curve.deviation[i];
      fit.tau_at_minimum_s = curve.tau_s[i];
    }
  }
  fit.bias_instability = BiasInstabilityFromMinimum(min_dev);

  // sigma^2 = x0 / tau + x1 + x2 tau / 3, x = [N^2, F, K^2]; residuals relative to the model,
  // scaled by the variance's relative uncertainty 2 delta.
  const Eigen::Index rows = static_cast<Eigen::Index>(used.size());
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int iteration = 0; iteration <= kReweightIterations; ++iteration) {
    Eigen::MatrixXd A(rows, 3);
    Eigen::VectorXd b(rows);
    for (Eigen::Index r = 0; r < rows; ++r) {
      const size_t i = used[static_cast<size_t>(r)];
      const double tau = curve.tau_s[i];
      const double measured = curve.deviation[i] * curve.deviation[i];
      const double model = x[0] / tau + x[1] + x[2] * tau / 3.0;
      const double reference = (iteration > 0 && model > 0.0) ? model : measured;
      const double w = 1.0 / (reference * 2.0 * curve.relative_uncertainty[i]);
      A(r, 0) = w / tau;
      A(r, 1) = w;
      A(r, 2) = w * tau / 3.0;
      b[r] = w * measured;
    }
    // Non-negative least squares by enumeration: 7 column subsets, the best feasible one.
    double best_cost = std::numeric_limits<double>::infinity();
    Eigen::Vector3d best = Eigen::Vector3d::Zero();
    for (unsigned mask = 1; mask < 8; ++mask) {
      Eigen::Vector3d candidate;
      double cost = 0.0;
      if (SolveSubset(A, b, mask, &candidate, &cost) && cost < best_cost) {
        best_cost = cost;
        best = candidate;
      }
    }
    x = best;
  }
  fit.white_noise_density = std::sqrt(x[0]);
  fit.flicker_floor = std::sqrt(x[1]);
  fit.random_walk = std::sqrt(x[2]);
  if (fit.random_walk > 0.0) {
    fit.tau_crossover_s = std::sqrt(3.0) * fit.white_noise_density / fit.random_walk;
    for (size_t i : used)
      if (curve.tau_s[i] >= 3.0 * fit.tau_crossover_s) fit.random_walk_resolved = true;
  } else {
    fit.tau_crossover_s = std::numeric_limits<double>::infinity();
  }
  return fit;
}

AllanStaticCheck CheckStatic(const AllanCurve& curve, const AllanNoiseFit& fit,
                             const std::vector<double>& y, double sample_period_s) {
  AllanStaticCheck check;
  check.no_white_noise = fit.points_used > 0 && !(fit.white_noise_density > 0.0);
  // The spread of the 1 s averages.
  const size_t per_second = static_cast<size_t>(std::llround(1.0 / sample_period_s));
  if (per_second >= 1 && y.size() >= 2 * per_second) {
    double lowest = std::numeric_limits<double>::infinity();
    double highest = -lowest;
    for (size_t start = 0; start + per_second <= y.size(); start += per_second) {
      double sum = 0.0;
      for (size_t i = start; i < start + per_second; ++i) sum += y[i];
      const double mean = sum / static_cast<double>(per_second);
      lowest = std::min(lowest, mean);
      highest = std::max(highest, mean);
    }
    check.one_second_mean_span = highest - lowest;
  }
  // The first decade the fit uses: m = 10 to 100, or to the longest m with enough clusters.
  size_t a = curve.tau_s.size(), b = curve.tau_s.size();
  for (size_t i = 0; i < curve.tau_s.size(); ++i) {
    if (Clusters(curve.samples, curve.cluster_size[i]) < kMinClusters) break;
    if (a == curve.tau_s.size()) {
      if (curve.cluster_size[i] >= kMinFitClusterSize) a = i;
    } else if (curve.cluster_size[i] <= 10 * curve.cluster_size[a]) {
      b = i;
    }
  }
  if (a == curve.tau_s.size() || b == curve.tau_s.size() || !(curve.deviation[a] > 0.0) ||
      !(curve.deviation[b] > 0.0))
    return check;
  check.tested = true;
  check.tau_short_s = curve.tau_s[a];
  check.tau_long_s = curve.tau_s[b];
  check.deviation_short = curve.deviation[a];
  check.deviation_long = curve.deviation[b];
  // d log(sigma) = relative change of sigma, so each point's delta is its log's sigma.
  const double log_tau_ratio = std::log(check.tau_long_s / check.tau_short_s);
  check.slope = std::log(check.deviation_long / check.deviation_short) / log_tau_ratio;
  check.slope_sigma =
      std::hypot(curve.relative_uncertainty[a], curve.relative_uncertainty[b]) / log_tau_ratio;
  check.rising = check.slope > kStaticSlopeSigmas * check.slope_sigma;
  return check;
}

AllanNoiseFit ImuAllanAnalysis::SensorMeanFit(int first_axis) const {
  AllanNoiseFit mean;
  for (int axis = first_axis; axis < first_axis + 3; ++axis) {
    mean.white_noise_density += fits[axis].white_noise_density / 3.0;
    mean.random_walk += fits[axis].random_walk / 3.0;
    mean.flicker_floor += fits[axis].flicker_floor / 3.0;
    mean.bias_instability += fits[axis].bias_instability / 3.0;
  }
  return mean;
}

ImuNoiseParams ImuAllanAnalysis::KalibrFigures() const {
  ImuNoiseParams p;
  p.update_rate_hz = sample_period_s > 0.0 ? 1.0 / sample_period_s : 0.0;
  const AllanNoiseFit gyro = SensorMeanFit(0), accel = SensorMeanFit(3);
  p.gyroscope_noise_density = gyro.white_noise_density;
  p.gyroscope_random_walk = gyro.random_walk;
  p.accelerometer_noise_density = accel.white_noise_density;
  p.accelerometer_random_walk = accel.random_walk;
  return p;
}

double ImuAllanAnalysis::GyroBiasInstability() const { return SensorMeanFit(0).bias_instability; }

double ImuAllanAnalysis::AccelBiasInstability() const { return SensorMeanFit(3).bias_instability; }

ImuAllanAnalysis AnalyzeImuNoise(const std::vector<ImuSample>& imu, int points_per_decade) {
  ImuAllanAnalysis analysis;
  analysis.samples = imu.size();
  if (imu.size() >= 2)
    analysis.duration_s = 1e-9 * static_cast<double>(imu.back().t_ns - imu.front().t_ns);
  if (analysis.duration_s < kMinAllanLogSeconds) {
    std::ostringstream why;
    why << "the IMU log spans " << analysis.duration_s << " s (" << imu.size()
        << " samples); the Allan analysis needs at least " << kMinAllanLogSeconds
        << " s — record a static log of an hour or more (the random walk shows only at long "
           "cluster times)";
    throw std::invalid_argument(why.str());
  }
  std::vector<int64_t> intervals(imu.size() - 1);
  for (size_t k = 1; k < imu.size(); ++k) intervals[k - 1] = imu[k].t_ns - imu[k - 1].t_ns;
  std::vector<int64_t> sorted = intervals;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const int64_t median_ns = sorted[sorted.size() / 2];
  analysis.sample_period_s = 1e-9 * static_cast<double>(median_ns);
  for (int64_t dt : intervals)
    if (std::llabs(dt - median_ns) * 2 > median_ns) ++analysis.irregular_intervals;
  if (analysis.irregular_intervals * 100 > intervals.size()) {
    std::ostringstream why;
    why << analysis.irregular_intervals << " of " << intervals.size()
        << " sample intervals differ from the median " << analysis.sample_period_s
        << " s by more than half of it; the Allan estimator needs uniform sampling — use a "
           "log without gaps (at most 1% irregular intervals)";
    throw std::invalid_argument(why.str());
  }
  std::vector<double> y(imu.size());
  for (int axis = 0; axis < 6; ++axis) {
    for (size_t k = 0; k < imu.size(); ++k)
      y[k] = axis < 3 ? imu[k].gyro[axis] : imu[k].accel[axis - 3];
    analysis.curves[axis] =
        OverlappingAllanDeviation(y, analysis.sample_period_s, points_per_decade);
    analysis.fits[axis] = FitAllanNoise(analysis.curves[axis]);
    analysis.static_checks[axis] =
        CheckStatic(analysis.curves[axis], analysis.fits[axis], y, analysis.sample_period_s);
  }
  // One clause per moving axis, after a first sentence that says what the figures mean.
  std::ostringstream rising, flat;
  for (int axis = 0; axis < 6; ++axis) {
    const AllanStaticCheck& c = analysis.static_checks[axis];
    if (!c.Moved()) continue;
    const std::string name =
        std::string(axis < 3 ? "gyroscope " : "accelerometer ") + "xyz"[axis % 3];
    const char* unit = axis < 3 ? " rad/s" : " m/s^2";
    std::ostringstream& out = c.rising ? rising : flat;
    out << (out.tellp() > 0 ? "; " : "") << name;
    if (c.rising) {
      out << " from " << FormatSignificant(c.deviation_short) << unit
          << " at tau = " << c.tau_short_s << " s to " << FormatSignificant(c.deviation_long)
          << unit << " at " << c.tau_long_s << " s (slope " << (c.slope >= 0.0 ? "+" : "")
          << io::FormatFixed(c.slope, 2) << " +- " << io::FormatFixed(c.slope_sigma, 2) << ")";
    }
    out << ", its 1 s averages spanning " << FormatSignificant(c.one_second_mean_span) << unit;
  }
  if (rising.tellp() > 0 || flat.tellp() > 0) {
    std::string why = "the IMU moved (or vibrated) during the log. ";
    if (rising.tellp() > 0)
      why +=
          "Where a static IMU's Allan deviation falls with slope -1/2 (white noise, the "
          "first decade of the fit), it rises: " +
          rising.str() + ". ";
    if (flat.tellp() > 0)
      why += "The fit finds no white noise (N = 0, which no real sensor has): " + flat.str() + ". ";
    throw std::invalid_argument(
        why +
        "Motion is not noise, so the figures would be meaningless; record a static log (the "
        "IMU still, an hour or more) and run imu-noise on that");
  }
  return analysis;
}

}  // namespace dualspec
