#include "estimation/filter/chi_square.h"

#include <glog/logging.h>

#include <cmath>
#include <limits>

namespace dualspec::filter {
namespace {

constexpr int kMaxIterations = 100000;
constexpr double kTiny = 1e-300;
constexpr double kEps = 1e-16;

// P(a, x) by its power series, converging fast for x < a + 1:
//   P(a, x) = x^a e^-x / Gamma(a + 1) * sum_n x^n / ((a + 1) ... (a + n)).
double LowerGammaSeries(double a, double x) {
  double term = 1.0 / a;
  double sum = term;
  for (int n = 1; n < kMaxIterations; ++n) {
    term *= x / (a + n);
    sum += term;
    if (std::abs(term) < std::abs(sum) * kEps) break;
  }
  return sum * std::exp(-x + a * std::log(x) - std::lgamma(a));
}

// Q(a, x) = 1 - P(a, x) by its continued fraction (modified Lentz), for x >= a + 1.
double UpperGammaContinuedFraction(double a, double x) {
  double b = x + 1.0 - a;
  double c = 1.0 / kTiny;
  double d = 1.0 / b;
  double h = d;
  for (int n = 1; n < kMaxIterations; ++n) {
    const double an = -n * (n - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < kTiny) d = kTiny;
    c = b + an / c;
    if (std::abs(c) < kTiny) c = kTiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < kEps) break;
  }
  return std::exp(-x + a * std::log(x) - std::lgamma(a)) * h;
}

}  // namespace

double RegularizedLowerGamma(double a, double x) {
  CHECK(a > 0.0) << "RegularizedLowerGamma: a must be positive, got " << a;
  if (!(x > 0.0)) return 0.0;
  if (std::isinf(x)) return 1.0;
  if (x < a + 1.0) return LowerGammaSeries(a, x);
  return 1.0 - UpperGammaContinuedFraction(a, x);
}

double ChiSquareCdf(double x, double dof) { return RegularizedLowerGamma(0.5 * dof, 0.5 * x); }

double ChiSquareQuantile(double probability, double dof) {
  CHECK(probability > 0.0 && probability < 1.0)
      << "ChiSquareQuantile: probability must be in (0, 1), got " << probability;
  CHECK(dof > 0.0) << "ChiSquareQuantile: dof must be positive, got " << dof;
  // Bracket, then bisect: the CDF is monotone, and 200 halvings reach double precision from any
  // bracket; the cost is irrelevant (thresholds are computed once).
  double lo = 0.0;
  double hi = dof + 10.0 * std::sqrt(2.0 * dof) + 10.0;
  while (ChiSquareCdf(hi, dof) < probability) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-13 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    if (ChiSquareCdf(mid, dof) < probability) {
      lo = mid;
    } else {
      hi = mid;
    }
  }
  return 0.5 * (lo + hi);
}

}  // namespace dualspec::filter
