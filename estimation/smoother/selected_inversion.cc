#include "estimation/smoother/selected_inversion.h"

#include <Eigen/Cholesky>
#include <algorithm>

namespace dualspec::smoother {
namespace {

// Rows are gathered into dense groups that share their lowest node, so that J^T J is taken with
// one small matrix product per group instead of one outer product per row.
constexpr int kGroupRows = 32;
constexpr int kMaxGroupCols = 2 * kNodeDof + kMaxGlobalDof;
using GroupRows = Eigen::Matrix<double, kGroupRows, kMaxGroupCols>;
using GroupGram =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxGroupCols, kMaxGroupCols>;

}  // namespace

bool ChainInformationFromJacobian(const ceres::CRSMatrix& jacobian, int num_nodes, int num_global,
                                  ChainInformation* info, std::string* error) {
  const int node_cols = kNodeDof * num_nodes;
  if (num_nodes < 1 || num_global < 0 || num_global > kMaxGlobalDof ||
      jacobian.num_cols != node_cols + num_global) {
    *error = "the Jacobian has " + std::to_string(jacobian.num_cols) + " columns, not " +
             std::to_string(num_nodes) + " nodes x 15 + " + std::to_string(num_global);
    return false;
  }
  const int m = num_global;
  info->diagonal.assign(num_nodes, Matrix15d::Zero());
  info->upper.assign(num_nodes - 1, Matrix15d::Zero());
  info->node_global.assign(num_nodes, NodeGlobalMatrix::Zero(kNodeDof, m));
  info->global = GlobalMatrix::Zero(m, m);

  const int width = 2 * kNodeDof + m;
  GroupRows rows;
  int used = 0;
  int group_lo = -1;  // lowest node of the group's rows; -1: rows on global columns only
  GroupGram gram(width, width);
  const auto flush = [&]() {
    if (used == 0) return;
    const auto j = rows.topLeftCorner(used, width);
    gram.noalias() = j.transpose() * j;
    if (group_lo >= 0) {
      info->diagonal[group_lo] += gram.topLeftCorner<kNodeDof, kNodeDof>();
      info->node_global[group_lo] += gram.block(0, 2 * kNodeDof, kNodeDof, m);
      if (group_lo + 1 < num_nodes) {
        info->upper[group_lo] += gram.block<kNodeDof, kNodeDof>(0, kNodeDof);
        info->diagonal[group_lo + 1] += gram.block<kNodeDof, kNodeDof>(kNodeDof, kNodeDof);
        info->node_global[group_lo + 1] += gram.block(kNodeDof, 2 * kNodeDof, kNodeDof, m);
      }
    }
    info->global += gram.bottomRightCorner(m, m);
    used = 0;
  };

  for (int r = 0; r < jacobian.num_rows; ++r) {
    const int begin = jacobian.rows[r];
    const int end = jacobian.rows[r + 1];
    int lo = num_nodes;
    int hi = -1;
    for (int i = begin; i < end; ++i) {
      const int c = jacobian.cols[i];
      if (c < 0 || c >= jacobian.num_cols) {
        *error = "Jacobian column index out of range";
        return false;
      }
      if (c < node_cols) {
        lo = std::min(lo, c / kNodeDof);
        hi = std::max(hi, c / kNodeDof);
      }
    }
    if (hi < 0) {
      lo = -1;
    } else if (hi - lo > 1) {
      *error = "Jacobian row " + std::to_string(r) + " couples nodes " + std::to_string(lo) +
               " and " + std::to_string(hi) + ": the information is not block-tridiagonal";
      return false;
    }
    if (lo != group_lo || used == kGroupRows) {
      flush();
      group_lo = lo;
    }
    auto row = rows.row(used).head(width);
    row.setZero();
    for (int i = begin; i < end; ++i) {
      const int c = jacobian.cols[i];
      row[c < node_cols ? c - kNodeDof * lo : 2 * kNodeDof + (c - node_cols)] += jacobian.values[i];
    }
    ++used;
  }
  flush();
  return true;
}

bool ChainMarginalCovariances(const ChainInformation& info, ChainMarginals* marginals) {
  const int n = info.NumNodes();
  const int m = info.NumGlobal();
  if (n < 1 || static_cast<int>(info.upper.size()) != n - 1 ||
      static_cast<int>(info.node_global.size()) != n)
    return false;

  // Forward elimination: S_k (inverted) and G_k = S_k^-1 B_k.
  std::vector<Matrix15d> s_inv(n);
  std::vector<Matrix15d> gain(n - 1);
  Matrix15d pivot = info.diagonal[0];
  for (int k = 0; k < n; ++k) {
    const Eigen::LLT<Matrix15d> llt(pivot);
    if (llt.info() != Eigen::Success) return false;
    s_inv[k] = llt.solve(Matrix15d::Identity());
    if (k + 1 == n) break;
    gain[k] = llt.solve(info.upper[k]);
    pivot.noalias() = info.diagonal[k + 1] - info.upper[k].transpose() * gain[k];
    // Rounding makes the pivot slightly asymmetric; LLT reads only one triangle.
    pivot = (0.5 * (pivot + pivot.transpose())).eval();
  }

  // Backward recursion: diagonal blocks of A^-1.
  marginals->node.resize(n);
  marginals->node[n - 1] = s_inv[n - 1];
  for (int k = n - 2; k >= 0; --k)
    marginals->node[k].noalias() =
        s_inv[k] + gain[k] * marginals->node[k + 1] * gain[k].transpose();

  // Covariances leave symmetric (rounding in the products above is not).
  const auto symmetrise = [marginals] {
    for (Matrix15d& P : marginals->node) P = (0.5 * (P + P.transpose())).eval();
    if (marginals->global.size() > 0)
      marginals->global = (0.5 * (marginals->global + marginals->global.transpose())).eval();
  };
  if (m == 0) {
    marginals->global.resize(0, 0);
    symmetrise();
    return true;
  }
  // X = A^-1 C through A = L diag(S) L^T, L_k+1,k = G_k^T.
  std::vector<NodeGlobalMatrix> x(n);
  x[0] = info.node_global[0];
  for (int k = 1; k < n; ++k) x[k] = info.node_global[k] - gain[k - 1].transpose() * x[k - 1];
  x[n - 1] = (s_inv[n - 1] * x[n - 1]).eval();
  for (int k = n - 2; k >= 0; --k) x[k] = (s_inv[k] * x[k] - gain[k] * x[k + 1]).eval();

  GlobalMatrix schur = info.global;
  for (int k = 0; k < n; ++k) schur.noalias() -= info.node_global[k].transpose() * x[k];
  schur = (0.5 * (schur + schur.transpose())).eval();
  const Eigen::LLT<GlobalMatrix> llt(schur);
  if (llt.info() != Eigen::Success) return false;
  marginals->global = llt.solve(GlobalMatrix::Identity(m, m));
  for (int k = 0; k < n; ++k)
    marginals->node[k].noalias() += x[k] * marginals->global * x[k].transpose();
  symmetrise();
  return true;
}

}  // namespace dualspec::smoother
