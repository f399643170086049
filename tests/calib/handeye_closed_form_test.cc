// Closed-form hand-eye: exact on noise-free data (AX=XB Park-Martin, AX=ZB Shah, both setups),
// motion-pair selection, and the degeneracy errors that say which motion to add.
#include "calib/handeye/closed_form.h"
#include "estimation/models/geometry/angles.h"

#include <gtest/gtest.h>

#include <random>

#include "calib/handeye/simulation.h"

namespace dualspec::calib {
namespace {

struct Chain {
  std::vector<SE3d> T_W_H, T_C_K;
};

Chain FromSimulation(const HandEyeSimulation& sim, bool reported) {
  Chain chain;
  for (const SimulatedHandEyePose& pose : SampleHandEyePoses(sim)) {
    const SE3d T_B_E = reported ? pose.T_B_E_reported : pose.T_B_E_true;
    chain.T_W_H.push_back(sim.setup == HandEyeSetup::kEyeInHand ? T_B_E : T_B_E.inverse());
    chain.T_C_K.push_back(pose.T_C0_K);
  }
  return chain;
}

TEST(HandEyeClosedForm, ExactWithoutNoiseBothSetups) {
  for (const HandEyeSetup setup : {HandEyeSetup::kEyeInHand, HandEyeSetup::kEyeToHand}) {
    const HandEyeSimulation sim = DefaultHandEyeSimulation(setup, 12, 3, 0);
    const Chain chain = FromSimulation(sim, false);
    MotionPairReport report;
    const auto pairs = SelectMotionPairs(chain.T_W_H, {}, "flange", &report);
    EXPECT_EQ(report.num_pairs, 66);
    EXPECT_EQ(report.num_used + report.num_small_rotation + report.num_near_half_turn, 66);
    const SE3d X = SolveAxXbParkMartin(chain.T_W_H, chain.T_C_K, pairs);
    EXPECT_LT(PoseDistance(X, sim.X).first, 1e-9) << ToString(setup);
    EXPECT_LT(PoseDistance(X, sim.X).second, 1e-9) << ToString(setup);
    const SE3d Z = BoardInWorld(chain.T_W_H, chain.T_C_K, X);
    EXPECT_LT(PoseDistance(Z, sim.Z).first, 1e-9);
    EXPECT_LT(PoseDistance(Z, sim.Z).second, 1e-9);
    const AxZbSolution shah = SolveAxZbShah(chain.T_W_H, chain.T_C_K);
    EXPECT_LT(PoseDistance(shah.X, sim.X).first, 1e-9) << ToString(setup);
    EXPECT_LT(PoseDistance(shah.X, sim.X).second, 1e-9) << ToString(setup);
    EXPECT_LT(PoseDistance(shah.Z, sim.Z).first, 1e-9);
    EXPECT_LT(PoseDistance(shah.Z, sim.Z).second, 1e-9);
  }
}

TEST(HandEyeClosedForm, CloseUnderRobotNoise) {
  // 0.02 deg / 0.1 mm robot noise, exact board poses: errors of the order of the noise.
  const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 5, 0);
  const Chain chain = FromSimulation(sim, true);
  const auto pairs = SelectMotionPairs(chain.T_W_H, {}, "flange", nullptr);
  const SE3d X = SolveAxXbParkMartin(chain.T_W_H, chain.T_C_K, pairs);
  EXPECT_LT(PoseDistance(X, sim.X).first, 0.02 * kDegToRad);
  EXPECT_LT(PoseDistance(X, sim.X).second, 0.5e-3);
  const AxZbSolution shah = SolveAxZbShah(chain.T_W_H, chain.T_C_K);
  EXPECT_LT(PoseDistance(shah.X, sim.X).first, 0.05 * kDegToRad);
  EXPECT_LT(PoseDistance(shah.X, sim.X).second, 1e-3);
}

/// Poses of the flange turned about the given axes (angles in deg) with some translation.
std::vector<SE3d> Motions(const std::vector<std::pair<Eigen::Vector3d, double>>& rotations) {
  std::vector<SE3d> poses;
  for (size_t i = 0; i < rotations.size(); ++i) {
    poses.push_back(SE3d(ExpQuaternion(Eigen::Vector3d(rotations[i].first.normalized() *
                                                       rotations[i].second * kDegToRad)),
                         Eigen::Vector3d(0.4 + 0.05 * i, 0.1 * std::sin(i), 0.3)));
  }
  return poses;
}

std::string SelectionError(const std::vector<SE3d>& poses, MotionPairOptions options = {}) {
  try {
    SelectMotionPairs(poses, options, "flange", nullptr);
  } catch (const HandEyeInputError& e) {
    return e.what();
  }
  return "";
}

TEST(HandEyeClosedForm, DegenerateMotionSaysWhatToAdd) {
  const Eigen::Vector3d z = Eigen::Vector3d::UnitZ(), x = Eigen::Vector3d::UnitX();
  // Two poses.
  EXPECT_NE(SelectionError(Motions({{z, 0}, {z, 30}}))
                .find("2 robot poses with a board view; at "
                      "least 3 are needed"),
            std::string::npos);
  // Rotations about z only: parallel axes.
  const std::string parallel = SelectionError(Motions({{z, 0}, {z, 20}, {z, 40}, {z, -25}}));
  EXPECT_NE(parallel.find("about (nearly) the same axis [0.00, 0.00, 1.00]"), std::string::npos)
      << parallel;
  EXPECT_NE(parallel.find("perpendicular axis"), std::string::npos) << parallel;
  // Tiny rotations.
  const std::string small = SelectionError(Motions({{z, 0}, {x, 1}, {z, 1.5}, {x, -1}}));
  EXPECT_NE(small.find("too little rotation"), std::string::npos) << small;
  EXPECT_NE(small.find("largest relative rotation of the flange is"), std::string::npos) << small;
  // A good set passes; pairs below the threshold are dropped and counted.
  MotionPairReport report;
  const auto pairs = SelectMotionPairs(
      Motions({{z, 0}, {z, 2}, {x, 30}, {Eigen::Vector3d(1, 1, 0), 25}}), {}, "flange", &report);
  EXPECT_EQ(report.num_pairs, 6);
  EXPECT_EQ(report.num_small_rotation, 1);  // poses 0 and 1
  EXPECT_EQ(report.num_used, 5);
  EXPECT_EQ(pairs.size(), 5u);
  EXPECT_GT(report.axis_spread_deg, 40.0);
  EXPECT_NE(report.Summary().find("1 dropped: relative rotation too small"), std::string::npos)
      << report.Summary();
}

}  // namespace
}  // namespace dualspec::calib
