// Marginal covariances of a chain of 15-dof nodes without forming the inverse (docs/smoother.md).
//
// When only consecutive nodes share residuals (IMU, bias walk; VO rows and priors are unary), the
// information H = J^T J over the nodes' tangents [pose, speed_bias] is block-tridiagonal, with
// diagonal blocks D_k = H_kk and off-diagonal blocks B_k = H_k,k+1. A few global blocks
// (estimated calibration: T_I_C, time offsets) border it as an arrowhead:
//   H = [A C; C^T E],  A block-tridiagonal (N nodes), C = [C_0; ...; C_N-1] (15 x m each).
// Block elimination from the first node, S_0 = D_0, S_k+1 = D_k+1 - B_k^T S_k^-1 B_k, gives
// A = U^T diag(S) U with U unit upper block-bidiagonal (U_k,k+1 = G_k = S_k^-1 B_k), and the
// backward recursion P_N-1 = S_N-1^-1, P_k = S_k^-1 + G_k P_k+1 G_k^T yields the diagonal blocks
// of A^-1 in O(N) (the RTS smoother's recursion in information form). The global columns are
// eliminated by the Schur complement Sg = E - C^T A^-1 C; then (H^-1)_gg = Sg^-1 and
// (H^-1)_kk = P_k + X_k Sg^-1 X_k^T with X = A^-1 C (one block-tridiagonal solve, m columns).
#pragma once

#include <ceres/crs_matrix.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "estimation/smoother/residuals.h"

namespace dualspec::smoother {

inline constexpr int kNodeDof = 15;
/// Global (calibration) tangent columns at most: T_I_C (6) and td (1) of two cameras.
inline constexpr int kMaxGlobalDof = 14;

using NodeGlobalMatrix =
    Eigen::Matrix<double, kNodeDof, Eigen::Dynamic, 0, kNodeDof, kMaxGlobalDof>;
using GlobalMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxGlobalDof, kMaxGlobalDof>;

/// The blocks of H = J^T J (see the file comment).
struct ChainInformation {
  std::vector<Matrix15d> diagonal;            ///< D_k = H_kk, N blocks
  std::vector<Matrix15d> upper;               ///< B_k = H_k,k+1, N - 1 blocks
  std::vector<NodeGlobalMatrix> node_global;  ///< C_k = H_k,g (15 x m), N blocks
  GlobalMatrix global;                        ///< E = H_gg (m x m)

  int NumNodes() const { return static_cast<int>(diagonal.size()); }
  int NumGlobal() const { return static_cast<int>(global.rows()); }
};

/// Accumulates J^T J of `jacobian`, whose columns are `num_nodes` blocks of 15 node tangent
/// columns followed by `num_global` (<= kMaxGlobalDof) global ones. Returns false, with the reason
/// in *error, when the column count disagrees or a row couples nodes that are not consecutive.
bool ChainInformationFromJacobian(const ceres::CRSMatrix& jacobian, int num_nodes, int num_global,
                                  ChainInformation* info, std::string* error);

/// Diagonal blocks of H^-1.
struct ChainMarginals {
  std::vector<Matrix15d> node;  ///< (H^-1)_kk
  GlobalMatrix global;          ///< (H^-1)_gg
};

/// The selected inversion of the file comment. Returns false when H is not positive definite (a
/// pivot S_k or the Schur complement Sg fails its Cholesky factorisation).
bool ChainMarginalCovariances(const ChainInformation& info, ChainMarginals* marginals);

}  // namespace dualspec::smoother
