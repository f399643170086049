// The VO measurement model shared by the filters (estimation/filter/filter_types.h): noise,
// residual and Jacobian, the IMU pose of a VO row with its covariance, and the status names of
// updates.csv.
#include "estimation/filter/filter_types.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <random>
#include <set>
#include <string>

#include "estimation/models/geometry/so3.h"
#include "filter/ekf_test_util.h"

namespace dualspec::filter {
namespace {

using testing::TestSensors;

// A far-from-identity pose of I with the camera's lever arm turned by it: a sign or frame slip in
// the lever-arm terms cannot hide behind R = I.
Eigen::Matrix3d SomeAttitude() { return ExpSO3<double>(Eigen::Vector3d(0.4, -1.1, 2.0)); }
Eigen::Vector3d SomePosition() { return Eigen::Vector3d(-2.3, 0.7, 0.4); }

TEST(VoStatusName, EveryStatusHasTheDistinctNameOfUpdatesCsv) {
  // docs/ekf.md, "Outputs": these names are a file format.
  const std::pair<VoStatus, const char*> expected[] = {
      {VoStatus::kAccepted, "accepted"},
      {VoStatus::kRejectedGate, "rejected_gate"},
      {VoStatus::kRejectedLate, "rejected_late"},
      {VoStatus::kBeforeInit, "before_init"},
      {VoStatus::kUsedForInit, "init"},
      {VoStatus::kNoImu, "no_imu"},
      {VoStatus::kRejectedInvalid, "rejected_invalid"}};
  std::set<std::string> names;
  for (const auto& [status, name] : expected) {
    EXPECT_STREQ(VoStatusName(status), name);
    names.insert(VoStatusName(status));
  }
  EXPECT_EQ(names.size(), std::size(expected));
}

TEST(VoNoiseVariance, RotationIsConstantAndPositionSigmaGrowsLinearlyWithRange) {
  const io::CameraSensorConfig cam = *TestSensors().cams[1];
  for (const double range : {0.0, 0.55, 2.0, 4.1}) {
    const Vector6d v = VoNoiseVariance(cam, range);
    const double sigma_pos = cam.vo_sigma_position_base + cam.vo_sigma_position_per_metre * range;
    for (int k = 0; k < 3; ++k) {
      EXPECT_DOUBLE_EQ(v[k], cam.vo_sigma_rotation * cam.vo_sigma_rotation);
      EXPECT_NEAR(v[3 + k], sigma_pos * sigma_pos, 1e-15);
    }
  }
  // sqrt of the position variance is affine in range: equal steps give equal increments.
  const double s0 = std::sqrt(VoNoiseVariance(cam, 1.0)[3]);
  const double s1 = std::sqrt(VoNoiseVariance(cam, 2.0)[3]);
  const double s2 = std::sqrt(VoNoiseVariance(cam, 3.0)[3]);
  EXPECT_NEAR(s1 - s0, s2 - s1, 1e-12);
  EXPECT_NEAR(s1 - s0, cam.vo_sigma_position_per_metre, 1e-12);
}

TEST(LinearizeVo, ResidualIsTheRightPerturbationOfThePrediction) {
  const io::CameraSensorConfig cam = *TestSensors().cams[1];
  const Eigen::Matrix3d R = SomeAttitude();
  const Eigen::Vector3d p = SomePosition();
  const SE3d T_T_C = SE3d(R, p) * cam.T_I_C;
  // Exact row: zero residual, and the prediction is h = T_T_I T_I_C.
  const VoLinearization exact = LinearizeVo(R, p, cam.T_I_C, T_T_C);
  EXPECT_LT(exact.residual.norm(), 1e-12);
  EXPECT_LT((exact.T_T_C_pred.Matrix() - T_T_C.Matrix()).norm(), 1e-12);
  // A row R_meas = R_pred Exp(a), p_meas = p_pred + b gives exactly r = [a; b] (large a too).
  const Eigen::Vector3d a(0.3, -0.2, 0.5), b(0.05, -0.4, 0.2);
  const SE3d meas(T_T_C.R() * ExpSO3<double>(a), T_T_C.translation() + b);
  const VoLinearization lin = LinearizeVo(R, p, cam.T_I_C, meas);
  EXPECT_LT((lin.residual.head<3>() - a).norm(), 1e-12);
  EXPECT_LT((lin.residual.tail<3>() - b).norm(), 1e-12);
  // Structure: position does not enter the rotation rows, and enters the position rows as I.
  EXPECT_LT((lin.H.block<3, 3>(0, 3)).norm(), 1e-15);
  EXPECT_LT((lin.H.block<3, 3>(3, 3) - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  // At zero residual (Jl^-1 = I) the rotation block is R_I_C^T: an attitude error of I shows in
  // C's frame.
  EXPECT_LT((exact.H.block<3, 3>(0, 0) - cam.T_I_C.R().transpose()).norm(), 1e-12);
}

TEST(LinearizeVo, FirstOrderModelHoldsAgainstTheExactResidual) {
  // r(dx) = r(0) - H dx + O(|dx|^2), at a residual of ~0.1 rad / 0.1 m: the error of the linear
  // model must shrink quadratically with the step.
  const io::CameraSensorConfig cam = *TestSensors().cams[0];
  const Eigen::Matrix3d R = SomeAttitude();
  const Eigen::Vector3d p = SomePosition();
  const SE3d T_T_C = SE3d(R, p) * cam.T_I_C;
  const SE3d meas(T_T_C.R() * ExpSO3<double>(Eigen::Vector3d(0.06, -0.05, 0.06)),
                  T_T_C.translation() + Eigen::Vector3d(0.1, 0.0, -0.05));
  const VoLinearization lin = LinearizeVo(R, p, cam.T_I_C, meas);
  Vector6d dir;
  dir << 0.3, -0.5, 0.2, 0.4, 0.1, -0.6;
  double previous = 0.0;
  for (const double h : {1e-2, 5e-3, 2.5e-3}) {
    const Vector6d dx = h * dir;
    const VoLinearization moved =
        LinearizeVo(R * ExpSO3<double>(dx.head<3>()), p + dx.tail<3>(), cam.T_I_C, meas);
    const double err = (moved.residual - (lin.residual - lin.H * dx)).norm();
    EXPECT_LT(err, 5.0 * h * h) << "h " << h;
    if (previous > 0.0) {
      EXPECT_NEAR(previous / err, 4.0, 0.5) << "h " << h;  // quadratic
    }
    previous = err;
  }
}

TEST(ImuPoseFromVo, InvertsTheMeasurementModel) {
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const io::CameraSensorConfig cam = *TestSensors().cams[c];
    io::VoMeasurement row;
    row.camera = c;
    row.T_T_C = SE3d(SomeAttitude(), SomePosition()) * cam.T_I_C;
    const VoPoseOfImu pose = ImuPoseFromVo(row, cam);
    EXPECT_LT((pose.R_T_I - SomeAttitude()).norm(), 1e-12);
    EXPECT_LT((pose.p_T_I - SomePosition()).norm(), 1e-12);
    // Back through h: the row again.
    const SE3d back = SE3d(pose.R_T_I, pose.p_T_I) * cam.T_I_C;
    EXPECT_LT((back.Matrix() - row.T_T_C.Matrix()).norm(), 1e-12);
  }
}

TEST(ImuPoseFromVo, CovarianceMapsBackToTheMeasurementNoise) {
  // The pose of I from a row is h^-1 of it, so (to first order) H Cov H^T is the row's noise.
  const io::CameraSensorConfig cam = *TestSensors().cams[1];
  io::VoMeasurement row;
  row.camera = 1;
  row.T_T_C = SE3d(SomeAttitude(), SomePosition()) * cam.T_I_C;
  const VoPoseOfImu pose = ImuPoseFromVo(row, cam);
  EXPECT_LT((pose.covariance - pose.covariance.transpose()).norm(), 1e-18);
  const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(pose.covariance);
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
  const VoLinearization lin = LinearizeVo(pose.R_T_I, pose.p_T_I, cam.T_I_C, row.T_T_C);
  const Matrix6d noise = VoNoiseVariance(cam, row.T_T_C.translation().norm()).asDiagonal();
  EXPECT_LT((lin.H * pose.covariance * lin.H.transpose() - noise).norm(), 1e-9 * noise.norm());
}

TEST(ImuPoseFromVo, CovarianceMatchesMonteCarloOfTheNoiseModel) {
  // Rows drawn with the noise of docs/formats.md (R_meas = R_true Exp(n_rot), p_meas = p_true +
  // n_pos); the spread of [dtheta, dp] of the IMU poses (truth = estimate (+) error) must match the
  // stated covariance, lever-arm coupling included (rotation noise inflated so that it shows).
  io::CameraSensorConfig cam = *TestSensors().cams[0];
  cam.vo_sigma_rotation = 0.05;
  cam.T_I_C = SE3d(cam.T_I_C.R(), Eigen::Vector3d(0.3, -0.2, 0.1));
  const Eigen::Matrix3d R = SomeAttitude();
  const Eigen::Vector3d p = SomePosition();
  const SE3d truth = SE3d(R, p) * cam.T_I_C;
  const double sigma_pos = cam.VoSigmaPosition(truth.translation().norm());
  std::mt19937_64 rng(7);
  std::normal_distribution<double> n(0.0, 1.0);
  const int kDraws = 40000;
  Matrix6d sum = Matrix6d::Zero();
  Matrix6d stated = Matrix6d::Zero();
  for (int k = 0; k < kDraws; ++k) {
    const Eigen::Vector3d n_rot(n(rng), n(rng), n(rng));
    const Eigen::Vector3d n_pos(n(rng), n(rng), n(rng));
    io::VoMeasurement row;
    row.T_T_C = SE3d(truth.R() * ExpSO3<double>(cam.vo_sigma_rotation * n_rot),
                     truth.translation() + sigma_pos * n_pos);
    const VoPoseOfImu pose = ImuPoseFromVo(row, cam);
    Vector6d e;
    e << LogSO3<double>(pose.R_T_I.transpose() * R), p - pose.p_T_I;
    sum += e * e.transpose();
    stated += pose.covariance / kDraws;
  }
  const Matrix6d sample = sum / kDraws;
  // Entry-wise against the scale of the stated covariance: ~sqrt(2 / N) relative spread (0.7%),
  // plus the second-order terms of a 0.05 rad rotation noise.
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) {
      const double scale = std::sqrt(stated(i, i) * stated(j, j));
      EXPECT_NEAR(sample(i, j), stated(i, j), 0.04 * scale) << i << "," << j;
    }
  }
  // The lever arm couples attitude and position: the cross block is not negligible here.
  EXPECT_GT((stated.block<3, 3>(3, 0)).norm(), 0.3 * std::sqrt(stated(0, 0) * stated(3, 3)));
}

TEST(NavStateFromGroundTruth, CarriesEveryFieldOfTheTruth) {
  io::GroundTruthState g;
  g.t_ns = 123456789;
  g.T_T_I = SE3d(ExpSO3<double>(Eigen::Vector3d(0.1, -0.2, 0.3)), Eigen::Vector3d(1, 2, 3));
  g.v_T_I = Eigen::Vector3d(0.4, 0.5, -0.6);
  g.b_g = Eigen::Vector3d(1e-3, -2e-3, 3e-3);
  g.b_a = Eigen::Vector3d(0.01, 0.02, -0.03);
  const NavState x = NavStateFromGroundTruth(g);
  EXPECT_EQ(x.t_ns, g.t_ns);
  EXPECT_TRUE(x.R_T_I.isApprox(g.T_T_I.R(), 1e-15));
  EXPECT_EQ(x.p_T_I, g.T_T_I.translation());
  EXPECT_EQ(x.v_T_I, g.v_T_I);
  EXPECT_EQ(x.bias.b_g, g.b_g);
  EXPECT_EQ(x.bias.b_a, g.b_a);
}

}  // namespace
}  // namespace dualspec::filter
