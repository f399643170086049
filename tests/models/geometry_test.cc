// SO(3)/SE(3) helpers: round trips (incl. angles near 0 and near pi), Jacobians against finite
// differences, Jet safety at zero, quaternion order helpers.
#include <ceres/jet.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/se3.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

Eigen::Vector3d RandomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::Vector3d(n(rng), n(rng), n(rng)).normalized();
}

// Angles from tiny to just below pi, where Log is hardest.
std::vector<double> TestAngles() {
  return {0.0, 1e-12, 1e-9, 1e-6, 1e-5,       9.9e-5,     1.01e-4,   1e-3,
          0.1, 1.0,   2.0,  3.0,  kPi - 1e-3, kPi - 1e-6, kPi - 1e-9};
}

TEST(SO3, HatVeeRoundTripAndCrossProduct) {
  const Eigen::Vector3d a(0.3, -1.2, 2.0), b(-0.7, 0.4, 1.1);
  EXPECT_LT((Hat(a) * b - a.cross(b)).norm(), 1e-15);
  EXPECT_LT((Vee(Hat(a)) - a).norm(), 1e-15);
  EXPECT_LT((Hat(a) + Hat(a).transpose()).norm(), 1e-15);
}

TEST(SO3, ExpLogRoundTripOverAngles) {
  std::mt19937_64 rng(1);
  for (double angle : TestAngles()) {
    for (int k = 0; k < 20; ++k) {
      const Eigen::Vector3d phi = angle * RandomUnit(rng);
      const Eigen::Matrix3d R = ExpSO3(phi);
      EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-14);
      EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
      const Eigen::Vector3d phi_back = LogSO3(R);
      // Near pi the matrix determines the axis only up to sign; compare rotations there.
      EXPECT_LT((ExpSO3(phi_back) - R).norm(), 1e-13) << "angle " << angle;
      if (angle < kPi - 1e-3) {
        EXPECT_LT((phi_back - phi).norm(), 1e-12 * std::max(1.0, angle)) << "angle " << angle;
      }
      EXPECT_LE(phi_back.norm(), kPi + 1e-12);
      const Eigen::Vector3d phi_q = LogQuaternion(ExpQuaternion(phi));
      if (angle < kPi - 1e-3) {
        EXPECT_LT((phi_q - phi).norm(), 1e-14 * std::max(1.0, angle));
      }
    }
  }
}

TEST(SO3, ExpMatchesEigenAngleAxis) {
  std::mt19937_64 rng(2);
  for (double angle : TestAngles()) {
    const Eigen::Vector3d axis = RandomUnit(rng);
    const Eigen::Matrix3d expected = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
    EXPECT_LT((ExpSO3<double>(angle * axis) - expected).norm(), 1e-14) << "angle " << angle;
  }
}

TEST(SO3, LogOfNegatedQuaternionIsTheSameRotation) {
  const Eigen::Vector3d phi(0.4, -0.2, 1.3);
  Eigen::Quaterniond q = ExpQuaternion(phi);
  q.coeffs() = -q.coeffs();
  EXPECT_LT((LogQuaternion(q) - phi).norm(), 1e-14);
}

// Jr: Exp(phi + d) = Exp(phi) Exp(Jr d) to first order; check the Jacobian column by column
// with central differences of Log(Exp(phi)^T Exp(phi + h e_i)) / h.
TEST(SO3, RightAndLeftJacobiansMatchFiniteDifferences) {
  std::mt19937_64 rng(3);
  const double h = 1e-6;
  for (double angle : TestAngles()) {
    if (angle > kPi - 1e-2) continue;  // Jr blows up past pi; beyond the Log chart
    const Eigen::Vector3d phi = angle * RandomUnit(rng);
    Eigen::Matrix3d Jr_fd, Jl_fd;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d d = h * Eigen::Vector3d::Unit(i);
      const Eigen::Matrix3d Rp = ExpSO3<double>(phi + d), Rm = ExpSO3<double>(phi - d);
      const Eigen::Matrix3d R = ExpSO3(phi);
      Jr_fd.col(i) =
          (LogSO3<double>(R.transpose() * Rp) - LogSO3<double>(R.transpose() * Rm)) / (2 * h);
      Jl_fd.col(i) =
          (LogSO3<double>(Rp * R.transpose()) - LogSO3<double>(Rm * R.transpose())) / (2 * h);
    }
    EXPECT_LT((RightJacobianSO3(phi) - Jr_fd).norm(), 1e-8) << "angle " << angle;
    EXPECT_LT((LeftJacobianSO3(phi) - Jl_fd).norm(), 1e-8) << "angle " << angle;
    EXPECT_LT(
        (RightJacobianInverseSO3(phi) * RightJacobianSO3(phi) - Eigen::Matrix3d::Identity()).norm(),
        1e-12)
        << "angle " << angle;
    EXPECT_LT(
        (LeftJacobianInverseSO3(phi) * LeftJacobianSO3(phi) - Eigen::Matrix3d::Identity()).norm(),
        1e-12)
        << "angle " << angle;
  }
}

TEST(SO3, InverseRightJacobianFiniteAtPi) {
  const Eigen::Vector3d phi = kPi * Eigen::Vector3d(1, 2, 2).normalized();
  EXPECT_TRUE(RightJacobianInverseSO3(phi).allFinite());
  EXPECT_TRUE(RightJacobianSO3(phi).allFinite());
}

// Derivatives through Jets must be finite and correct at zero, where sqrt(|phi|^2) is not
// differentiable: d Exp(phi) / d phi at 0 is the generators.
TEST(SO3, JetDerivativesAtZeroAreTheGenerators) {
  using Jet = ceres::Jet<double, 3>;
  Vec3<Jet> phi;
  for (int i = 0; i < 3; ++i) phi(i) = Jet(0.0, i);
  const Mat3<Jet> R = ExpSO3(phi);
  for (int i = 0; i < 3; ++i) {
    Eigen::Matrix3d dR;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        ASSERT_TRUE(std::isfinite(R(r, c).v[i]));
        dR(r, c) = R(r, c).v[i];
      }
    EXPECT_LT((dR - Hat<double>(Eigen::Vector3d::Unit(i))).norm(), 1e-15);
  }
  const Vec3<Jet> back = LogSO3(R);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(back(i).v[j], i == j ? 1.0 : 0.0, 1e-14);
}

TEST(SO3, JetDerivativeOfLogMatchesInverseRightJacobian) {
  using Jet = ceres::Jet<double, 3>;
  const Eigen::Vector3d phi0(0.7, -0.3, 1.1);
  // Log(Exp(phi0) Exp(d)) at d = 0 has derivative JrInv(phi0).
  Vec3<Jet> d;
  for (int i = 0; i < 3; ++i) d(i) = Jet(0.0, i);
  const Mat3<Jet> R = ExpSO3<double>(phi0).cast<Jet>() * ExpSO3(d);
  const Vec3<Jet> log = LogSO3(R);
  Eigen::Matrix3d J;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) J(i, j) = log(i).v[j];
  EXPECT_LT((J - RightJacobianInverseSO3(phi0)).norm(), 1e-12);
}

TEST(SO3, ProjectToSO3RepairsNoisyRotation) {
  const Eigen::Matrix3d R = ExpSO3<double>(Eigen::Vector3d(0.2, 0.5, -0.9));
  Eigen::Matrix3d noisy = R;
  noisy(0, 1) += 1e-4;
  const Eigen::Matrix3d fixed = ProjectToSO3(noisy);
  EXPECT_LT((fixed.transpose() * fixed - Eigen::Matrix3d::Identity()).norm(), 1e-14);
  EXPECT_LT((fixed - R).norm(), 1e-4);
}

TEST(Quaternion, FileOrderHelpers) {
  // 90 degrees about z: w = cos(45), z = sin(45).
  const double c = std::sqrt(0.5);
  const Eigen::Quaterniond q_wxyz = QuaternionFromWxyz(c, 0, 0, c);
  const Eigen::Quaterniond q_xyzw = QuaternionFromXyzw(0, 0, c, c);
  const Eigen::Vector3d x_rotated = q_wxyz * Eigen::Vector3d::UnitX();
  EXPECT_LT((x_rotated - Eigen::Vector3d::UnitY()).norm(), 1e-15);
  EXPECT_TRUE(q_wxyz.isApprox(q_xyzw, 1e-15));
  EXPECT_EQ(QuaternionToWxyz(q_wxyz), Eigen::Vector4d(c, 0, 0, c));
  EXPECT_EQ(QuaternionToXyzw(q_wxyz), Eigen::Vector4d(0, 0, c, c));
}

TEST(SE3, ComposeInverseAndPointAction) {
  const SE3d T_A_B(ExpQuaternion<double>(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  const SE3d T_B_C(ExpQuaternion<double>(Eigen::Vector3d(-0.5, 0.1, 0.9)),
                   Eigen::Vector3d(-2, 0.5, 1));
  const Eigen::Vector3d x_C(0.3, -0.4, 5.0);
  const SE3d T_A_C = T_A_B * T_B_C;
  EXPECT_LT((T_A_C * x_C - T_A_B * (T_B_C * x_C)).norm(), 1e-14);
  EXPECT_LT((T_A_C.Matrix() - T_A_B.Matrix() * T_B_C.Matrix()).norm(), 1e-14);
  EXPECT_LT(((T_A_B * T_A_B.inverse()).Matrix() - Eigen::Matrix4d::Identity()).norm(), 1e-15);
  // p_A_B is the origin of B expressed in A.
  EXPECT_EQ(T_A_B * Eigen::Vector3d::Zero(), T_A_B.translation());
  const SE3d from_matrix = SE3d::FromMatrix(T_A_C.Matrix());
  EXPECT_LT((from_matrix.Matrix() - T_A_C.Matrix()).norm(), 1e-14);
}

TEST(SE3, ExpLogRoundTrip) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> n(0.0, 1.0);
  for (double angle : TestAngles()) {
    if (angle > kPi - 1e-3) continue;
    Vec6<double> xi;
    xi.head<3>() = angle * RandomUnit(rng);
    xi.tail<3>() = Eigen::Vector3d(n(rng), n(rng), n(rng));
    const SE3d T = SE3d::Exp(xi);
    EXPECT_LT((T.Log() - xi).norm(), 1e-11) << "angle " << angle;
  }
}

// Exp of a pure translation is that translation; of a pure rotation, that rotation.
TEST(SE3, ExpOfGenerators) {
  Vec6<double> xi = Vec6<double>::Zero();
  xi.tail<3>() = Eigen::Vector3d(1, -2, 3);
  EXPECT_LT((SE3d::Exp(xi).translation() - Eigen::Vector3d(1, -2, 3)).norm(), 1e-15);
  xi.setZero();
  xi.head<3>() = Eigen::Vector3d(0, 0, 0.5);
  EXPECT_LT((SE3d::Exp(xi).R() - ExpSO3<double>(Eigen::Vector3d(0, 0, 0.5))).norm(), 1e-15);
  EXPECT_LT(SE3d::Exp(xi).translation().norm(), 1e-15);
}

// d/dt of Exp(t xi) at t=0 is the twist: check against a finite difference of the matrix.
TEST(SE3, ExpDerivativeAtIdentityIsTheTwist) {
  Vec6<double> xi;
  xi << 0.3, -0.2, 0.5, 1.0, 2.0, -1.5;
  const double h = 1e-6;
  const Eigen::Matrix4d dT = (SE3d::Exp(h * xi).Matrix() - SE3d::Exp(-h * xi).Matrix()) / (2 * h);
  Eigen::Matrix4d twist = Eigen::Matrix4d::Zero();
  twist.block<3, 3>(0, 0) = Hat<double>(xi.head<3>());
  twist.block<3, 1>(0, 3) = xi.tail<3>();
  EXPECT_LT((dT - twist).norm(), 1e-8);
}

TEST(SE3, JetCastAndCompose) {
  using Jet = ceres::Jet<double, 6>;
  const SE3d T(ExpQuaternion<double>(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  const SE3<Jet> Tj = T.cast<Jet>();
  const Vec3<Jet> x = Tj * Vec3<Jet>(Jet(1.0), Jet(2.0), Jet(3.0));
  const Eigen::Vector3d expected = T * Eigen::Vector3d(1, 2, 3);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(x(i).a, expected(i), 1e-15);
}

TEST(SE3, PoseDistance) {
  const SE3d a(ExpQuaternion<double>(Eigen::Vector3d(0.1, 0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  const SE3d b =
      a * SE3d(ExpQuaternion<double>(Eigen::Vector3d(0, 0, 0.25)), Eigen::Vector3d(0.3, 0.4, 0));
  const auto [angle, distance] = PoseDistance(a, b);
  EXPECT_NEAR(angle, 0.25, 1e-14);
  EXPECT_NEAR(distance, 0.5, 1e-14);
}

}  // namespace
}  // namespace dualspec
