// The rules for rotations read from files (docs/formats.md, "Rotations in files"): round-off is
// absorbed, near-rotations are projected with a warning, anything else is rejected with a reason.
#include "estimation/io/rotation_checks.h"

#include <gtest/gtest.h>

#include <cmath>

#include "estimation/models/geometry/so3.h"

namespace dualspec::io {
namespace {

TEST(RotationChecksTest, QuaternionWithinRoundOffIsNormalised) {
  const Eigen::Quaterniond q(0.5, 0.5, 0.5, 0.5);
  for (double scale :
       {1.0, 1.0 + 0.9 * kUnitQuaternionTolerance, 1.0 - 0.9 * kUnitQuaternionTolerance}) {
    Eigen::Quaterniond unit;
    std::string problem;
    ASSERT_TRUE(NormalizeFileQuaternion(Eigen::Quaterniond(q.coeffs() * scale), &unit, &problem))
        << scale;
    EXPECT_NEAR(unit.norm(), 1.0, 1e-15);
    EXPECT_LT((unit.coeffs() - q.coeffs()).norm(), 1e-15);
    EXPECT_TRUE(problem.empty());
  }
}

TEST(RotationChecksTest, QuaternionBeyondToleranceOrNonFiniteIsRejected) {
  for (double scale : {1.0 + 1.1 * kUnitQuaternionTolerance, 0.5, 0.0, 2.0}) {
    Eigen::Quaterniond unit;
    std::string problem;
    EXPECT_FALSE(NormalizeFileQuaternion(
        Eigen::Quaterniond(Eigen::Vector4d(0.5, 0.5, 0.5, 0.5) * scale), &unit, &problem))
        << scale;
    EXPECT_NE(problem.find("not 1"), std::string::npos) << problem;
  }
  Eigen::Quaterniond unit;
  std::string problem;
  EXPECT_FALSE(NormalizeFileQuaternion(Eigen::Quaterniond(std::nan(""), 0, 0, 1), &unit, &problem));
}

TEST(RotationChecksTest, MatrixClassification) {
  const Eigen::Matrix3d R = ExpSO3(Eigen::Vector3d(0.3, -0.2, 1.1));
  Eigen::Matrix3d rotation;
  double deviation = 0.0;
  std::string problem;
  // Exact, and printed with 9 digits: accepted as is (then projected exactly).
  EXPECT_EQ(CheckFileRotation(R, &rotation, &deviation, &problem), RotationCheck::kOk);
  EXPECT_LT((rotation - R).norm(), 1e-14);
  const Eigen::Matrix3d printed = (R * 1e9).array().round() / 1e9;
  EXPECT_EQ(CheckFileRotation(printed, &rotation, &deviation, &problem), RotationCheck::kOk);
  EXPECT_LT((rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm(), 1e-14);

  // Four digits (a hand-typed matrix): projected onto the nearest rotation, with a warning.
  const Eigen::Matrix3d typed = (R * 1e4).array().round() / 1e4;
  problem.clear();
  EXPECT_EQ(CheckFileRotation(typed, &rotation, &deviation, &problem), RotationCheck::kProjected);
  EXPECT_GT(deviation, kOrthonormalTolerance);
  EXPECT_LT((rotation.transpose() * rotation - Eigen::Matrix3d::Identity()).norm(), 1e-14);
  EXPECT_NEAR(rotation.determinant(), 1.0, 1e-14);
  EXPECT_LT((rotation - R).norm(), 1e-3);
  EXPECT_NE(problem.find("projected"), std::string::npos) << problem;

  // A reflection, a scaled matrix and a non-finite one: rejected.
  Eigen::Matrix3d reflection = R;
  reflection.col(0) *= -1.0;
  problem.clear();
  EXPECT_EQ(CheckFileRotation(reflection, &rotation, &deviation, &problem),
            RotationCheck::kRejected);
  EXPECT_NE(problem.find("determinant"), std::string::npos) << problem;
  problem.clear();
  EXPECT_EQ(CheckFileRotation(1.01 * R, &rotation, &deviation, &problem), RotationCheck::kRejected);
  EXPECT_NE(problem.find("not orthonormal"), std::string::npos) << problem;
  Eigen::Matrix3d broken = R;
  broken(1, 1) = std::nan("");
  EXPECT_EQ(CheckFileRotation(broken, &rotation, &deviation, &problem), RotationCheck::kRejected);
}

}  // namespace
}  // namespace dualspec::io
