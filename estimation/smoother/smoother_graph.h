// What the batch and window smoothers share (docs/smoother.md): where the states go (nodes),
// which VO row belongs to which node, their initial values from the EKF, the parameter blocks of
// a node, the IMU-rate trajectory between the solved nodes, and the conversion of a smoother run
// into the EKF's run record, so that the same writers and metrics serve every mode.
//
// Nodes sit at IMU sample times: one at (the sample nearest to) every VO row, rows closer than
// `min_node_separation_s` to the previous node share it, and extra nodes every
// `max_node_interval_s` where no VO arrives (blind periods are reconstructed from the IMU alone).
// A VO row's residual brings its node to the row's own instant (VoPoseResidual), so nothing is
// interpolated. Consecutive nodes are at least two IMU intervals apart (over one, the IMU factor's
// covariance is singular) and a row is at most 50 ms from its node (docs/smoother.md, "Nodes").
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "estimation/filter/ekf_runner.h"
#include "estimation/filter/filter_types.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/models/imu/preintegration.h"
#include "estimation/smoother/residuals.h"

namespace dualspec::smoother {

/// The batch's marginal covariances: the selected inversion of the chain's information
/// (selected_inversion.h, O(N)), or ceres::Covariance as a cross-check (SPARSE_QR: the former
/// path, slow on long runs; DENSE_SVD: a dense inverse, small problems only).
enum class CovarianceAlgorithm { kSelectedInversion, kCeresSparseQr, kCeresDenseSvd };

struct SmootherOptions {
  double max_node_interval_s = 0.5;     ///< a node at least this often, VO or not
  double min_node_separation_s = 0.05;  ///< VO rows closer than this to a node share it
  /// Estimate T_I_C of camera c (with a prior at sensors.yaml's value).
  std::array<bool, io::kDatasetCameras> estimate_extrinsic = {false, false};
  /// Estimate the time offset td of camera c (t_imu = t_camera + td), prior N(0, sigma^2).
  std::array<bool, io::kDatasetCameras> estimate_time_offset = {false, false};
  double extrinsic_rotation_sigma = 0.05;  ///< rad, prior of an estimated T_I_C
  double extrinsic_position_sigma = 0.02;  ///< m
  double time_offset_sigma = 0.1;          ///< s
  /// Prior of the first state (like the EKF's InitPrior): velocity and biases about zero; the
  /// pose about the EKF's first pose, loose.
  double prior_attitude_sigma = 0.5;    ///< rad
  double prior_position_sigma = 10.0;   ///< m
  double prior_velocity_sigma = 1.0;    ///< m/s
  double prior_gyro_bias_sigma = 0.01;  ///< rad/s
  double prior_accel_bias_sigma = 0.1;  ///< m/s^2
  /// VO rows whose chi-square (6 dof) at the solution is above this quantile are outliers
  /// (removed: the window's rows and the batch's first check); the Huber loss switches to linear
  /// at the same value.
  double gate_probability = 0.999;
  /// Batch: after the second solve a row that passed the first check is removed (and the problem
  /// solved once more) only when its chi-square is above this quantile, or above
  /// gate_probability's if that is the larger.
  /// A row that merely grazes the gate after the re-fit is an inlier's tail, not a masked
  /// outlier (those are far out), and re-solving for it cost the hour a whole pass.
  double recheck_gate_probability = 0.9999;
  int max_iterations = 50;
  /// Batch: Ceres' function and parameter tolerances of each solve.
  double function_tolerance = 1e-10;
  double parameter_tolerance = 1e-10;
  /// Batch: after the first solve an interval is re-preintegrated only when the solved biases of
  /// its first node moved further than this from the preintegration's linearisation point (the
  /// residual's first-order bias correction covers smaller moves); 0 relinearises every interval.
  double relinearise_gyro_bias = 0.0;   ///< rad/s
  double relinearise_accel_bias = 0.0;  ///< m/s^2
  int num_threads = 1;
  bool compute_covariance = true;
  /// Batch: how the marginal covariances are computed.
  CovarianceAlgorithm covariance_algorithm = CovarianceAlgorithm::kSelectedInversion;
  /// Window smoother: states in the window.
  int window_size = 10;
  /// Window smoother: iterations per window solve (the window starts near its optimum).
  int window_max_iterations = 3;

  std::string Validate() const;
};

/// A VO row and the node it is attached to.
struct VoRow {
  io::VoMeasurement row;
  int node = -1;  ///< -1: not used (status says why)
  filter::VoStatus status = filter::VoStatus::kRejectedInvalid;
  double chi2 = 0.0;  ///< at the solution (6 dof); NaN when not evaluated
};

struct SmootherGraph {
  std::vector<size_t> node_imu;             ///< IMU sample index of each node, strictly increasing
  std::vector<VoRow> rows;                  ///< every VO row of both streams, in time order
  std::vector<std::vector<int>> node_rows;  ///< rows (indices into `rows`) of each node
};

/// Places the nodes from the first IMU sample at or after t_start_ns to the last IMU sample.
/// Rows before t_start_ns are kBeforeInit, rows outside the IMU span or more than 50 ms from every
/// IMU sample (inside a gap) kNoImu, rows of a camera
/// without a sensors.yaml section or non-finite kRejectedInvalid; the others start as kAccepted.
/// The longest stretch without IMU samples the smoothers bridge with one preintegrated step.
inline constexpr double kMaxBridgedImuGapS = 1.0;

/// What both smoothers need of their input, else filter::EkfInputError saying what to change: IMU
/// rows, an EKF state to start from, every IMU noise figure > 0 (the IMU and bias-walk residuals
/// are whitened by their inverse; a zero is an ideal sensor only the EKF can take), and no IMU gap
/// longer than kMaxBridgedImuGapS after the start (a power-down of the IMU: nothing links the
/// states on its two sides).
void CheckSmootherInput(const io::AslDataset& dataset, const filter::EkfRunResult& ekf);

SmootherGraph BuildGraph(const io::AslDataset& dataset, int64_t t_start_ns,
                         const SmootherOptions& options);

/// The parameter blocks of one node (residuals.h layouts).
struct NodeBlocks {
  std::array<double, kPoseBlockSize> pose;
  std::array<double, kSpeedBiasSize> speed_bias;

  filter::NavState State(int64_t t_ns) const;
  void Set(const filter::NavState& state);
};

/// Initial values at the nodes: the EKF state at the node's IMU sample (the nearest record).
std::vector<NodeBlocks> InitialNodesFromEkf(const filter::EkfRunResult& ekf,
                                            const io::AslDataset& dataset,
                                            const SmootherGraph& graph);

/// Preintegration of the IMU samples of node k to node k + 1, linearised at `bias`.
PreintegratedImu PreintegrateInterval(const io::AslDataset& dataset, const SmootherGraph& graph,
                                      int k, const ImuBias& bias);

/// The VO residual of graph.rows[r] against the initial state of its node (range taken there).
ceres::CostFunction* MakeVoResidual(const io::AslDataset& dataset, const SmootherGraph& graph,
                                    int r, const NodeBlocks& node_initial);

/// The prior of the first state (SmootherOptions' sigmas).
ceres::CostFunction* MakeFirstStatePrior(const NodeBlocks& initial, const SmootherOptions& o);

/// One Ceres solve of the batch (from its Summary), wall clock.
struct SolverPass {
  int iterations = 0;
  double total_s = 0.0;          ///< the whole Solve call
  double preprocessor_s = 0.0;   ///< incl. the fill-reducing ordering
  double linear_solver_s = 0.0;  ///< factorisations and solves
  double residual_s = 0.0;       ///< residual-only evaluations
  double jacobian_s = 0.0;       ///< residual + Jacobian evaluations
  double initial_cost = 0.0;
  double final_cost = 0.0;
  int outliers_removed = 0;  ///< VO rows rejected after this pass
};

/// Where the batch's time went (for the budget in docs/smoother.md), wall clock.
struct SmootherTiming {
  std::vector<SolverPass> passes;
  double build_s = 0.0;                ///< problem construction incl. the first preintegration
  double preintegration_s = 0.0;       ///< re-preintegration at the solved biases
  int relinearised = 0;                ///< intervals re-preintegrated
  double outliers_s = 0.0;             ///< chi-square of every row, removals
  double covariance_jacobian_s = 0.0;  ///< Problem::Evaluate for the marginals
};

/// What a smoother run produced.
struct SmootherResult {
  std::string name;  ///< "batch smoother", "window smoother"
  std::vector<filter::NavState> nodes;
  /// 15x15 marginal covariance of each node (error-state order); empty when not computed.
  std::vector<Matrix15d> node_covariances;
  std::vector<VoRow> rows;
  SmootherGraph graph;
  /// Calibration: T_I_C and time offset per camera, estimated or as given.
  std::array<SE3d, io::kDatasetCameras> T_I_C;
  std::array<Matrix6d, io::kDatasetCameras> T_I_C_covariance;  ///< zero when not estimated
  std::array<double, io::kDatasetCameras> time_offset_s = {0.0, 0.0};
  std::array<double, io::kDatasetCameras> time_offset_sigma_s = {0.0, 0.0};
  /// What the run estimated (requested in SmootherOptions and the camera had VO rows).
  std::array<bool, io::kDatasetCameras> extrinsic_estimated = {false, false};
  std::array<bool, io::kDatasetCameras> time_offset_estimated = {false, false};
  /// The sigmas of the estimated calibration were computed (false: the covariances failed or
  /// were not asked for).
  bool calibration_sigma_available = false;
  int solver_iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double solve_seconds = 0.0;       ///< optimisation(s), wall clock
  double covariance_seconds = 0.0;  ///< marginal covariances, wall clock
  SmootherTiming timing;            ///< batch only
  std::vector<std::string> warnings;
};

/// The run in the EKF's record format: the state at every IMU sample from the first node to the
/// last (the IMU propagated from node k with its bias, the mismatch at node k + 1 spread linearly
/// over the interval so that the trajectory passes through every node), sigmas interpolated
/// linearly between the nodes' marginal sigmas, the nodes' full covariances as the NEES samples,
/// and one update record per VO row (accepted / rejected_gate with its chi-square as NIS).
filter::EkfRunResult ToRunRecord(const SmootherResult& result, const io::AslDataset& dataset);

/// calibration.yaml (docs/smoother.md): per camera T_I_C and the time offset as the run used
/// them, whether each was estimated, and the 1-sigmas of the estimated ones (.nan when
/// unavailable).
std::string FormatCalibrationYaml(const SmootherResult& result);

/// The estimated calibration for the command line, a line per estimate; empty when none.
std::string SummarizeCalibration(const SmootherResult& result);

/// "cam1", "cam0,cam1" or "" into which cameras; false with `problem` set for anything else.
bool ParseCameraList(const std::string& text, std::array<bool, io::kDatasetCameras>* cameras,
                     std::string* problem);

}  // namespace dualspec::smoother
