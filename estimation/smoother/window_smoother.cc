#include "estimation/smoother/window_smoother.h"

#include <ceres/ceres.h>
#include <glog/logging.h>

#include <Eigen/Cholesky>
#include <Eigen/SparseCore>
#include <chrono>
#include <cmath>
#include <deque>
#include <limits>
#include <map>
#include <stdexcept>

#include "estimation/filter/chi_square.h"
#include "estimation/models/sparse_jacobian.h"
#include "estimation/smoother/selected_inversion.h"

namespace dualspec::smoother {
namespace {

ImuBias BiasOf(const NodeBlocks& n) {
  ImuBias b;
  b.b_g = Eigen::Vector3d(n.speed_bias[3], n.speed_bias[4], n.speed_bias[5]);
  b.b_a = Eigen::Vector3d(n.speed_bias[6], n.speed_bias[7], n.speed_bias[8]);
  return b;
}

// Jacobian (tangent space, sparse) of the given residual blocks w.r.t. the given parameter
// blocks, and the residual vector. Throws when a residual cannot be evaluated (non-finite state).
void Evaluate(ceres::Problem* problem, const std::vector<ceres::ResidualBlockId>& residuals,
              const std::vector<double*>& parameters, Eigen::SparseMatrix<double>* J,
              Eigen::VectorXd* r) {
  ceres::Problem::EvaluateOptions eo;
  eo.residual_blocks = residuals;
  eo.parameter_blocks = parameters;
  eo.apply_loss_function = true;
  double cost = 0.0;
  std::vector<double> res;
  ceres::CRSMatrix crs;
  if (!problem->Evaluate(eo, &cost, &res, nullptr, &crs)) {
    throw std::runtime_error(
        "window smoother: the residuals folded into the marginal prior could not be evaluated "
        "(a non-finite state); check the dataset's IMU and VO rows, or use --mode batch");
  }
  *J = SparseFromCrs(crs);
  *r = Eigen::Map<const Eigen::VectorXd>(res.data(), static_cast<Eigen::Index>(res.size()));
}

}  // namespace

struct WindowSmoother::Impl {
  struct WindowNode {
    int k = 0;
    std::unique_ptr<NodeBlocks> blocks;  // stable address for Ceres
    NodeBlocks initial;                  // the value it was added with (VO ranges)
    std::vector<ceres::ResidualBlockId> own_vo;
    ceres::ResidualBlockId prior = nullptr;     // prior on this node (first or marginal)
    ceres::ResidualBlockId imu_next = nullptr;  // IMU residual to the next node
    ceres::ResidualBlockId walk_next = nullptr;
  };

  Impl(const io::AslDataset& ds, const SmootherGraph& g, const SmootherOptions& o)
      : dataset(ds), graph(g), options(o) {
    ceres::Problem::Options po;
    po.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    po.enable_fast_removal = true;  // nodes leave the window at every update
    problem = std::make_unique<ceres::Problem>(po);
    gate = filter::ChiSquareQuantile(o.gate_probability, 6.0);
    huber = std::make_unique<ceres::HuberLoss>(std::sqrt(gate));
    for (int c = 0; c < io::kDatasetCameras; ++c) {
      PoseToBlock(ds.sensors.cams[c] ? ds.sensors.cams[c]->T_I_C : SE3d(), extrinsic[c].data());
      problem->AddParameterBlock(extrinsic[c].data(), kPoseBlockSize, &pose_manifold);
      problem->SetParameterBlockConstant(extrinsic[c].data());
      problem->AddParameterBlock(&time_offset[c], 1);
      problem->SetParameterBlockConstant(&time_offset[c]);
    }
  }

  void Push(int k, const NodeBlocks* initial, SmootherResult* result) {
    WindowNode node;
    node.k = k;
    node.blocks = std::make_unique<NodeBlocks>();
    if (window.empty()) {
      CHECK(initial != nullptr) << "the first node needs an initial value";
      *node.blocks = *initial;
    } else {
      // Predicted through the IMU from the previous node's current estimate.
      const WindowNode& prev = window.back();
      CHECK_EQ(prev.k + 1, k);
      const PreintegratedImu pim =
          PreintegrateInterval(dataset, graph, prev.k, BiasOf(*prev.blocks));
      const filter::NavState s = prev.blocks->State(0);
      ImuNavState start;
      start.R_T_I = s.R_T_I;
      start.p_T_I = s.p_T_I;
      start.v_T_I = s.v_T_I;
      const ImuNavState pred = pim.Predict(start);
      filter::NavState next = s;
      next.R_T_I = pred.R_T_I;
      next.p_T_I = pred.p_T_I;
      next.v_T_I = pred.v_T_I;
      node.blocks->Set(next);
    }
    node.initial = *node.blocks;
    NodeBlocks& b = *node.blocks;
    problem->AddParameterBlock(b.pose.data(), kPoseBlockSize, &pose_manifold);
    problem->AddParameterBlock(b.speed_bias.data(), kSpeedBiasSize);
    if (window.empty()) {
      node.prior = problem->AddResidualBlock(MakeFirstStatePrior(b, options), nullptr,
                                             b.pose.data(), b.speed_bias.data());
    } else {
      WindowNode& prev = window.back();
      const PreintegratedImu pim =
          PreintegrateInterval(dataset, graph, prev.k, BiasOf(*prev.blocks));
      prev.imu_next = problem->AddResidualBlock(
          ImuPreintegrationResidual::Create(pim), nullptr, prev.blocks->pose.data(),
          prev.blocks->speed_bias.data(), b.pose.data(), b.speed_bias.data());
      prev.walk_next =
          problem->AddResidualBlock(ImuBiasWalkResidual::Create(dataset.sensors.imu, pim.DeltaT()),
                                    nullptr, prev.blocks->speed_bias.data(), b.speed_bias.data());
    }
    for (int r : graph.node_rows[k]) {
      const int c = graph.rows[r].row.camera;
      node.own_vo.push_back(problem->AddResidualBlock(
          MakeVoResidual(dataset, graph, r, node.initial), huber.get(), b.pose.data(),
          b.speed_bias.data(), extrinsic[c].data(), &time_offset[c]));
    }
    window.push_back(std::move(node));
    Solve(result);
    if (static_cast<int>(window.size()) > options.window_size) MarginalizeOldest(result);
  }

  void Solve(SmootherResult* result) {
    ceres::Solver::Options so;
    so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    so.max_num_iterations = options.window_max_iterations;
    so.initial_trust_region_radius = 1e8;  // the window starts near its optimum: Gauss-Newton steps
    so.num_threads = 1;
    so.function_tolerance = 1e-8;
    so.logging_type = ceres::SILENT;
    ceres::Solver::Summary summary;
    ceres::Solve(so, problem.get(), &summary);
    result->solver_iterations += static_cast<int>(summary.iterations.size());
    if (summary.termination_type == ceres::FAILURE)
      Warn("window solve failed: " + summary.message, result);
  }

  double Chi2(int r, const WindowNode& node) const {
    const int c = graph.rows[r].row.camera;
    std::unique_ptr<ceres::CostFunction> cost(MakeVoResidual(dataset, graph, r, node.initial));
    const double* blocks[] = {node.blocks->pose.data(), node.blocks->speed_bias.data(),
                              extrinsic[c].data(), &time_offset[c]};
    Vector6d res;
    cost->Evaluate(blocks, res.data(), nullptr);
    return res.squaredNorm();
  }

  // NaN covariances: what the window reports when its information cannot be formed.
  std::vector<Matrix15d> Unknown() const {
    return std::vector<Matrix15d>(window.size(),
                                  Matrix15d::Constant(std::numeric_limits<double>::quiet_NaN()));
  }

  // Marginal covariances (15x15) of every window node from the information of the whole window:
  // the window is a chain like the batch, so the batch's selected inversion gives them in O(N)
  // (the dense inverse of the 165x165 information was a fifth of a window update). Where the
  // information is not positive definite, it is regularised (as the marginal prior is), with a
  // warning; NaN only if even that fails.
  std::vector<Matrix15d> WindowCovariances(SmootherResult* result) {
    ceres::Problem::EvaluateOptions eo;
    for (WindowNode& n : window) {
      eo.parameter_blocks.push_back(n.blocks->pose.data());
      eo.parameter_blocks.push_back(n.blocks->speed_bias.data());
    }
    problem->GetResidualBlocks(&eo.residual_blocks);
    eo.apply_loss_function = true;
    double cost = 0.0;
    ceres::CRSMatrix jacobian;
    if (!problem->Evaluate(eo, &cost, nullptr, nullptr, &jacobian)) {
      Warn("window covariance at node " + std::to_string(window.front().k) +
               ": the Jacobian could not be evaluated",
           result);
      return Unknown();
    }
    ChainInformation info;
    ChainMarginals marginals;
    std::string error;
    if (!ChainInformationFromJacobian(jacobian, static_cast<int>(window.size()), 0, &info,
                                      &error)) {
      Warn("window covariance at node " + std::to_string(window.front().k) + ": " + error, result);
      return Unknown();
    }
    for (const double regularisation : {0.0, 1e-9, 1e-6}) {
      if (regularisation > 0.0) {
        for (Matrix15d& d : info.diagonal) d += regularisation * Matrix15d::Identity();
        Warn("window information not positive definite at node " +
                 std::to_string(window.front().k) + "; its covariance was regularised",
             result);
      }
      if (ChainMarginalCovariances(info, &marginals)) return marginals.node;
    }
    return Unknown();
  }

  // A run's warnings, at most 20 (a long run with a recurring problem would repeat one).
  static void Warn(const std::string& what, SmootherResult* result) {
    if (result->warnings.size() < 20) result->warnings.push_back(what);
  }

  void Emit(const WindowNode& node, const Matrix15d* P, SmootherResult* result) {
    result->nodes.push_back(node.blocks->State(dataset.imu[graph.node_imu[node.k]].t_ns));
    if (P != nullptr) result->node_covariances.push_back(*P);
  }

  void MarginalizeOldest(SmootherResult* result) {
    WindowNode& old = window.front();
    WindowNode& next = window[1];
    if (options.compute_covariance) {
      const Matrix15d P = WindowCovariances(result).front();
      Emit(old, &P, result);
    } else {
      Emit(old, nullptr, result);
    }
    // The residuals to fold into the prior: its own prior, its VO rows inside the gate, the IMU
    // and bias walk to the next node. Rows outside the gate are dropped (and reported).
    std::vector<ceres::ResidualBlockId> fold;
    if (old.prior) fold.push_back(old.prior);
    const std::vector<int>& rows = graph.node_rows[old.k];
    for (size_t j = 0; j < rows.size(); ++j) {
      VoRow& row = result->rows[rows[j]];
      row.chi2 = Chi2(rows[j], old);
      if (row.chi2 > gate) {
        row.status = filter::VoStatus::kRejectedGate;
      } else {
        fold.push_back(old.own_vo[j]);
      }
    }
    fold.push_back(old.imu_next);
    fold.push_back(old.walk_next);
    Eigen::SparseMatrix<double> J;
    Eigen::VectorXd r;
    Evaluate(problem.get(), fold,
             {old.blocks->pose.data(), old.blocks->speed_bias.data(), next.blocks->pose.data(),
              next.blocks->speed_bias.data()},
             &J, &r);
    const Eigen::SparseMatrix<double> Hs = J.transpose() * J;
    const Eigen::Matrix<double, 30, 30> H(Hs);
    const Eigen::Matrix<double, 30, 1> g = J.transpose() * r;
    const Matrix15d Haa = H.topLeftCorner<15, 15>();
    const Matrix15d Hab = H.topRightCorner<15, 15>();
    const Matrix15d Hbb = H.bottomRightCorner<15, 15>();
    const Eigen::LDLT<Matrix15d> Haa_ldlt(Haa);
    Matrix15d Hm = Hbb - Hab.transpose() * Haa_ldlt.solve(Hab);
    Hm = 0.5 * (Hm + Hm.transpose());
    const Vector15d gm = g.tail<15>() - Hab.transpose() * Haa_ldlt.solve(Vector15d(g.head<15>()));
    const Eigen::LLT<Matrix15d> llt(Hm);
    if (llt.info() != Eigen::Success)
      Warn("marginal prior not positive definite at node " + std::to_string(old.k) +
               "; it was regularised",
           result);
    const Eigen::LLT<Matrix15d> llt_reg(
        llt.info() == Eigen::Success ? Hm : Matrix15d(Hm + 1e-9 * Matrix15d::Identity()));
    const Matrix15d W = llt_reg.matrixU();
    const Vector15d e = W.transpose().triangularView<Eigen::Lower>().solve(gm);
    const filter::NavState s_lin = next.blocks->State(0);
    Vector9d sb_lin;
    for (int k = 0; k < 9; ++k) sb_lin[k] = next.blocks->speed_bias[k];
    // Drop the oldest node and every residual on it, then add the prior on the next. The residuals
    // go first, in a fixed order: RemoveParameterBlock would remove them in the order of a hash set
    // of their addresses, and the program's residual order (the sums in JᵀJ) would follow.
    if (old.prior) problem->RemoveResidualBlock(old.prior);
    for (ceres::ResidualBlockId vo : old.own_vo) problem->RemoveResidualBlock(vo);
    problem->RemoveResidualBlock(old.imu_next);
    problem->RemoveResidualBlock(old.walk_next);
    problem->RemoveParameterBlock(old.blocks->pose.data());
    problem->RemoveParameterBlock(old.blocks->speed_bias.data());
    if (next.prior) problem->RemoveResidualBlock(next.prior);
    next.prior = problem->AddResidualBlock(
        MarginalPriorResidual::Create(s_lin.T_T_I(), sb_lin, W, e), nullptr,
        next.blocks->pose.data(), next.blocks->speed_bias.data());
    window.pop_front();
  }

  void FinishAll(SmootherResult* result) {
    std::vector<Matrix15d> covs;
    if (options.compute_covariance) covs = WindowCovariances(result);
    for (size_t i = 0; i < window.size(); ++i) {
      const WindowNode& n = window[i];
      const std::vector<int>& rows = graph.node_rows[n.k];
      for (int r : rows) {
        VoRow& row = result->rows[r];
        row.chi2 = Chi2(r, n);
        if (row.chi2 > gate) row.status = filter::VoStatus::kRejectedGate;
      }
      Emit(n, covs.empty() ? nullptr : &covs[i], result);
    }
  }

  const io::AslDataset& dataset;
  const SmootherGraph& graph;
  SmootherOptions options;
  PoseManifold pose_manifold;
  std::unique_ptr<ceres::HuberLoss> huber;
  std::unique_ptr<ceres::Problem> problem;
  double gate = 0.0;
  std::array<std::array<double, kPoseBlockSize>, io::kDatasetCameras> extrinsic;
  std::array<double, io::kDatasetCameras> time_offset = {0.0, 0.0};
  std::deque<WindowNode> window;
};

WindowSmoother::WindowSmoother(const io::AslDataset& dataset, const SmootherGraph& graph,
                               const SmootherOptions& options)
    : impl_(std::make_unique<Impl>(dataset, graph, options)) {
  const std::string why = options.Validate();
  CHECK(why.empty()) << "invalid smoother options: " << why;
  result_.name = "window smoother";
  result_.graph = graph;
  result_.rows = graph.rows;
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    result_.T_I_C[c] = dataset.sensors.cams[c] ? dataset.sensors.cams[c]->T_I_C : SE3d();
    result_.T_I_C_covariance[c].setZero();
  }
}

WindowSmoother::~WindowSmoother() = default;

void WindowSmoother::PushNode(int k, const NodeBlocks* initial) {
  impl_->Push(k, initial, &result_);
}

void WindowSmoother::Finish() {
  impl_->FinishAll(&result_);
  impl_->window.clear();
}

filter::NavState WindowSmoother::Latest() const {
  CHECK(!impl_->window.empty());
  const auto& n = impl_->window.back();
  return n.blocks->State(impl_->dataset.imu[impl_->graph.node_imu[n.k]].t_ns);
}

int WindowSmoother::NumNodesInWindow() const { return static_cast<int>(impl_->window.size()); }

SmootherResult RunWindowSmoother(const io::AslDataset& dataset, const filter::EkfRunResult& ekf,
                                 const SmootherOptions& options) {
  CheckSmootherInput(dataset, ekf);
  const SmootherGraph graph = BuildGraph(dataset, ekf.states.front().state.t_ns, options);
  if (graph.node_imu.size() < 2)
    throw filter::EkfInputError(
        "fewer than three IMU samples after the EKF's initialisation (the smoothers' states need "
        "two IMU intervals between them); use --mode ekf");
  const auto start = std::chrono::steady_clock::now();
  const std::vector<NodeBlocks> initial = InitialNodesFromEkf(ekf, dataset, graph);
  WindowSmoother window(dataset, graph, options);
  for (size_t k = 0; k < graph.node_imu.size(); ++k)
    window.PushNode(static_cast<int>(k), k == 0 ? &initial[0] : nullptr);
  window.Finish();
  SmootherResult result = std::move(window.Result());
  result.solve_seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return result;
}

}  // namespace dualspec::smoother
