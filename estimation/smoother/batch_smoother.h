// Batch smoother (docs/smoother.md): every node of the run in one Ceres problem (sparse normal
// Cholesky), initialised from the EKF's trajectory:
//   - preintegrated IMU and bias random walk between consecutive nodes,
//   - every VO row through T_I_C of its camera (Huber loss at the chi-square gate), optionally
//     with T_I_C and a time offset per camera estimated under priors,
//   - a loose prior on the first state.
// Solve, drop the VO rows whose chi-square at the solution is above the gate, re-preintegrate
// at the solved biases, solve again; check the rows against the wider re-check gate and solve a
// third time only if one is outside it; then the marginal covariances of the nodes (and of the
// estimated calibration) by selected inversion (selected_inversion.h).
#pragma once

#include "estimation/filter/ekf_runner.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/smoother/smoother_graph.h"

namespace dualspec::smoother {

/// Runs the batch smoother over `dataset`, initialised from `ekf` (a standard-variant EKF run over
/// the same dataset). CHECK-fails on invalid options; filter::EkfInputError when the EKF run has
/// no state or the dataset no IMU.
SmootherResult RunBatchSmoother(const io::AslDataset& dataset, const filter::EkfRunResult& ekf,
                                const SmootherOptions& options);

}  // namespace dualspec::smoother
