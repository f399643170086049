// Chi-square distribution: CDF and quantile for any positive number of degrees of freedom.
// Used for the EKF's innovation gate (6 dof) and for NEES consistency bands (docs/ekf.md).
#pragma once

namespace dualspec::filter {

/// Regularised lower incomplete gamma function P(a, x), a > 0, x >= 0.
double RegularizedLowerGamma(double a, double x);

/// P(X <= x) for X ~ chi^2 with `dof` degrees of freedom (dof > 0).
double ChiSquareCdf(double x, double dof);

/// x with ChiSquareCdf(x, dof) = probability, 0 < probability < 1 (relative accuracy ~1e-12).
double ChiSquareQuantile(double probability, double dof);

}  // namespace dualspec::filter
