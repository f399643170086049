#include "estimation/filter/stationarity.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "estimation/filter/chi_square.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::filter {
namespace {

// Bound of the magnitude test, in standard deviations of the mean's projection on gravity.
constexpr double kMagnitudeSigmas = 4.0;

}  // namespace

std::string StationarityOptions::Validate() const {
  std::ostringstream why;
  if (!(std::isfinite(window_s) && window_s > 0.0))
    why << "window_s must be positive (got " << window_s << "); ";
  if (!(std::isfinite(hop_s) && hop_s > 0.0 && hop_s <= window_s))
    why << "hop_s must be in (0, window_s] (got " << hop_s << "); ";
  if (!(probability > 0.0 && probability < 1.0))
    why << "probability must be in (0, 1) (got " << probability << "); ";
  if (!(std::isfinite(accel_bias_sigma) && accel_bias_sigma >= 0.0))
    why << "accel_bias_sigma must be >= 0 (got " << accel_bias_sigma << "); ";
  std::string s = why.str();
  if (!s.empty()) s.resize(s.size() - 2);
  return s;
}

StationarityTest TestStationarity(const std::deque<ImuSample>& window, const ImuNoiseParams& noise,
                                  double gravity_norm, const StationarityOptions& options) {
  CHECK_GE(window.size(), 3u);
  StationarityTest test;
  const int n = static_cast<int>(window.size());
  test.begin_ns = window.front().t_ns;
  test.end_ns = window.back().t_ns;
  test.samples = n;
  // Specific forces in the frame of the first sample; running mean and sum of squares (Welford).
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d mean = window.front().accel;
  double m2 = 0.0;
  for (int j = 1; j < n; ++j) {
    const ImuSample& a = window[j - 1];
    const ImuSample& b = window[j];
    const double dt = 1e-9 * static_cast<double>(b.t_ns - a.t_ns);
    R = R * ExpSO3<double>(0.5 * (a.gyro + b.gyro) * dt);
    const Eigen::Vector3d f = R * b.accel;
    const Eigen::Vector3d delta = f - mean;
    mean += delta / static_cast<double>(j + 1);
    m2 += delta.dot(f - mean);
  }
  const double span_s = 1e-9 * static_cast<double>(test.end_ns - test.begin_ns);
  const double dt = span_s / static_cast<double>(n - 1);
  const double sigma_a = noise.AccelDiscreteSigma(dt);
  test.statistic = m2 / (sigma_a * sigma_a);
  test.threshold = ChiSquareQuantile(options.probability, 3.0 * (n - 1));
  test.magnitude_error = std::abs(mean.norm() - gravity_norm);
  test.magnitude_threshold =
      kMagnitudeSigmas *
      std::sqrt(sigma_a * sigma_a / n + options.accel_bias_sigma * options.accel_bias_sigma);
  test.is_static =
      test.statistic <= test.threshold && test.magnitude_error <= test.magnitude_threshold;
  return test;
}

StaticStartDetector::StaticStartDetector(const ImuNoiseParams& noise, double gravity_norm,
                                         const StationarityOptions& options)
    : noise_(noise), gravity_norm_(gravity_norm), options_(options) {
  const std::string why = options.Validate();
  CHECK(why.empty()) << "invalid StationarityOptions: " << why;
  const double rate = noise.update_rate_hz;
  window_samples_ = std::max(3, static_cast<int>(std::lround(options.window_s * rate)) + 1);
  hop_samples_ = std::max(1, static_cast<int>(std::lround(options.hop_s * rate)));
}

void StaticStartDetector::Push(const ImuSample& sample) {
  if (ended_) return;
  if (!have_first_) {
    first_ns_ = sample.t_ns;
    have_first_ = true;
  }
  // A gap inside a window would make its samples not white over the window: start over.
  if (!window_.empty()) {
    const double gap_s = 1e-9 * static_cast<double>(sample.t_ns - window_.back().t_ns);
    if (gap_s > 5.0 * noise_.SamplePeriod()) {
      EndAt(have_static_ ? static_until_ns_ : first_ns_ - 1);
      return;
    }
  }
  window_.push_back(sample);
  if (static_cast<int>(window_.size()) > window_samples_) window_.pop_front();
  ++since_test_;
  if (static_cast<int>(window_.size()) < window_samples_ || since_test_ < hop_samples_) return;
  since_test_ = 0;
  last_test_ = TestStationarity(window_, noise_, gravity_norm_, options_);
  ++windows_tested_;
  if (!last_test_.is_static) {
    ended_ = true;  // static up to the centre of the previous (static) window, if any
    return;
  }
  // Static window: its first half is static for sure when it is the first window; later windows
  // extend the phase to their centre.
  const int64_t centre = window_[window_.size() / 2].t_ns;
  static_until_ns_ = have_static_ ? std::max(static_until_ns_, centre) : centre;
  have_static_ = true;
}

void StaticStartDetector::End() { ended_ = true; }

void StaticStartDetector::EndAt(int64_t t_ns) {
  ended_ = true;
  if (have_static_ && t_ns < static_until_ns_) static_until_ns_ = t_ns;
  if (have_static_ && static_until_ns_ < first_ns_) have_static_ = false;
}

int64_t StaticStartDetector::DecidedUntilNs() const {
  if (ended_) return std::numeric_limits<int64_t>::max();
  if (have_static_) return static_until_ns_;
  return std::numeric_limits<int64_t>::min();
}

}  // namespace dualspec::filter
