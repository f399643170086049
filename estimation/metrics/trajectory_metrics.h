// Accuracy and consistency of an estimated trajectory against ground truth (docs/ekf.md,
// "Metrics"). T is the target frame and the estimate is absolute in it, so nothing is aligned:
// errors are taken as they are, at the estimate's timestamps, with the ground truth interpolated
// there (linear in position, velocity and biases, slerp in attitude).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "estimation/filter/filter_types.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/io/tum.h"

namespace dualspec::metrics {

/// Ground truth at any instant inside its time span.
class GroundTruthInterpolator {
 public:
  /// `states` must be sorted by strictly increasing t_ns (as ReadGroundTruthCsv guarantees).
  explicit GroundTruthInterpolator(std::vector<io::GroundTruthState> states);

  bool Empty() const { return states_.empty(); }
  /// t_ns within [first, last] of the ground truth.
  bool Covers(int64_t t_ns) const;
  /// The state at t_ns; Covers(t_ns) must hold (CHECK). Exact at the ground-truth timestamps.
  io::GroundTruthState At(int64_t t_ns) const;

 private:
  std::vector<io::GroundTruthState> states_;
};

/// Absolute trajectory error, no alignment.
struct AteResult {
  size_t count = 0;    ///< estimate poses compared
  size_t skipped = 0;  ///< estimate poses outside the ground-truth time span
  double position_rms_m = 0.0;
  double position_max_m = 0.0;
  double rotation_rms_deg = 0.0;  ///< angle of R_est^T R_true
  double rotation_max_deg = 0.0;
  int64_t final_t_ns = 0;  ///< the last compared pose
  double final_position_error_m = 0.0;
  double final_rotation_error_deg = 0.0;
};
AteResult ComputeAte(const std::vector<io::StampedPose>& estimate,
                     const GroundTruthInterpolator& ground_truth);

/// An estimate with its covariance in the filters' error-state order (filter_types.h); 9x9 or
/// 15x15.
struct NeesSample {
  filter::NavState state;
  Eigen::MatrixXd covariance;
};

/// truth (-) estimate in the filters' error convention, first `dim` (9 or 15) components:
/// [Log(R_est^T R_true), p_true - p_est, v_true - v_est, b_g_true - b_g_est, b_a_true - b_a_est].
Eigen::VectorXd StateError(const filter::NavState& estimate, const io::GroundTruthState& truth,
                           int dim);

/// NEES e^T P^-1 e of one block over a run.
struct NeesStats {
  int dof = 0;
  size_t count = 0;
  double mean = 0.0;  ///< expected: dof, for a consistent filter
  /// Fraction of samples inside the two-sided 95% interval of chi^2(dof) (expected ~0.95; the
  /// samples of one run are correlated in time, so this is a diagnostic, not a test).
  double fraction_in_95 = 0.0;
};
struct NeesResult {
  NeesStats full;  ///< 15 dof when biases are estimated, 9 otherwise
  NeesStats attitude;
  NeesStats position;
  NeesStats velocity;
  size_t skipped = 0;  ///< samples outside the ground truth, or with a singular covariance block
};
NeesResult ComputeNees(const std::vector<NeesSample>& samples,
                       const GroundTruthInterpolator& ground_truth);

/// The NEES of one error vector under one covariance (LDLT; NaN when P is not positive definite).
double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& covariance);

/// Two-sided band [lo, hi] that the mean of `n` independent chi^2(dof) values falls in with
/// probability `probability` (the mean of n is chi^2(n dof) / n).
std::pair<double, double> MeanChiSquareBand(int dof, size_t n, double probability = 0.95);

struct EkfMetrics {
  AteResult ate;
  NeesResult nees;
};

/// metrics.yaml (docs/ekf.md, "Outputs").
std::string FormatMetricsYaml(const EkfMetrics& metrics);

}  // namespace dualspec::metrics
