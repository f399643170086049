// Fixed-size Eigen vectors and matrices of the sizes the estimators use (a pose tangent 6, the
// preintegrated IMU 9, the navigation error state 15), named once for the filter and smoothers.
#pragma once

#include <Eigen/Core>

namespace dualspec {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Vector9d = Eigen::Matrix<double, 9, 1>;
using Vector15d = Eigen::Matrix<double, 15, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Matrix9d = Eigen::Matrix<double, 9, 9>;
using Matrix15d = Eigen::Matrix<double, 15, 15>;

}  // namespace dualspec
