// A Ceres Jacobian (Problem::Evaluate's CRSMatrix) as an Eigen sparse matrix: one conversion for
// every Ceres problem that forms information or covariances from its Jacobian (the window
// smoother's marginalisation, the hand-eye consider covariance). Header only: ceres::CRSMatrix
// is a plain struct, so no library dependency follows.
#pragma once

#include <ceres/crs_matrix.h>

#include <Eigen/SparseCore>
#include <vector>

namespace dualspec {

inline Eigen::SparseMatrix<double> SparseFromCrs(const ceres::CRSMatrix& crs) {
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(crs.values.size());
  for (int i = 0; i < crs.num_rows; ++i)
    for (int k = crs.rows[i]; k < crs.rows[i + 1]; ++k)
      entries.emplace_back(i, crs.cols[k], crs.values[k]);
  Eigen::SparseMatrix<double> matrix(crs.num_rows, crs.num_cols);
  matrix.setFromTriplets(entries.begin(), entries.end());
  return matrix;
}

}  // namespace dualspec
