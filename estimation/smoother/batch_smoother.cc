#include "estimation/smoother/batch_smoother.h"

#include <ceres/ceres.h>
#include <glog/logging.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <utility>

#include "estimation/filter/chi_square.h"
#include "estimation/smoother/selected_inversion.h"

namespace dualspec::smoother {
namespace {

using Clock = std::chrono::steady_clock;

constexpr char kRankDeficient[] =
    "the marginal covariances could not be computed (rank-deficient problem): sigma.csv and NEES "
    "are left out";

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

ImuBias BiasOf(const NodeBlocks& n) {
  ImuBias b;
  b.b_g = Eigen::Vector3d(n.speed_bias[3], n.speed_bias[4], n.speed_bias[5]);
  b.b_a = Eigen::Vector3d(n.speed_bias[6], n.speed_bias[7], n.speed_bias[8]);
  return b;
}

class BatchProblem {
 public:
  BatchProblem(const io::AslDataset& dataset, SmootherGraph graph, std::vector<NodeBlocks> nodes,
               const SmootherOptions& options)
      : dataset_(dataset), graph_(std::move(graph)), nodes_(std::move(nodes)), options_(options) {
    ceres::Problem::Options po;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.enable_fast_removal = true;  // outliers and the relinearised IMU residuals are replaced
    problem_ = std::make_unique<ceres::Problem>(po);
    gate_ = filter::ChiSquareQuantile(options.gate_probability, 6.0);
    recheck_gate_ = filter::ChiSquareQuantile(
        std::max(options.recheck_gate_probability, options.gate_probability), 6.0);
    huber_ = std::make_unique<ceres::HuberLoss>(std::sqrt(gate_));
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (dataset.sensors.cams[c])
        PoseToBlock(dataset.sensors.cams[c]->T_I_C, extrinsic_[c].data());
      else
        PoseToBlock(SE3d(), extrinsic_[c].data());
    }
    initial_nodes_ = nodes_;
    Build();
  }

  void Build() {
    const int num_nodes = static_cast<int>(nodes_.size());
    for (int k = 0; k < num_nodes; ++k) {
      problem_->AddParameterBlock(nodes_[k].pose.data(), kPoseBlockSize, &pose_manifold_);
      problem_->AddParameterBlock(nodes_[k].speed_bias.data(), kSpeedBiasSize);
    }
    problem_->AddResidualBlock(MakeFirstStatePrior(nodes_[0], options_), nullptr,
                               nodes_[0].pose.data(), nodes_[0].speed_bias.data());
    imu_blocks_.assign(num_nodes > 0 ? num_nodes - 1 : 0, nullptr);
    lin_bias_.resize(imu_blocks_.size());
    for (int k = 0; k + 1 < num_nodes; ++k) {
      AddImuResidual(k);
      const double dt = 1e-9 * static_cast<double>(dataset_.imu[graph_.node_imu[k + 1]].t_ns -
                                                   dataset_.imu[graph_.node_imu[k]].t_ns);
      problem_->AddResidualBlock(ImuBiasWalkResidual::Create(dataset_.sensors.imu, dt), nullptr,
                                 nodes_[k].speed_bias.data(), nodes_[k + 1].speed_bias.data());
    }
    bool camera_used[io::kDatasetCameras] = {false, false};
    vo_blocks_.assign(graph_.rows.size(), nullptr);
    for (size_t r = 0; r < graph_.rows.size(); ++r) {
      const VoRow& row = graph_.rows[r];
      if (row.node < 0) continue;
      const int c = row.row.camera;
      NodeBlocks& n = nodes_[row.node];
      vo_blocks_[r] = problem_->AddResidualBlock(
          MakeVoResidual(dataset_, graph_, static_cast<int>(r), initial_nodes_[row.node]),
          huber_.get(), n.pose.data(), n.speed_bias.data(), extrinsic_[c].data(), &time_offset_[c]);
      camera_used[c] = true;
    }
    // The chain's natural elimination order, calibration last: the information is banded
    // (arrowhead with calibration), so this order has no fill outside the band and border.
    ordering_ = std::make_shared<ceres::ParameterBlockOrdering>();
    for (int k = 0; k < num_nodes; ++k) {
      ordering_->AddElementToGroup(nodes_[k].pose.data(), k);
      ordering_->AddElementToGroup(nodes_[k].speed_bias.data(), k);
    }
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (!camera_used[c]) continue;
      ordering_->AddElementToGroup(extrinsic_[c].data(), num_nodes);
      ordering_->AddElementToGroup(&time_offset_[c], num_nodes);
      problem_->SetManifold(extrinsic_[c].data(), &pose_manifold_);
      if (options_.estimate_extrinsic[c]) {
        Vector6d sigma;
        sigma << Eigen::Vector3d::Constant(options_.extrinsic_rotation_sigma),
            Eigen::Vector3d::Constant(options_.extrinsic_position_sigma);
        problem_->AddResidualBlock(
            PosePriorResidual::Create(dataset_.sensors.cams[c]->T_I_C,
                                      Matrix6d(sigma.cwiseAbs2().asDiagonal())),
            nullptr, extrinsic_[c].data());
        extrinsic_estimated_[c] = true;
      } else {
        problem_->SetParameterBlockConstant(extrinsic_[c].data());
      }
      if (options_.estimate_time_offset[c]) {
        problem_->AddResidualBlock(ScalarPriorResidual::Create(0.0, options_.time_offset_sigma),
                                   nullptr, &time_offset_[c]);
        offset_estimated_[c] = true;
      } else {
        problem_->SetParameterBlockConstant(&time_offset_[c]);
      }
    }
  }

  void AddImuResidual(int k) {
    if (imu_blocks_[k] != nullptr) problem_->RemoveResidualBlock(imu_blocks_[k]);
    lin_bias_[k] = BiasOf(nodes_[k]);
    const PreintegratedImu pim = PreintegrateInterval(dataset_, graph_, k, lin_bias_[k]);
    imu_blocks_[k] = problem_->AddResidualBlock(
        ImuPreintegrationResidual::Create(pim), nullptr, nodes_[k].pose.data(),
        nodes_[k].speed_bias.data(), nodes_[k + 1].pose.data(), nodes_[k + 1].speed_bias.data());
  }

  void Solve(SmootherResult* result) {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.max_num_iterations = options_.max_iterations;
    so.num_threads = options_.num_threads;
    so.function_tolerance = options_.function_tolerance;
    so.gradient_tolerance = 1e-12;
    so.parameter_tolerance = options_.parameter_tolerance;
    so.logging_type = ceres::SILENT;
    // Every pass starts near its optimum (the EKF's trajectory, then the previous solution), so
    // an almost undamped Gauss-Newton step converges quadratically; the default radius (1e4)
    // damped the chain's long-wavelength modes and took 8-9 linearly converging iterations.
    so.initial_trust_region_radius = 1e10;
    so.linear_solver_ordering = ordering_;
    ceres::Solver::Summary summary;
    const Clock::time_point start = Clock::now();
    ceres::Solve(so, problem_.get(), &summary);
    SolverPass pass;
    pass.iterations = static_cast<int>(summary.iterations.size());
    pass.total_s = SecondsSince(start);
    pass.preprocessor_s = summary.preprocessor_time_in_seconds;
    pass.linear_solver_s = summary.linear_solver_time_in_seconds;
    pass.residual_s = summary.residual_evaluation_time_in_seconds;
    pass.jacobian_s = summary.jacobian_evaluation_time_in_seconds;
    pass.initial_cost = summary.initial_cost;
    pass.final_cost = summary.final_cost;
    result->timing.passes.push_back(pass);
    if (result->solver_iterations == 0) result->initial_cost = summary.initial_cost;
    result->solver_iterations += pass.iterations;
    result->final_cost = summary.final_cost;
    if (summary.termination_type == ceres::FAILURE)
      result->warnings.push_back("solver failed: " + summary.message);
  }

  // chi-square of each VO row at the current estimate; rows above `gate` are removed.
  int RejectOutliers(double gate) {
    int removed = 0;
    for (size_t r = 0; r < graph_.rows.size(); ++r) {
      VoRow& row = graph_.rows[r];
      if (vo_blocks_[r] == nullptr) continue;
      row.chi2 = Chi2(r);
      if (row.chi2 > gate) {
        problem_->RemoveResidualBlock(vo_blocks_[r]);
        vo_blocks_[r] = nullptr;
        row.status = filter::VoStatus::kRejectedGate;
        ++removed;
      }
    }
    return removed;
  }

  double Chi2(size_t r) const {
    const VoRow& row = graph_.rows[r];
    const int c = row.row.camera;
    std::unique_ptr<ceres::CostFunction> cost(
        MakeVoResidual(dataset_, graph_, static_cast<int>(r), initial_nodes_[row.node]));
    const NodeBlocks& n = nodes_[row.node];
    const double* blocks[] = {n.pose.data(), n.speed_bias.data(), extrinsic_[c].data(),
                              &time_offset_[c]};
    Vector6d res;
    cost->Evaluate(blocks, res.data(), nullptr);
    return res.squaredNorm();
  }

  double gate() const { return gate_; }
  double recheck_gate() const { return recheck_gate_; }

  // Re-preintegrates the intervals whose first node's biases left the linearisation point by
  // more than the thresholds; returns how many.
  int Relinearise() {
    int count = 0;
    for (size_t k = 0; k < imu_blocks_.size(); ++k) {
      const ImuBias b = BiasOf(nodes_[k]);
      if ((b.b_g - lin_bias_[k].b_g).lpNorm<Eigen::Infinity>() <= options_.relinearise_gyro_bias &&
          (b.b_a - lin_bias_[k].b_a).lpNorm<Eigen::Infinity>() <= options_.relinearise_accel_bias &&
          (options_.relinearise_gyro_bias > 0.0 || options_.relinearise_accel_bias > 0.0))
        continue;
      AddImuResidual(static_cast<int>(k));
      ++count;
    }
    return count;
  }

  // Marginals by the selected inversion of the chain's information (selected_inversion.h), the
  // estimated calibration as the arrowhead's global columns.
  bool Covariances(SmootherResult* result) {
    if (options_.covariance_algorithm != CovarianceAlgorithm::kSelectedInversion)
      return CeresCovariances(result);
    ceres::Problem::EvaluateOptions eo;
    for (NodeBlocks& n : nodes_) {
      eo.parameter_blocks.push_back(n.pose.data());
      eo.parameter_blocks.push_back(n.speed_bias.data());
    }
    // Held calibration blocks are left out of the list, so Evaluate treats them as constant.
    std::array<int, io::kDatasetCameras> extrinsic_col = {-1, -1};
    std::array<int, io::kDatasetCameras> offset_col = {-1, -1};
    int num_global = 0;
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (extrinsic_estimated_[c]) {
        extrinsic_col[c] = num_global;
        num_global += kPoseTangentSize;
        eo.parameter_blocks.push_back(extrinsic_[c].data());
      }
      if (offset_estimated_[c]) {
        offset_col[c] = num_global++;
        eo.parameter_blocks.push_back(&time_offset_[c]);
      }
    }
    eo.num_threads = options_.num_threads;
    ceres::CRSMatrix jacobian;
    const Clock::time_point start = Clock::now();
    if (!problem_->Evaluate(eo, nullptr, nullptr, nullptr, &jacobian)) {
      result->warnings.push_back(
          "the Jacobian for the marginal covariances could not be evaluated");
      return false;
    }
    result->timing.covariance_jacobian_s = SecondsSince(start);
    ChainInformation info;
    std::string error;
    if (!ChainInformationFromJacobian(jacobian, static_cast<int>(nodes_.size()), num_global, &info,
                                      &error)) {
      result->warnings.push_back("marginal covariances: " + error);
      return false;
    }
    ChainMarginals marginals;
    if (!ChainMarginalCovariances(info, &marginals)) {
      result->warnings.push_back(kRankDeficient);
      return false;
    }
    result->node_covariances = std::move(marginals.node);
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (extrinsic_col[c] >= 0)
        result->T_I_C_covariance[c] = marginals.global.block<kPoseTangentSize, kPoseTangentSize>(
            extrinsic_col[c], extrinsic_col[c]);
      if (offset_col[c] >= 0)
        result->time_offset_sigma_s[c] =
            std::sqrt(std::max(marginals.global(offset_col[c], offset_col[c]), 0.0));
    }
    result->calibration_sigma_available = true;
    return true;
  }

  // The cross-check (SmootherOptions::covariance_algorithm).
  bool CeresCovariances(SmootherResult* result) {
    ceres::Covariance::Options co;
    co.algorithm_type = options_.covariance_algorithm == CovarianceAlgorithm::kCeresDenseSvd
                            ? ceres::DENSE_SVD
                            : ceres::SPARSE_QR;
    co.num_threads = options_.num_threads;
    ceres::Covariance covariance(co);
    std::vector<std::pair<const double*, const double*>> blocks;
    for (const NodeBlocks& n : nodes_) {
      blocks.emplace_back(n.pose.data(), n.pose.data());
      blocks.emplace_back(n.pose.data(), n.speed_bias.data());
      blocks.emplace_back(n.speed_bias.data(), n.speed_bias.data());
    }
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (extrinsic_estimated_[c]) blocks.emplace_back(extrinsic_[c].data(), extrinsic_[c].data());
      if (offset_estimated_[c]) blocks.emplace_back(&time_offset_[c], &time_offset_[c]);
    }
    if (!covariance.Compute(blocks, problem_.get())) {
      result->warnings.push_back(kRankDeficient);
      return false;
    }
    result->node_covariances.resize(nodes_.size());
    for (size_t k = 0; k < nodes_.size(); ++k) {
      const NodeBlocks& n = nodes_[k];
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> pp;
      Eigen::Matrix<double, 6, 9, Eigen::RowMajor> ps;
      Eigen::Matrix<double, 9, 9, Eigen::RowMajor> ss;
      covariance.GetCovarianceBlockInTangentSpace(n.pose.data(), n.pose.data(), pp.data());
      covariance.GetCovarianceBlockInTangentSpace(n.pose.data(), n.speed_bias.data(), ps.data());
      covariance.GetCovarianceBlockInTangentSpace(n.speed_bias.data(), n.speed_bias.data(),
                                                  ss.data());
      Matrix15d& P = result->node_covariances[k];
      P.topLeftCorner<6, 6>() = pp;
      P.topRightCorner<6, 9>() = ps;
      P.bottomLeftCorner<9, 6>() = ps.transpose();
      P.bottomRightCorner<9, 9>() = ss;
    }
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      if (extrinsic_estimated_[c]) {
        Eigen::Matrix<double, 6, 6, Eigen::RowMajor> e;
        covariance.GetCovarianceBlockInTangentSpace(extrinsic_[c].data(), extrinsic_[c].data(),
                                                    e.data());
        result->T_I_C_covariance[c] = e;
      }
      if (offset_estimated_[c]) {
        double v = 0.0;
        covariance.GetCovarianceBlock(&time_offset_[c], &time_offset_[c], &v);
        result->time_offset_sigma_s[c] = std::sqrt(std::max(v, 0.0));
      }
    }
    result->calibration_sigma_available = true;
    return true;
  }

  void Export(SmootherResult* result) {
    for (size_t r = 0; r < graph_.rows.size(); ++r)
      if (graph_.rows[r].node >= 0) graph_.rows[r].chi2 = Chi2(r);
    result->nodes.resize(nodes_.size());
    for (size_t k = 0; k < nodes_.size(); ++k)
      result->nodes[k] = nodes_[k].State(dataset_.imu[graph_.node_imu[k]].t_ns);
    result->graph = graph_;
    result->rows = graph_.rows;
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      result->T_I_C[c] = PoseFromBlock(extrinsic_[c].data());
      result->time_offset_s[c] = time_offset_[c];
      result->extrinsic_estimated[c] = extrinsic_estimated_[c];
      result->time_offset_estimated[c] = offset_estimated_[c];
    }
  }

 private:
  const io::AslDataset& dataset_;
  SmootherGraph graph_;
  std::vector<NodeBlocks> nodes_;
  std::vector<NodeBlocks> initial_nodes_;
  SmootherOptions options_;
  PoseManifold pose_manifold_;
  std::unique_ptr<ceres::HuberLoss> huber_;
  std::unique_ptr<ceres::Problem> problem_;
  double gate_ = 0.0;
  double recheck_gate_ = 0.0;
  std::shared_ptr<ceres::ParameterBlockOrdering> ordering_;
  std::array<std::array<double, kPoseBlockSize>, io::kDatasetCameras> extrinsic_;
  std::array<double, io::kDatasetCameras> time_offset_ = {0.0, 0.0};
  std::array<bool, io::kDatasetCameras> extrinsic_estimated_ = {false, false};
  std::array<bool, io::kDatasetCameras> offset_estimated_ = {false, false};
  std::vector<ceres::ResidualBlockId> imu_blocks_;
  std::vector<ImuBias> lin_bias_;  ///< linearisation point of each IMU residual
  std::vector<ceres::ResidualBlockId> vo_blocks_;
};

}  // namespace

SmootherResult RunBatchSmoother(const io::AslDataset& dataset, const filter::EkfRunResult& ekf,
                                const SmootherOptions& options) {
  const std::string why = options.Validate();
  CHECK(why.empty()) << "invalid smoother options: " << why;
  CheckSmootherInput(dataset, ekf);
  SmootherResult result;
  result.name = "batch smoother";
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    result.T_I_C[c] = dataset.sensors.cams[c] ? dataset.sensors.cams[c]->T_I_C : SE3d();
    result.T_I_C_covariance[c].setZero();
  }
  SmootherGraph graph = BuildGraph(dataset, ekf.states.front().state.t_ns, options);
  if (graph.node_imu.size() < 2)
    throw filter::EkfInputError(
        "fewer than three IMU samples after the EKF's initialisation (the smoothers' states need "
        "two IMU intervals between them); use --mode ekf");
  std::vector<NodeBlocks> nodes = InitialNodesFromEkf(ekf, dataset, graph);

  const Clock::time_point start = Clock::now();
  BatchProblem problem(dataset, std::move(graph), std::move(nodes), options);
  result.timing.build_s = SecondsSince(start);
  const auto reject = [&](double gate) {
    const Clock::time_point t = Clock::now();
    const int removed = problem.RejectOutliers(gate);
    result.timing.passes.back().outliers_removed = removed;
    result.timing.outliers_s += SecondsSince(t);
    return removed;
  };
  problem.Solve(&result);
  reject(problem.gate());
  const Clock::time_point relinearise_start = Clock::now();
  result.timing.relinearised = problem.Relinearise();
  result.timing.preintegration_s += SecondsSince(relinearise_start);
  problem.Solve(&result);
  // A last check catches outliers that only stand out once the first ones are gone (masked);
  // its wider gate keeps inliers that graze the gate after the re-fit (SmootherOptions).
  if (reject(problem.recheck_gate()) > 0) problem.Solve(&result);
  result.solve_seconds = SecondsSince(start);
  if (options.compute_covariance) {
    const Clock::time_point cov_start = Clock::now();
    problem.Covariances(&result);
    result.covariance_seconds = SecondsSince(cov_start);
  }
  problem.Export(&result);
  return result;
}

}  // namespace dualspec::smoother
