// The pose parameter block and its manifold (estimation/models/geometry/pose_block.h), shared by
// every Ceres problem: layout round trip, right-perturbation Plus, Minus its inverse, and a
// PlusJacobian that agrees with finite differences (ceres::Covariance maps through it).
#include <gtest/gtest.h>

#include <array>
#include <random>

#include "estimation/models/geometry/pose_block.h"
#include "estimation/models/geometry/se3.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;

SE3d SomePose(std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return SE3d(ExpQuaternion<double>(Eigen::Vector3d(n(*rng), n(*rng), n(*rng))),
              Eigen::Vector3d(n(*rng), n(*rng), n(*rng)));
}

TEST(PoseBlock, LayoutRoundTrip) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const SE3d pose = SomePose(&rng);
    std::array<double, kPoseBlockSize> block;
    PoseToBlock(pose, block.data());
    // Eigen's memory order: x, y, z, w, then the translation.
    EXPECT_EQ(block[3], pose.rotation().w());
    EXPECT_EQ(block[0], pose.rotation().x());
    EXPECT_EQ(block[6], pose.translation().z());
    const SE3d back = PoseFromBlock(block.data());
    EXPECT_LT(back.rotation().angularDistance(pose.rotation()), 1e-15);
    EXPECT_LT((back.translation() - pose.translation()).norm(), 1e-15);
  }
}

TEST(PoseManifold, PlusMinusRoundTripAndRightPerturbation) {
  PoseManifold manifold;
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.3);
  for (int trial = 0; trial < 20; ++trial) {
    std::array<double, kPoseBlockSize> x, y;
    PoseToBlock(SomePose(&rng), x.data());
    Vector6d delta;
    for (int k = 0; k < 6; ++k) delta[k] = n(rng);
    ASSERT_TRUE(manifold.Plus(x.data(), delta.data(), y.data()));
    // Right perturbation of the rotation, additive translation.
    const Eigen::Matrix3d R_expected = PoseBlockRotation(x.data()).toRotationMatrix() *
                                       ExpSO3<double>(Eigen::Vector3d(delta.head<3>()));
    EXPECT_LT((PoseBlockRotation(y.data()).toRotationMatrix() - R_expected).norm(), 1e-12);
    EXPECT_LT(
        (PoseBlockTranslation(y.data()) - PoseBlockTranslation(x.data()) - delta.tail<3>()).norm(),
        1e-12);
    Vector6d back;
    ASSERT_TRUE(manifold.Minus(y.data(), x.data(), back.data()));
    EXPECT_LT((back - delta).norm(), 1e-12);
  }
}

TEST(PoseManifold, PlusJacobianMatchesFiniteDifferences) {
  PoseManifold manifold;
  std::mt19937 rng(11);
  for (int trial = 0; trial < 10; ++trial) {
    std::array<double, kPoseBlockSize> x;
    PoseToBlock(SomePose(&rng), x.data());
    Eigen::Matrix<double, kPoseBlockSize, kPoseTangentSize, Eigen::RowMajor> J;
    ASSERT_TRUE(manifold.PlusJacobian(x.data(), J.data()));
    const double h = 1e-6;
    for (int k = 0; k < kPoseTangentSize; ++k) {
      Vector6d plus = Vector6d::Zero(), minus = Vector6d::Zero();
      plus[k] = h;
      minus[k] = -h;
      std::array<double, kPoseBlockSize> a, b;
      ASSERT_TRUE(manifold.Plus(x.data(), plus.data(), a.data()));
      ASSERT_TRUE(manifold.Plus(x.data(), minus.data(), b.data()));
      for (int i = 0; i < kPoseBlockSize; ++i)
        EXPECT_NEAR(J(i, k), (a[i] - b[i]) / (2.0 * h), 1e-8) << "row " << i << " col " << k;
    }
  }
}

}  // namespace
}  // namespace dualspec
