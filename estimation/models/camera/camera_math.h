// Numerical helpers shared by the camera models (not part of the public interface): the scalar
// part of a double or ceres::Jet, exact first roots of small polynomials (validity limits), and a
// per-thread cache of those limits so that models built per residual stay cheap.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <type_traits>
#include <vector>

namespace dualspec {

namespace camera_internal {

/// The value of a scalar without derivatives: itself for double, `.a` for ceres::Jet (duck-typed,
/// so no Ceres include). Validity limits and branch choices are thresholds on values, never
/// differentiated.
template <typename T>
double ScalarPart(const T& x) {
  if constexpr (std::is_arithmetic_v<T>) {
    return static_cast<double>(x);
  } else {
    return ScalarPart(x.a);
  }
}

/// p(x) = c[0] + c[1] x + ... + c[N-1] x^(N-1).
template <std::size_t N>
using Polynomial = std::array<double, N>;

template <std::size_t N>
double Evaluate(const Polynomial<N>& c, double x) {
  double value = 0.0;
  for (std::size_t i = N; i-- > 0;) value = value * x + c[i];
  return value;
}

template <std::size_t N>
Polynomial<(N > 0 ? N - 1 : 0)> Derivative(const Polynomial<N>& c) {
  Polynomial<(N > 0 ? N - 1 : 0)> d{};
  for (std::size_t i = 1; i < N; ++i) d[i - 1] = static_cast<double>(i) * c[i];
  return d;
}

/// The root of p in [lo, hi], where p is monotonic and p(lo), p(hi) have opposite signs: Newton
/// steps while they stay inside the shrinking bracket, bisection otherwise.
template <std::size_t N>
double MonotonicRoot(const Polynomial<N>& c, double lo, double hi) {
  const auto slope = Derivative(c);
  const bool negative_at_lo = Evaluate(c, lo) < 0.0;
  double x = 0.5 * (lo + hi);
  for (int iteration = 0; iteration < 200; ++iteration) {
    const double value = Evaluate(c, x);
    if (value == 0.0) return x;
    ((value < 0.0) == negative_at_lo ? lo : hi) = x;
    double next = x - value / Evaluate(slope, x);
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);  // also catches a zero slope
    if (std::abs(next - x) <= 1e-16 * std::max(1.0, std::abs(x)) || next == lo || next == hi) {
      return next;
    }
    x = next;
  }
  return x;
}

/// Writes the real roots of p in the open interval (lo, hi) in ascending order and returns
/// their number. p is cut at its critical points (the roots of p', recursively) into monotonic
/// pieces, and each piece that changes sign holds exactly one root.
template <std::size_t N>
int RootsInInterval(const Polynomial<N>& c, double lo, double hi, std::array<double, N>* roots) {
  if constexpr (N < 2) {
    return 0;  // a constant
  } else {
    std::array<double, N - 1> critical{};
    const int num_critical = RootsInInterval(Derivative(c), lo, hi, &critical);
    int num_roots = 0;
    double a = lo;
    for (int i = 0; i <= num_critical; ++i) {
      const double b = i < num_critical ? critical[i] : hi;
      const double value_a = Evaluate(c, a);
      const double value_b = Evaluate(c, b);
      if (value_b == 0.0) {
        if (b < hi) (*roots)[num_roots++] = b;
      } else if ((value_a < 0.0 && value_b > 0.0) || (value_a > 0.0 && value_b < 0.0)) {
        (*roots)[num_roots++] = MonotonicRoot(c, a, b);
      }
      a = b;
    }
    return num_roots;
  }
}

/// The smallest x in [0, hi] with p(x) <= 0, for p(0) > 0; hi when p > 0 on all of [0, hi].
/// Exact up to round-off (no sampling), so a narrow dip below zero is not missed.
template <std::size_t N>
double FirstNonPositive(const Polynomial<N>& c, double hi) {
  std::array<double, (N > 0 ? N - 1 : 0)> critical{};
  const int num_critical = RootsInInterval(Derivative(c), 0.0, hi, &critical);
  double a = 0.0;
  for (int i = 0; i <= num_critical; ++i) {
    const double b = i < num_critical ? critical[i] : hi;
    const double value_b = Evaluate(c, b);
    if (value_b <= 0.0) return value_b == 0.0 ? b : MonotonicRoot(c, a, b);
    a = b;  // p is monotonic on [a, b] and positive at both ends, hence on all of it
  }
  return hi;
}

/// The last few results of an expensive pure function of N doubles, for one thread (declare it
/// static thread_local). Ceres builds a model from the same intrinsics for every residual, so all
/// but the first validity-limit computation per parameter update become a lookup.
template <std::size_t N, typename Value>
class ResultCache {
 public:
  template <typename Compute>
  Value Get(const std::array<double, N>& key, Compute compute) {
    for (const Entry& entry : entries_) {
      if (entry.valid && entry.key == key) return entry.value;
    }
    Entry& entry = entries_[next_];
    next_ = (next_ + 1) % kSize;
    entry = {true, key, compute()};
    return entry.value;
  }

 private:
  static constexpr int kSize = 4;  // e.g. a visible and a thermal camera, plus headroom
  struct Entry {
    bool valid = false;
    std::array<double, N> key{};
    Value value{};
  };
  std::array<Entry, kSize> entries_{};
  int next_ = 0;
};

}  // namespace camera_internal

}  // namespace dualspec
