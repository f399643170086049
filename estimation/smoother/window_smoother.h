// Sliding-window (fixed-lag) smoother (docs/smoother.md). Nodes as in the batch smoother
// (smoother_graph.h), processed in time order; the window holds the newest
// `options.window_size` nodes:
//   1. a new node is predicted from the previous one through the IMU and added with its IMU,
//      bias-walk and VO residuals; the window is solved (dense Schur, a few iterations);
//   2. when the window is over-full, its oldest node is emitted (its estimate and its marginal
//      covariance in the window) and marginalised: the residuals touching it (its prior, its VO
//      rows that pass the chi-square gate, the IMU and bias-walk residuals to the next node) are
//      linearised at the current estimate, the oldest node is eliminated by a Schur complement,
//      and what remains becomes a Gaussian prior (MarginalPriorResidual) on the next node.
// Extrinsics and time offsets are held at sensors.yaml's values in the window (the batch
// smoother estimates them).
#pragma once

#include <memory>

#include "estimation/filter/ekf_runner.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/smoother/smoother_graph.h"

namespace dualspec::smoother {

/// Incremental fixed-lag smoother over a node graph: Push nodes in order, Finish at the end.
/// Exposed for the benchmark of one window update.
class WindowSmoother {
 public:
  WindowSmoother(const io::AslDataset& dataset, const SmootherGraph& graph,
                 const SmootherOptions& options);
  ~WindowSmoother();
  WindowSmoother(const WindowSmoother&) = delete;
  WindowSmoother& operator=(const WindowSmoother&) = delete;

  /// Adds node k (k = 0, 1, ... in order; node 0 with `initial` and the first-state prior, later
  /// ones predicted from their predecessor), solves the window and emits/marginalises the oldest
  /// node when the window is over-full.
  void PushNode(int k, const NodeBlocks* initial = nullptr);
  /// Emits the nodes still in the window (with their covariances in the final window).
  void Finish();
  /// Emitted so far: nodes, covariances and row statuses.
  SmootherResult& Result() { return result_; }
  /// The latest estimate of the newest node.
  filter::NavState Latest() const;
  int NumNodesInWindow() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  SmootherResult result_;
};

/// Runs the window smoother over `dataset`; the EKF run gives the first node's initial value
/// and the start time. filter::EkfInputError as RunBatchSmoother.
SmootherResult RunWindowSmoother(const io::AslDataset& dataset, const filter::EkfRunResult& ekf,
                                 const SmootherOptions& options);

}  // namespace dualspec::smoother
