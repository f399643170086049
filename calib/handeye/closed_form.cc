#include "calib/handeye/closed_form.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <sstream>

#include "estimation/io/numbers.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::calib {
namespace {

std::string AxisText(const Eigen::Vector3d& axis) {
  return "[" + io::FormatFixed(axis.x(), 2) + ", " + io::FormatFixed(axis.y(), 2) + ", " +
         io::FormatFixed(axis.z(), 2) + "]";
}

/// A unit vector perpendicular to `axis`.
Eigen::Vector3d Perpendicular(const Eigen::Vector3d& axis) {
  Eigen::Vector3d other =
      std::abs(axis.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return axis.cross(other).normalized();
}

}  // namespace

std::string MotionPairReport::Summary() const {
  std::ostringstream s;
  s << num_poses << " poses, " << num_used << " of " << num_pairs << " motion pairs used";
  if (num_small_rotation > 0)
    s << " (" << num_small_rotation << " dropped: relative rotation too small";
  if (num_near_half_turn > 0)
    s << (num_small_rotation > 0 ? "; " : " (") << num_near_half_turn
      << " dropped: near a half turn";
  if (num_small_rotation > 0 || num_near_half_turn > 0) s << ")";
  s << "; largest rotation " << io::FormatFixed(max_rotation_deg, 1) << " deg, axes span "
    << io::FormatFixed(axis_spread_deg, 1) << " deg";
  return s.str();
}

std::vector<std::pair<int, int>> SelectMotionPairs(const std::vector<SE3d>& T_W_H,
                                                   const MotionPairOptions& options,
                                                   const std::string& hand,
                                                   MotionPairReport* report) {
  MotionPairReport local;
  MotionPairReport& r = report ? *report : local;
  r = MotionPairReport();
  const int n = static_cast<int>(T_W_H.size());
  r.num_poses = n;
  if (n < 3) {
    throw HandEyeInputError(
        std::to_string(n) + " robot pose" + (n == 1 ? "" : "s") +
        " with a board view; at least 3 are needed (better 10-20): add poses that turn the " +
        hand + " by 15-45 degrees about at least two different axes");
  }
  std::vector<std::pair<int, int>> pairs;
  std::vector<Eigen::Vector3d> axes;
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      ++r.num_pairs;
      const Eigen::Vector3d phi = LogQuaternion((T_W_H[i].inverse() * T_W_H[j]).rotation());
      const double angle = phi.norm() * kRadToDeg;
      r.max_rotation_deg = std::max(r.max_rotation_deg, angle);
      if (angle < options.min_pair_rotation_deg) {
        ++r.num_small_rotation;
        continue;
      }
      if (angle > options.max_pair_rotation_deg) {
        ++r.num_near_half_turn;
        continue;
      }
      pairs.emplace_back(i, j);
      axes.push_back(phi.normalized());
    }
  }
  if (r.max_rotation_deg < options.min_max_rotation_deg || pairs.size() < 2) {
    throw HandEyeInputError(
        "too little rotation between the robot poses: the largest relative rotation of the " +
        hand + " is " + io::FormatFixed(r.max_rotation_deg, 2) + " deg (" +
        std::to_string(pairs.size()) + " pairs rotate by at least " +
        io::FormatFixed(options.min_pair_rotation_deg, 1) +
        " deg, 2 needed); add poses that turn the " + hand +
        " by 15-45 degrees about at least two different axes");
  }
  // Largest angle between two rotation axes (as lines: the sign of an axis is immaterial).
  double best_sin = 0.0;
  for (size_t a = 0; a < axes.size(); ++a)
    for (size_t b = a + 1; b < axes.size(); ++b)
      best_sin = std::max(best_sin, axes[a].cross(axes[b]).norm());
  r.axis_spread_deg = std::asin(std::min(1.0, best_sin)) * kRadToDeg;
  if (r.axis_spread_deg < options.min_axis_angle_deg) {
    const Eigen::Vector3d other = Perpendicular(axes.front());
    throw HandEyeInputError(
        "all robot motions rotate the " + hand + " about (nearly) the same axis " +
        AxisText(axes.front()) + " in " + hand + " coordinates (axes span " +
        io::FormatFixed(r.axis_spread_deg, 2) + " deg, at least " +
        io::FormatFixed(options.min_axis_angle_deg, 1) +
        " needed): the rotation about that axis and the offset along it cannot be determined. "
        "Add poses rotated by 15-45 degrees about a perpendicular axis, e.g. " +
        AxisText(other));
  }
  r.num_used = static_cast<int>(pairs.size());
  return pairs;
}

SE3d SolveAxXbParkMartin(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C_K,
                         const std::vector<std::pair<int, int>>& pairs) {
  if (T_W_H.size() != T_C_K.size() || pairs.empty())
    throw HandEyeInputError("AX=XB: need as many camera as robot poses and at least one pair");
  std::vector<SE3d> A, B;
  for (const auto& [i, j] : pairs) {
    A.push_back(T_W_H[i].inverse() * T_W_H[j]);  // T_Hi_Hj
    B.push_back(T_C_K[i] * T_C_K[j].inverse());  // T_Ci_Cj
  }
  // alpha = R_X beta: maximise sum alpha^T R beta (Kabsch).
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (size_t k = 0; k < A.size(); ++k)
    M += LogQuaternion(B[k].rotation()) * LogQuaternion(A[k].rotation()).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R_X = svd.matrixV() * D * svd.matrixU().transpose();

  Eigen::MatrixXd C(3 * A.size(), 3);
  Eigen::VectorXd d(3 * A.size());
  for (size_t k = 0; k < A.size(); ++k) {
    C.block<3, 3>(3 * k, 0) = A[k].R() - Eigen::Matrix3d::Identity();
    d.segment<3>(3 * k) = R_X * B[k].translation() - A[k].translation();
  }
  const Eigen::Vector3d t_X = C.colPivHouseholderQr().solve(d);
  return SE3d(Eigen::Matrix3d(ProjectToSO3(R_X)), t_X);
}

SE3d BoardInWorld(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C_K, const SE3d& X) {
  Eigen::Matrix3d R_sum = Eigen::Matrix3d::Zero();
  Eigen::Vector3d t_sum = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < T_W_H.size(); ++i) {
    const SE3d Z = T_W_H[i] * X * T_C_K[i];
    R_sum += Z.R();
    t_sum += Z.translation();
  }
  return SE3d(Eigen::Matrix3d(ProjectToSO3(R_sum)), t_sum / std::max<size_t>(1, T_W_H.size()));
}

AxZbSolution SolveAxZbShah(const std::vector<SE3d>& T_W_H, const std::vector<SE3d>& T_C_K) {
  const size_t n = T_W_H.size();
  if (n < 3 || T_C_K.size() != n)
    throw HandEyeInputError("AX=ZB: need at least 3 poses and as many camera as robot poses");
  // sum_i R_B ⊗ R_A with B_i = T_C_K[i]^-1 (Eigen's vec stacks columns:
  // vec(R_A R_X R_B^T) = (R_B ⊗ R_A) vec(R_X)).
  Eigen::Matrix<double, 9, 9> K = Eigen::Matrix<double, 9, 9>::Zero();
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Matrix3d R_A = T_W_H[i].R();
    const Eigen::Matrix3d R_B = T_C_K[i].R().transpose();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) K.block<3, 3>(3 * r, 3 * c) += R_B(r, c) * R_A;
  }
  const Eigen::JacobiSVD<Eigen::Matrix<double, 9, 9>> svd(
      K, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Matrix<double, 9, 1> u = svd.matrixU().col(0);
  const Eigen::Matrix<double, 9, 1> v = svd.matrixV().col(0);
  Eigen::Matrix3d Vx = Eigen::Map<const Eigen::Matrix3d>(v.data());
  Eigen::Matrix3d Uz = Eigen::Map<const Eigen::Matrix3d>(u.data());
  const double sign = Vx.determinant() < 0 ? -1.0 : 1.0;
  const Eigen::Matrix3d R_X = ProjectToSO3(sign * Vx);
  const Eigen::Matrix3d R_Z = ProjectToSO3(sign * Uz);

  // R_A t_X + t_A = R_Z t_B + t_Z.
  Eigen::MatrixXd C(3 * n, 6);
  Eigen::VectorXd d(3 * n);
  for (size_t i = 0; i < n; ++i) {
    const SE3d B = T_C_K[i].inverse();
    C.block<3, 3>(3 * i, 0) = T_W_H[i].R();
    C.block<3, 3>(3 * i, 3) = -Eigen::Matrix3d::Identity();
    d.segment<3>(3 * i) = R_Z * B.translation() - T_W_H[i].translation();
  }
  const Eigen::Matrix<double, 6, 1> t = C.colPivHouseholderQr().solve(d);
  return {SE3d(R_X, Eigen::Vector3d(t.head<3>())), SE3d(R_Z, Eigen::Vector3d(t.tail<3>()))};
}

}  // namespace dualspec::calib
