// The hand-eye refinement on synthetic corner observations (exact projections + Gaussian noise,
// no rendering, for speed): accuracy against the truth, sigma consistency over seeds, both
// setups, the thermal camera chained through T_C1_C0 (held and refined), robot noise kept out of
// the camera, bad input.
#include "calib/handeye/problem.h"
#include "estimation/models/geometry/angles.h"

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "calib/dualspec/problem.h"
#include "calib/dualspec/synthetic_observations.h"
#include "calib/handeye/simulation.h"
#include "estimation/models/camera/camera.h"

namespace dualspec::calib {
namespace {

/// Error of an estimate in its [phi; p] parameterisation (R_true = R Exp(phi)), divided by the
/// reported sigmas.
Eigen::Matrix<double, 6, 1> NormalizedError(const TransformEstimate& e, const SE3d& truth) {
  Eigen::Matrix<double, 6, 1> d;
  d.head<3>() =
      LogQuaternion(Eigen::Quaterniond(e.T.rotation().conjugate() * truth.rotation())) * kRadToDeg;
  d.tail<3>() = (truth.translation() - e.T.translation()) * 1e3;
  Eigen::Matrix<double, 6, 1> sigma;
  sigma << e.rotation_sigma_deg, e.translation_sigma_mm;
  return d.cwiseQuotient(sigma);
}

HandEyeResult Solve(const HandEyeSimulation& sim, double pixel_sigma, uint64_t noise_seed,
                    const HandEyeOptions& options = {}) {
  std::mt19937_64 rng(noise_seed);
  const auto poses = SampleHandEyePoses(sim);
  return SolveHandEye(SyntheticHandEyeInput(sim, poses, pixel_sigma, &rng), options);
}

/// RMS of error/sigma over 20 seeds of 20 eye-in-hand poses, visible camera only, 0.15 px
/// corner noise, robot noise 0.02 deg / 0.1 mm (the simulation's), solved with `options`.
struct SigmaConsistency {
  double rms_rotation = 0, rms_translation = 0, rms_all = 0;
  double worst_rotation_deg = 0, worst_translation_mm = 0;
  /// Estimated over simulated robot sigma per seed (rotation, translation), when estimated.
  std::array<std::vector<double>, 2> robot_sigma_ratios;
};

SigmaConsistency MeasureSigmaConsistency(const HandEyeOptions& options, const std::string& label) {
  double sum_rotation = 0.0, sum_translation = 0.0;
  int n = 0;
  SigmaConsistency c;
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, seed, 0);
    const HandEyeResult r = Solve(sim, 0.15, 100 + seed, options);
    const Eigen::Matrix<double, 6, 1> e = NormalizedError(r.camera0, sim.X);
    sum_rotation += e.head<3>().squaredNorm();
    sum_translation += e.tail<3>().squaredNorm();
    n += 3;
    const auto [angle, distance] = PoseDistance(r.camera0.T, sim.X);
    c.worst_rotation_deg = std::max(c.worst_rotation_deg, angle * kRadToDeg);
    c.worst_translation_mm = std::max(c.worst_translation_mm, distance * 1e3);
    EXPECT_NEAR(r.noise_sigma_px[0], 0.15, 0.02) << seed;
    if (options.estimate_robot_noise) {
      c.robot_sigma_ratios[0].push_back(r.robot_rotation_sigma_deg / sim.robot_rotation_sigma_deg);
      c.robot_sigma_ratios[1].push_back(r.robot_translation_sigma_mm /
                                        sim.robot_translation_sigma_mm);
    }
  }
  c.rms_rotation = std::sqrt(sum_rotation / n);
  c.rms_translation = std::sqrt(sum_translation / n);
  c.rms_all = std::sqrt((sum_rotation + sum_translation) / (2 * n));
  std::cout << label << ": RMS error/sigma over 20 seeds: rotation " << c.rms_rotation
            << ", translation " << c.rms_translation << ", all " << c.rms_all << "; worst error "
            << c.worst_rotation_deg << " deg, " << c.worst_translation_mm << " mm\n";
  return c;
}

void ExpectConsistent(const SigmaConsistency& c) {
  EXPECT_GE(c.rms_all, 0.7);
  EXPECT_LE(c.rms_all, 1.5);
  EXPECT_GE(c.rms_rotation, 0.6);
  EXPECT_LE(c.rms_rotation, 1.6);
  EXPECT_GE(c.rms_translation, 0.6);
  EXPECT_LE(c.rms_translation, 1.6);
  EXPECT_LT(c.worst_rotation_deg, 0.08);
  EXPECT_LT(c.worst_translation_mm, 0.8);
}

TEST(HandEyeProblem, SigmaConsistentOverSeeds) {
  ExpectConsistent(MeasureSigmaConsistency(HandEyeOptions{}, "robot sigmas as simulated"));
}

TEST(HandEyeProblem, RobotSigmasEstimatedFromTheRightStartAreConsistent) {
  // What `dualspec handeye` does without robot sigma flags, on robots as noisy as its defaults:
  // the estimate (upwards from the start only) stays near them and the sigmas stay consistent.
  HandEyeOptions options;
  options.estimate_robot_noise = true;
  SigmaConsistency c = MeasureSigmaConsistency(options, "robot sigmas estimated from the truth");
  ExpectConsistent(c);
  for (int g = 0; g < 2; ++g) {
    std::vector<double>& ratios = c.robot_sigma_ratios[g];
    ASSERT_EQ(ratios.size(), 20u);
    std::sort(ratios.begin(), ratios.end());
    std::cout << (g == 0 ? "rotation" : "translation") << " robot sigma estimated/true: median "
              << (ratios[9] + ratios[10]) / 2 << ", range " << ratios.front() << " - "
              << ratios.back() << "\n";
    EXPECT_GE(ratios.front(), 1.0);
    EXPECT_LT((ratios[9] + ratios[10]) / 2, 1.25);
  }
}

TEST(HandEyeProblem, RobotSigmasEstimatedFromTooTightAreConsistent) {
  // A robot 5x noisier than the start (the defaults against a real arm): the camera's sigmas are
  // consistent all the same, and the robot's rotation sigma is recovered (the images fix each
  // camera's turn far better than the robot does: redundancy ~3 x 18). The translation's is
  // recovered only as far as the images resolve it (redundancy 5-15 here), so not asserted.
  HandEyeOptions options;
  options.estimate_robot_noise = true;
  options.robot_rotation_sigma_deg *= 0.2;
  options.robot_translation_sigma_mm *= 0.2;
  SigmaConsistency c = MeasureSigmaConsistency(options, "robot sigmas estimated from 5x too tight");
  ExpectConsistent(c);
  std::vector<double>& ratios = c.robot_sigma_ratios[0];
  ASSERT_EQ(ratios.size(), 20u);
  std::sort(ratios.begin(), ratios.end());
  std::cout << "rotation robot sigma estimated/true: median " << (ratios[9] + ratios[10]) / 2
            << ", range " << ratios.front() << " - " << ratios.back() << "\n";
  EXPECT_NEAR((ratios[9] + ratios[10]) / 2, 1.0, 0.1);
  EXPECT_GT(ratios.front(), 0.7);
  EXPECT_LT(ratios.back(), 1.4);
}

TEST(HandEyeProblem, EyeToHand) {
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeToHand, 20, 7, 0);
  const HandEyeResult r = Solve(sim, 0.15, 8);
  const Eigen::Matrix<double, 6, 1> e = NormalizedError(r.camera0, sim.X);
  EXPECT_LT(e.cwiseAbs().maxCoeff(), 4.0) << e.transpose();
  const Eigen::Matrix<double, 6, 1> b = NormalizedError(r.board, sim.Z);
  EXPECT_LT(b.cwiseAbs().maxCoeff(), 4.0) << b.transpose();
  EXPECT_LT(PoseDistance(r.camera0.T, sim.X).first, 0.05 * kDegToRad);
  EXPECT_LT(PoseDistance(r.camera0.T, sim.X).second, 1.0e-3);
  EXPECT_EQ(r.hand_frame(), "B");
}

TEST(HandEyeProblem, ThermalChainedHeldAndRefined) {
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 11, 160);
  const SE3d T_E_C1 = sim.X * sim.set.rig.T_Ci_C0[1].inverse();
  for (const bool refine : {false, true}) {
    HandEyeOptions options;
    options.refine_extrinsic = refine;
    const HandEyeResult r = Solve(sim, 0.15, 12, options);
    ASSERT_TRUE(r.has_camera1);
    EXPECT_TRUE(r.thermal_used);
    EXPECT_EQ(r.extrinsic_refined, refine);
    EXPECT_GT(r.num_points[1], 500);
    const Eigen::Matrix<double, 6, 1> e = NormalizedError(r.camera1, T_E_C1);
    EXPECT_LT(e.cwiseAbs().maxCoeff(), 4.0) << refine << ": " << e.transpose();
    if (refine) {
      // The refined extrinsic still matches the truth; its uncertainty widens that of T_E_C1.
      EXPECT_LT(PoseDistance(r.T_C1_C0, sim.set.rig.T_Ci_C0[1]).second, 1e-3);
      EXPECT_GT(r.camera1.translation_sigma_mm.norm(), r.camera0.translation_sigma_mm.norm());
    } else {
      EXPECT_EQ(PoseDistance(r.T_C1_C0, sim.set.rig.T_Ci_C0[1]).second, 0.0);
    }
  }
}

TEST(HandEyeProblem, RobotNoiseIsNotForcedIntoTheCamera) {
  // Large robot noise (0.2 deg / 1 mm) told to the problem: the per-pose robot corrections absorb
  // it and T_E_C0 stays consistent with its sigma; the estimated robot poses are closer to the
  // truth than the reports.
  HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 13, 0);
  sim.robot_rotation_sigma_deg = 0.2;
  sim.robot_translation_sigma_mm = 1.0;
  HandEyeOptions options;
  options.robot_rotation_sigma_deg = 0.2;
  options.robot_translation_sigma_mm = 1.0;
  const auto poses = SampleHandEyePoses(sim);
  std::mt19937_64 rng(14);
  const HandEyeResult r = SolveHandEye(SyntheticHandEyeInput(sim, poses, 0.15, &rng), options);
  const Eigen::Matrix<double, 6, 1> e = NormalizedError(r.camera0, sim.X);
  EXPECT_LT(e.cwiseAbs().maxCoeff(), 4.0) << e.transpose();
  double reported = 0.0, estimated = 0.0;
  for (const SimulatedHandEyePose& pose : poses) {
    reported += PoseDistance(pose.T_B_E_reported, pose.T_B_E_true).first;
    estimated += PoseDistance(r.robot_poses.at(pose.stem), pose.T_B_E_true).first;
  }
  EXPECT_LT(estimated, reported);
  EXPECT_NEAR(r.robot_translation_rms_mm, std::sqrt(3.0) * 1.0, 0.8);
  // Treating the robot as exact (sigmas 100 times too small) forces its error into T_E_C0: the
  // result is worse and its sigma no longer covers the error.
  HandEyeOptions forced = options;
  forced.robot_rotation_sigma_deg = 0.02;
  forced.robot_translation_sigma_mm = 0.1;
  rng.seed(14);
  const HandEyeResult f = SolveHandEye(SyntheticHandEyeInput(sim, poses, 0.15, &rng), forced);
  const Eigen::Matrix<double, 6, 1> ef = NormalizedError(f.camera0, sim.X);
  std::cout << "error/sigma with the robot prior " << e.cwiseAbs().maxCoeff()
            << ", robot forced exact " << ef.cwiseAbs().maxCoeff() << "\n";
  EXPECT_GT(ef.cwiseAbs().maxCoeff(), 2.0 * e.cwiseAbs().maxCoeff());
  EXPECT_GT(PoseDistance(f.camera0.T, sim.X).second, PoseDistance(r.camera0.T, sim.X).second);
}

TEST(HandEyeProblem, HeldExtrinsicUncertaintyReachesTheChainWithoutThermalViews) {
  // Thermal views not used: T_E_C1 is X * T_C1_C0^-1 all the same, and its sigma must carry the
  // camchain's T_C1_C0 uncertainty (0.05 deg, 0.5 mm per axis), not X's alone.
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 12, 31, 160);
  std::mt19937_64 rng(32);
  HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
  Eigen::Matrix<double, 6, 6> C_E = Eigen::Matrix<double, 6, 6>::Zero();
  C_E.diagonal() << Eigen::Vector3d::Constant(std::pow(0.05 * kDegToRad, 2)),
      Eigen::Vector3d::Constant(std::pow(0.5e-3, 2));
  input.calibration_uncertainty.T_C1_C0 = C_E;
  HandEyeOptions options;
  options.use_thermal = false;
  const HandEyeResult r = SolveHandEye(input, options);
  EXPECT_FALSE(r.thermal_used);
  EXPECT_EQ(r.considered, std::vector<std::string>{"T_C1_C0"});
  EXPECT_GE(r.camera1.rotation_sigma_deg.minCoeff(), 0.05);
  EXPECT_GE(r.camera1.translation_sigma_mm.minCoeff(), 0.5);
  EXPECT_LT(r.camera0.rotation_sigma_deg.maxCoeff(), 0.05);  // X itself is not widened
}

TEST(HandEyeProblem, ConsideredIntrinsicsWidenARefinedExtrinsicToo) {
  // With T_C1_C0 refined (not held), the intrinsics' uncertainty still enters X, the refined
  // T_C1_C0 and the chained T_E_C1; the estimates stay those of the exact solve.
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 12, 33, 160);
  std::mt19937_64 rng(34);
  HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
  for (int c = 0; c < 2; ++c) {
    const Eigen::Index n = input.rig.cameras[c].params.size();
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(n, n);
    C.diagonal().head<4>() = Eigen::Vector4d::Constant(0.25);  // 0.5 px on f and c
    input.calibration_uncertainty.intrinsics[c] = C;
  }
  HandEyeOptions options;
  options.refine_extrinsic = true;
  HandEyeOptions exact = options;
  exact.consider_calibration_uncertainty = false;
  const HandEyeResult r = SolveHandEye(input, options);
  const HandEyeResult e = SolveHandEye(input, exact);
  ASSERT_TRUE(r.extrinsic_refined);
  EXPECT_EQ(r.considered, (std::vector<std::string>{"cam0 intrinsics", "cam1 intrinsics"}));
  EXPECT_LT(PoseDistance(r.extrinsic.T, e.extrinsic.T).second, 1e-12);
  for (const auto& [with, without] :
       {std::make_pair(r.camera0, e.camera0), std::make_pair(r.camera1, e.camera1),
        std::make_pair(r.extrinsic, e.extrinsic)}) {
    EXPECT_GT(with.translation_sigma_mm.norm(), without.translation_sigma_mm.norm());
    EXPECT_GT(with.rotation_sigma_deg.norm(), without.rotation_sigma_deg.norm());
    EXPECT_TRUE(with.covariance.isApprox(with.covariance.transpose()));
  }
}

TEST(HandEyeProblem, ImageOfAnotherSizeThanTheCamchainsIsSkipped) {
  // An image of another camera in the folder (or the camchain of another rig) would otherwise be
  // solved through the wrong intrinsics: skipped with the reason, and a warning naming it.
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 12, 21, 0);
  std::mt19937_64 rng(22);
  HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
  for (HandEyeView& view : input.views) {
    view.image_width = input.rig.cameras[0].width;
    view.image_height = input.rig.cameras[0].height;
  }
  input.views[3].image_width = 1280;
  input.views[3].image_path = "visible/odd.png";
  const HandEyeResult r = SolveHandEye(input, HandEyeOptions());
  EXPECT_FALSE(r.views[3].used);
  EXPECT_NE(r.views[3].reason.find("the image is 1280x"), std::string::npos) << r.views[3].reason;
  ASSERT_FALSE(r.warnings.empty());
  EXPECT_NE(r.warnings.front().find("1 image(s) skipped"), std::string::npos) << r.warnings.front();
  EXPECT_NE(r.warnings.front().find("visible/odd.png"), std::string::npos) << r.warnings.front();
  EXPECT_EQ(r.num_poses_used, 11);
}

TEST(HandEyeProblem, ViewsWithoutABoardPoseAreWarnedAbout) {
  // A camchain whose model cannot take a camera's corners back to rays (a mistyped distortion
  // coefficient, say) leaves no board pose for that camera's views: warned, not silent.
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 12, 21, 0);
  std::mt19937_64 rng(22);
  HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
  for (Eigen::Vector2d& pixel : input.views[3].pixels) pixel = Eigen::Vector2d(1e300, -1e300);
  const HandEyeResult r = SolveHandEye(input, HandEyeOptions());
  EXPECT_FALSE(r.views[3].used);
  EXPECT_NE(r.views[3].reason.find("PnP failed"), std::string::npos) << r.views[3].reason;
  bool warned = false;
  for (const std::string& w : r.warnings)
    warned = warned || w.find(
                           "1 of the 12 camera 0 (visible) views give no board pose through "
                           "the camchain's cam0 model") != std::string::npos;
  EXPECT_TRUE(warned) << (r.warnings.empty() ? "" : r.warnings.front());
  EXPECT_EQ(r.num_poses_used, 11);
}

/// A covariance with the given 1-sigmas and correlation `rho` between neighbouring entries of
/// the pairs (0, 1) and (2, 3) (fx-fy and cx-cy are correlated in a real calibration).
Eigen::MatrixXd CalibrationCovariance(const std::vector<double>& sigma, double rho) {
  const Eigen::Index n = static_cast<Eigen::Index>(sigma.size());
  Eigen::MatrixXd C = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i) C(i, i) = sigma[i] * sigma[i];
  for (Eigen::Index i : {0, 2}) {
    if (i + 1 >= n) continue;
    C(i, i + 1) = C(i + 1, i) = rho * sigma[i] * sigma[i + 1];
  }
  return C;
}

/// One draw from N(0, C).
Eigen::VectorXd Draw(const Eigen::MatrixXd& C, std::mt19937_64* rng) {
  std::normal_distribution<double> normal;
  Eigen::VectorXd z(C.rows());
  for (Eigen::Index i = 0; i < z.size(); ++i) z[i] = normal(*rng);
  return Eigen::MatrixXd(C.llt().matrixL()) * z;
}

TEST(HandEyeProblem, SigmasIncludeTheCamchainsUncertainty) {
  // The camchain given to the hand-eye solve is itself an estimate. Here its intrinsics (both
  // cameras) and T_C1_C0 are the truth plus one draw from the covariance the camchain states
  // (levels of a modest calibration: visible f 0.8 px, c 0.6 px; thermal f 0.5 px, c 0.4 px;
  // T_C1_C0 0.05 deg / 0.5 mm), 20 seeds of 20 eye-in-hand poses with both cameras. Taking the
  // calibration as exact, the errors of T_E_C0 and T_E_C1 run far beyond their sigmas; with its
  // covariance considered, RMS(error / sigma) is about 1 and the estimates are the same.
  constexpr int kSeeds = 20;
  std::array<double, 2> sum_exact = {0.0, 0.0}, sum_considered = {0.0, 0.0};
  int n = 0;
  for (uint64_t seed = 1; seed <= kSeeds; ++seed) {
    const HandEyeSimulation sim =
        DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 40 + seed, 160);
    std::mt19937_64 rng(500 + seed);
    const auto poses = SampleHandEyePoses(sim);
    HandEyeInput input = SyntheticHandEyeInput(sim, poses, 0.15, &rng);
    const std::array<std::vector<double>, 2> sigma = {
        std::vector<double>{0.8, 0.8, 0.6, 0.6, 2e-3, 5e-3, 1e-4, 1e-4, 5e-3},
        std::vector<double>{0.5, 0.5, 0.4, 0.4, 3e-3, 8e-3, 2e-4, 2e-4, 8e-3}};
    for (int c = 0; c < 2; ++c) {
      Eigen::VectorXd& params = input.rig.cameras[c].params;
      const std::vector<double> s(sigma[c].begin(), sigma[c].begin() + params.size());
      input.calibration_uncertainty.intrinsics[c] = CalibrationCovariance(s, 0.9);
      params += Draw(input.calibration_uncertainty.intrinsics[c], &rng);
    }
    Eigen::Matrix<double, 6, 6> C_E = Eigen::Matrix<double, 6, 6>::Zero();
    C_E.diagonal() << Eigen::Vector3d::Constant(std::pow(0.05 * kDegToRad, 2)),
        Eigen::Vector3d::Constant(std::pow(0.5e-3, 2));
    input.calibration_uncertainty.T_C1_C0 = C_E;
    const SE3d T_C1_C0_true = sim.set.rig.T_Ci_C0[1];
    const Eigen::VectorXd d = Draw(C_E, &rng);
    input.rig.T_Ci_C0[1] =
        SE3d(T_C1_C0_true.rotation() * ExpQuaternion(Eigen::Vector3d(d.head<3>())),
             Eigen::Vector3d(T_C1_C0_true.translation() + d.tail<3>()));
    const SE3d T_E_C1_true = sim.X * T_C1_C0_true.inverse();

    HandEyeOptions exact;
    exact.consider_calibration_uncertainty = false;
    const HandEyeResult re = SolveHandEye(input, exact);
    const HandEyeResult rc = SolveHandEye(input, HandEyeOptions());
    EXPECT_TRUE(re.considered.empty());
    EXPECT_EQ(rc.considered,
              (std::vector<std::string>{"cam0 intrinsics", "cam1 intrinsics", "T_C1_C0"}));
    EXPECT_LT(PoseDistance(re.camera0.T, rc.camera0.T).second, 1e-9);
    for (int k = 0; k < 2; ++k) {
      const SE3d& truth = k == 0 ? sim.X : T_E_C1_true;
      sum_exact[k] += NormalizedError(k == 0 ? re.camera0 : re.camera1, truth).squaredNorm();
      sum_considered[k] += NormalizedError(k == 0 ? rc.camera0 : rc.camera1, truth).squaredNorm();
    }
    n += 6;
  }
  for (int k = 0; k < 2; ++k) {
    const double rms_exact = std::sqrt(sum_exact[k] / n);
    const double rms_considered = std::sqrt(sum_considered[k] / n);
    std::cout << "T_E_C" << k << " RMS(error/sigma) over " << kSeeds
              << " seeds: calibration taken as exact " << rms_exact << ", its covariance "
              << "considered " << rms_considered << "\n";
    EXPECT_GT(rms_exact, 2.0) << k;
    EXPECT_GE(rms_considered, 0.7) << k;
    EXPECT_LE(rms_considered, 1.4) << k;
  }
}

TEST(HandEyeProblem, SigmasIncludeTheCamchainsCrossCovariances) {
  // A real calibration's intrinsics and T_C1_C0 are estimated together and correlated (the
  // thermal principal point with the extrinsic rotation, above all). Here the camchain error is
  // one draw from the joint covariance of an actual (synthetic, 10-pair) calibration of the same
  // rig, as calibrate writes it (joint_covariance); the hand-eye sigmas with that joint
  // covariance are checked over 20 seeds against those with its blocks taken as independent.
  const HandEyeSimulation base = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 61, 160);
  SyntheticSetSpec spec;
  spec.rig = base.set.rig;
  spec.board = base.set.board;
  spec.num_pairs = 10;
  spec.noise_px = {0.3, 0.3};
  spec.seed = 5;
  CalibrationOptions calibration_options;  // the rig's models (radtan4 has 8 parameters)
  for (int c = 0; c < 2; ++c)
    calibration_options.models[c] = spec.rig.cameras[c].params.size() == 8
                                        ? IntrinsicsModel::kRadtan4
                                        : IntrinsicsModel::kRadtan5;
  const CalibrationResult calibration =
      Calibrate(SynthesizeObservations(spec).observations, spec.board, calibration_options);
  ASSERT_TRUE(calibration.has_extrinsic);
  const Eigen::MatrixXd& joint = calibration.joint_covariance;
  const Eigen::Index n0 = calibration.cameras[0].covariance.rows();
  const Eigen::Index n1 = calibration.cameras[1].covariance.rows();
  ASSERT_EQ(joint.rows(), n0 + n1 + 6);
  // Its blocks are the per-camera and extrinsic covariances the camchain also carries.
  EXPECT_TRUE(joint.topLeftCorner(n0, n0).isApprox(calibration.cameras[0].covariance));
  EXPECT_TRUE(joint.block(n0, n0, n1, n1).isApprox(calibration.cameras[1].covariance));
  EXPECT_TRUE((joint.bottomRightCorner<6, 6>().isApprox(calibration.extrinsic_covariance)));
  const Eigen::VectorXd s = joint.diagonal().cwiseSqrt();
  const Eigen::MatrixXd correlation = s.asDiagonal().inverse() * joint * s.asDiagonal().inverse();
  const double strongest = correlation.block(n0, n0 + n1, n1, 6).cwiseAbs().maxCoeff();
  std::cout << "largest |correlation| of cam1 intrinsics with T_C1_C0: " << strongest << "\n";
  EXPECT_GT(strongest, 0.5);

  constexpr int kSeeds = 20;
  std::array<double, 2> sum_joint = {0.0, 0.0}, sum_blocks = {0.0, 0.0};
  double sum_unlinked = 0.0;  // T_E_C1 without thermal views: X * T_C1_C0^-1, correlated
  int n = 0;
  for (uint64_t seed = 1; seed <= kSeeds; ++seed) {
    const HandEyeSimulation sim =
        DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 60 + seed, 160);
    std::mt19937_64 rng(700 + seed);
    HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
    const Eigen::VectorXd d = Draw(joint, &rng);
    input.rig.cameras[0].params += d.head(n0);
    input.rig.cameras[1].params += d.segment(n0, n1);
    const SE3d T_C1_C0_true = sim.set.rig.T_Ci_C0[1];
    input.rig.T_Ci_C0[1] =
        SE3d(T_C1_C0_true.rotation() * ExpQuaternion(Eigen::Vector3d(d.segment<3>(n0 + n1))),
             Eigen::Vector3d(T_C1_C0_true.translation() + d.tail<3>()));
    CalibrationUncertainty& u = input.calibration_uncertainty;
    u.intrinsics = {calibration.cameras[0].covariance, calibration.cameras[1].covariance};
    u.T_C1_C0 = calibration.extrinsic_covariance;
    u.joint = joint;
    const HandEyeResult with_joint = SolveHandEye(input, {});
    EXPECT_EQ(with_joint.considered, (std::vector<std::string>{"cam0 intrinsics", "cam1 intrinsics",
                                                               "T_C1_C0", "their correlations"}));
    HandEyeOptions visible_only;
    visible_only.use_thermal = false;
    const HandEyeResult unlinked = SolveHandEye(input, visible_only);
    u.joint.resize(0, 0);
    const HandEyeResult with_blocks = SolveHandEye(input, {});
    EXPECT_LT(PoseDistance(with_joint.camera0.T, with_blocks.camera0.T).second, 1e-12);
    const SE3d T_E_C1_true = sim.X * T_C1_C0_true.inverse();
    sum_unlinked += NormalizedError(unlinked.camera1, T_E_C1_true).squaredNorm();
    for (int k = 0; k < 2; ++k) {
      const SE3d& truth = k == 0 ? sim.X : T_E_C1_true;
      sum_joint[k] +=
          NormalizedError(k == 0 ? with_joint.camera0 : with_joint.camera1, truth).squaredNorm();
      sum_blocks[k] +=
          NormalizedError(k == 0 ? with_blocks.camera0 : with_blocks.camera1, truth).squaredNorm();
    }
    n += 6;
  }
  for (int k = 0; k < 2; ++k) {
    const double rms_joint = std::sqrt(sum_joint[k] / n);
    const double rms_blocks = std::sqrt(sum_blocks[k] / n);
    std::cout << "T_E_C" << k << " RMS(error/sigma) over " << kSeeds
              << " seeds, camchain error drawn from a calibration's joint covariance: with it "
              << rms_joint << ", its blocks as independent " << rms_blocks << "\n";
    EXPECT_GE(rms_joint, 0.7) << k;
    EXPECT_LE(rms_joint, 1.4) << k;
  }
  const double rms_unlinked = std::sqrt(sum_unlinked / n);
  std::cout << "T_E_C1 without thermal views, RMS(error/sigma) with the joint covariance: "
            << rms_unlinked << "\n";
  EXPECT_GE(rms_unlinked, 0.7);
  EXPECT_LE(rms_unlinked, 1.4);
}

/// T_E_C0 of the best of OpenCV's five cv::calibrateHandEye methods (rotation and translation
/// errors taken separately) from our PnP board poses and the reported robot poses.
std::pair<double, double> BestOpenCvErrors(const HandEyeInput& input, const SE3d& truth) {
  const std::map<std::string, SE3d> boards = EstimateBoardPoses(input, {});
  std::vector<cv::Mat> R_g2b, t_g2b, R_t2c, t_t2c;
  for (const io::RobotPose& pose : input.robot_poses) {
    const auto it = boards.find(pose.stem);
    if (it == boards.end()) continue;
    // Fresh matrices each time: eigen2cv writes into an existing buffer of the same size.
    cv::Mat Rg, tg, Rc, tc;
    cv::eigen2cv(Eigen::Matrix3d(pose.T_B_E.R()), Rg);
    cv::eigen2cv(Eigen::Vector3d(pose.T_B_E.translation()), tg);
    cv::eigen2cv(Eigen::Matrix3d(it->second.R()), Rc);
    cv::eigen2cv(Eigen::Vector3d(it->second.translation()), tc);
    R_g2b.push_back(Rg);
    t_g2b.push_back(tg);
    R_t2c.push_back(Rc);
    t_t2c.push_back(tc);
  }
  double best_r = 1e9, best_t = 1e9;
  for (const cv::HandEyeCalibrationMethod method :
       {cv::CALIB_HAND_EYE_TSAI, cv::CALIB_HAND_EYE_PARK, cv::CALIB_HAND_EYE_HORAUD,
        cv::CALIB_HAND_EYE_ANDREFF, cv::CALIB_HAND_EYE_DANIILIDIS}) {
    cv::Mat R, t;
    try {
      cv::calibrateHandEye(R_g2b, t_g2b, R_t2c, t_t2c, R, t, method);
    } catch (const cv::Exception&) {
      // OpenCV 4.6 throws now and then ("determinant(R) is null"); that method has no answer.
      continue;
    }
    Eigen::Matrix3d Re;
    Eigen::Vector3d te;
    cv::cv2eigen(R, Re);
    cv::cv2eigen(t, te);
    const auto [angle, distance] = PoseDistance(SE3d(Eigen::Matrix3d(ProjectToSO3(Re)), te), truth);
    best_r = std::min(best_r, angle * kRadToDeg);
    best_t = std::min(best_t, distance * 1e3);
  }
  return {best_r, best_t};
}

TEST(HandEyeProblem, HalvesTheBestOpenCvErrorAtRealCornerNoise) {
  // The robot noise (0.02 deg / 0.1 mm) and 0.5 px corner noise (the ViSP Franka set's
  // residual is 0.44 px), synthetic corners: where the image limits the result as much as the
  // robot, the joint problem weights every corner and every robot pose and the closed forms on
  // PnP poses do not. Over 8 seeds of 20 poses, RMS error of T_E_C0 at most half of the best
  // OpenCV method's (rotation and translation separately).
  double ours_r = 0, ours_t = 0, cv_r = 0, cv_t = 0;
  constexpr int kSeeds = 8;
  for (uint64_t seed = 1; seed <= kSeeds; ++seed) {
    HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 40 + seed, 0);
    sim.robot_rotation_sigma_deg = 0.02;
    sim.robot_translation_sigma_mm = 0.1;
    std::mt19937_64 rng(seed);
    const HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.5, &rng);
    HandEyeOptions options;
    options.robot_rotation_sigma_deg = 0.02;
    options.robot_translation_sigma_mm = 0.1;
    const HandEyeResult r = SolveHandEye(input, options);
    const auto [angle, distance] = PoseDistance(r.camera0.T, sim.X);
    ours_r += std::pow(angle * kRadToDeg, 2);
    ours_t += std::pow(distance * 1e3, 2);
    const auto [best_r, best_t] = BestOpenCvErrors(input, sim.X);
    cv_r += best_r * best_r;
    cv_t += best_t * best_t;
  }
  ours_r = std::sqrt(ours_r / kSeeds);
  ours_t = std::sqrt(ours_t / kSeeds);
  cv_r = std::sqrt(cv_r / kSeeds);
  cv_t = std::sqrt(cv_t / kSeeds);
  std::cout << "0.5 px corners, robot 0.02 deg / 0.1 mm, RMS over " << kSeeds << " seeds: ours "
            << ours_r << " deg / " << ours_t << " mm; best OpenCV " << cv_r << " deg / " << cv_t
            << " mm\n";
  EXPECT_LE(ours_r, 0.5 * cv_r);
  EXPECT_LE(ours_t, 0.5 * cv_t);
}

HandEyeInput BaseInput() {
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 6, 21, 0);
  std::mt19937_64 rng(1);
  return SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.1, &rng);
}

std::string ErrorOf(const HandEyeInput& input, const HandEyeOptions& options = {}) {
  try {
    SolveHandEye(input, options);
  } catch (const HandEyeInputError& e) {
    return e.what();
  }
  return "";
}

TEST(HandEyeProblem, BadInputGivesClearErrors) {
  EXPECT_EQ(ErrorOf(BaseInput()), "");
  {
    HandEyeInput input = BaseInput();
    for (io::RobotPose& pose : input.robot_poses) pose.stem = "robot_" + pose.stem;
    EXPECT_NE(ErrorOf(input).find("no image stem matches a robot pose"), std::string::npos)
        << ErrorOf(input);
  }
  {
    HandEyeInput input = BaseInput();
    input.robot_poses.resize(2);
    EXPECT_NE(ErrorOf(input).find("2 robot poses with a usable board view"), std::string::npos)
        << ErrorOf(input);
  }
  {
    HandEyeInput input = BaseInput();
    for (HandEyeView& view : input.views) view.pixels.resize(3), view.points_K.resize(3);
    EXPECT_NE(ErrorOf(input).find("0 robot poses with a usable board view"), std::string::npos)
        << ErrorOf(input);
  }
  {
    HandEyeInput input = BaseInput();
    input.rig.cameras[0].params[0] = -1;
    EXPECT_NE(ErrorOf(input).find("camera rig"), std::string::npos) << ErrorOf(input);
  }
  {
    HandEyeInput input = BaseInput();
    input.views.push_back(input.views.front());
    EXPECT_NE(ErrorOf(input).find("have the stem"), std::string::npos) << ErrorOf(input);
  }
  {
    HandEyeOptions options;
    options.robot_rotation_sigma_deg = 0;
    EXPECT_NE(ErrorOf(BaseInput(), options).find("sigmas must be positive"), std::string::npos);
  }
}

TEST(HandEyeProblem, RotationsAboutOneAxisOnlyAreRejected) {
  // The flange turns about its own z only (a wrist-only motion), the board seen each time.
  HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 6, 31, 0);
  const SE3d T_B_E0 = SampleHandEyePoses(sim).front().T_B_E_true;
  HandEyeInput input;
  input.setup = HandEyeSetup::kEyeInHand;
  input.rig = sim.set.rig;
  const Camera camera = *Camera::Create(sim.set.rig.cameras[0]);
  for (int i = 0; i < 6; ++i) {
    const std::string stem = "pose_" + std::to_string(i);
    const SE3d T_B_E =
        T_B_E0 * SE3d(ExpQuaternion(Eigen::Vector3d(0, 0, (i - 2.5) * 4 * kDegToRad)),
                      Eigen::Vector3d(0.01 * i, 0, 0));
    input.robot_poses.push_back({stem, T_B_E});
    const SE3d T_C0_K = sim.X.inverse() * T_B_E.inverse() * sim.Z;
    HandEyeView view;
    view.stem = stem;
    for (const Eigen::Vector3d& p : sim.set.board.CornersInBoard()) {
      Eigen::Vector2d px;
      if (!camera.Project(T_C0_K * p, &px)) continue;
      view.points_K.push_back(p);
      view.pixels.push_back(px);
    }
    input.views.push_back(view);
  }
  const std::string error = ErrorOf(input);
  EXPECT_NE(error.find("about (nearly) the same axis"), std::string::npos) << error;
}

}  // namespace
}  // namespace dualspec::calib
