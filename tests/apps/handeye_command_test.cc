// `dualspec simulate-handeye` + `dualspec handeye` end to end: a rendered eye-in-hand set with a
// thermal camera gives handeye.yaml close to the truth and the per-pose report; bad input and
// degenerate motion and robot poses in millimetres exit 2 and write nothing; a wrong command line
// exits 64.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "estimation/io/camchain.h"
#include "estimation/io/csv.h"
#include "estimation/io/handeye.h"
#include "estimation/io/robot_poses.h"
#include "estimation/models/geometry/angles.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;
using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

/// One rendered set per test process (rendering dominates the run time). The folder is named
/// after the first test that asks for it: ctest runs the tests as parallel processes, which must
/// not render into one folder.
const fs::path& RenderedSet() {
  static const fs::path set = [] {
    const fs::path dir =
        fs::path(DUALSPEC_BINARY_DIR) / "test_scratch" /
        ("HandEyeCommand." +
         std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + ".set");
    fs::remove_all(dir);
    fs::create_directories(dir);
    const ToolRun run = RunTool(
        "simulate-handeye --sim_he_poses=12 --sim_he_thermal=80x60 "
        "--seed=5 --out='" +
            (dir / "SET").string() + "'",
        dir / "simulate.log");
    EXPECT_EQ(run.exit_code, 0) << run.output;
    return dir / "SET";
  }();
  return set;
}

std::string HandEyeArgs(const fs::path& set, const fs::path& out) {
  return "handeye --set='" + set.string() + "' --camchain='" +
         (RenderedSet() / "truth" / "camchain.yaml").string() + "' --out='" + out.string() + "'";
}

TEST(HandEyeCommand, SolvesARenderedSet) {
  const fs::path dir = testing::ScratchDir("run");
  const fs::path out = dir / "OUT";
  const ToolRun run = RunTool(HandEyeArgs(RenderedSet(), out), dir / "run.log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("hand-eye (eye_in_hand): 12 poses"), std::string::npos) << run.output;
  const io::HandEyeCalibration result = io::ReadHandEye(out / "handeye.yaml");
  const io::HandEyeCalibration truth = io::ReadHandEye(RenderedSet() / "truth" / "handeye.yaml");
  EXPECT_TRUE(result.eye_in_hand);
  ASSERT_TRUE(result.has_camera1);
  EXPECT_EQ(result.num_poses, 12);
  for (const auto& [estimate, reference] :
       {std::make_pair(result.camera0, truth.camera0),
        std::make_pair(result.camera1, truth.camera1), std::make_pair(result.board, truth.board)}) {
    const auto [angle, distance] = PoseDistance(estimate.T, reference.T);
    EXPECT_LT(angle * kRadToDeg, 4 * estimate.sigma_rotation_deg.norm());
    EXPECT_LT(distance * 1e3, 4 * estimate.sigma_translation_mm.norm());
    EXPECT_GT(estimate.sigma_rotation_deg.minCoeff(), 0.0);
    EXPECT_LT(estimate.sigma_rotation_deg.maxCoeff(), 0.05);
    EXPECT_LT(estimate.sigma_translation_mm.maxCoeff(), 0.5);
  }
  EXPECT_GT(result.residual_rms_px.x(), 0.0);
  EXPECT_LT(result.residual_rms_px.x(), 0.3);
  EXPECT_GT(result.residual_rms_px.y(), 0.0);
  int rows = 0;
  io::CsvReader poses(out / "handeye_poses.csv",
                      {"stem", "used", "num_views", "rms_px", "robot_correction_deg",
                       "robot_correction_mm", "reason"},
                      "");
  while (poses.Next()) {
    ++rows;
    EXPECT_EQ(poses.row().Int64(1), 1);
    EXPECT_EQ(poses.row().Int64(2), 2);
  }
  EXPECT_EQ(rows, 12);
}

TEST(HandEyeCommand, BadInputWritesNothing) {
  const fs::path dir = testing::ScratchDir("bad");
  // A copy of the set whose robot poses are then broken in several ways.
  const fs::path set = dir / "SET";
  fs::copy(RenderedSet(), set, fs::copy_options::recursive);
  const std::vector<io::RobotPose> poses = io::ReadRobotPoses(set / "robot_poses.csv");

  // No robot poses at all.
  fs::remove(set / "robot_poses.csv");
  ToolRun run = RunTool(HandEyeArgs(set, dir / "OUT1"), dir / "run1.log");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("robot_poses.csv"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT1"));

  // Two poses only.
  io::WriteRobotPoses(set / "robot_poses.csv", {poses[0], poses[1]});
  run = RunTool(HandEyeArgs(set, dir / "OUT2"), dir / "run2.log");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("at least 3 are needed"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("Nothing was written"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT2"));

  // Stems that match no image.
  std::vector<io::RobotPose> renamed = poses;
  for (io::RobotPose& pose : renamed) pose.stem = "pose_" + pose.stem;
  io::WriteRobotPoses(set / "robot_poses.csv", renamed);
  run = RunTool(HandEyeArgs(set, dir / "OUT3"), dir / "run3.log");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("no image stem matches a robot pose"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT3"));

  // A malformed row.
  {
    std::ofstream bad(set / "robot_poses.csv");
    bad << "#stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z\nview_0000,0.1,0.2\n";
  }
  run = RunTool(HandEyeArgs(set, dir / "OUT4"), dir / "run4.log");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("robot_poses.csv:2"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT4"));

  // A camchain of the thermal camera alone (calibrate writes it as cam0, spectrum: thermal).
  {
    io::Camchain thermal = io::ReadCamchain(RenderedSet() / "truth" / "camchain.yaml");
    thermal.rig.cameras.erase(thermal.rig.cameras.begin());
    thermal.rig.names = {"cam0"};
    thermal.rig.T_Ci_C0 = {SE3d::Identity()};
    thermal.extras.assign(1, {});
    thermal.extras[0].spectrum = "thermal";
    io::WriteCamchain(dir / "thermal_camchain.yaml", thermal);
    io::WriteRobotPoses(set / "robot_poses.csv", poses);
    run = RunTool("handeye --set='" + set.string() + "' --camchain='" +
                      (dir / "thermal_camchain.yaml").string() + "' --out='" +
                      (dir / "OUT7").string() + "'",
                  dir / "run7.log");
    EXPECT_EQ(run.exit_code, 2) << run.output;
    EXPECT_NE(run.output.find("cam0 is a thermal camera calibrated alone"), std::string::npos)
        << run.output;
    EXPECT_FALSE(fs::exists(dir / "OUT7"));
  }

  // Translations in millimetres: refused, with the mistake named.
  std::vector<io::RobotPose> in_mm = poses;
  for (io::RobotPose& pose : in_mm)
    pose.T_B_E = SE3d(pose.T_B_E.rotation(), Eigen::Vector3d(pose.T_B_E.translation() * 1e3));
  io::WriteRobotPoses(set / "robot_poses.csv", in_mm);
  run = RunTool(HandEyeArgs(set, dir / "OUT5"), dir / "run5.log");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("translations in millimetres"), std::string::npos) << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT5"));
  // ... unless asked to write it anyway.
  run = RunTool(HandEyeArgs(set, dir / "OUT6") + " --handeye_max_rms_px=0", dir / "run6.log");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(fs::exists(dir / "OUT6" / "handeye.yaml"));
}

TEST(HandEyeCommand, AnOutFolderThatCannotBeMadeFailsBeforeTheDetection) {
  const fs::path dir = testing::ScratchDir("unwritable_out");
  const fs::path out = "/proc/dualspec_handeye_test_out";  // no folder can be made in /proc
  const ToolRun run = RunTool(HandEyeArgs(RenderedSet(), out), dir / "run.log");
  EXPECT_NE(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find(out.string()), std::string::npos) << run.output;
  EXPECT_EQ(run.output.find("boards found"), std::string::npos) << "detection ran:\n" << run.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(HandEyeCommand, CamchainCovarianceWidensTheSigmas) {
  // A camchain with calibrate's intrinsics_covariance on cam0 (visible f and c 1 px): the sigmas
  // of T_E_C0 include it and handeye.yaml says so; a malformed covariance is refused.
  const fs::path dir = testing::ScratchDir("cov");
  io::Camchain chain = io::ReadCamchain(RenderedSet() / "truth" / "camchain.yaml");
  const Eigen::Index n = chain.rig.cameras[0].params.size();
  std::vector<double> covariance(n * n, 0.0);
  for (Eigen::Index i = 0; i < n; ++i) covariance[i * n + i] = i < 4 ? 1.0 : 1e-6;
  chain.extras.resize(chain.rig.cameras.size());
  chain.extras[0].lists["intrinsics_covariance"] = covariance;
  io::WriteCamchain(dir / "camchain.yaml", chain);
  const auto args = [&](const fs::path& camchain, const fs::path& out) {
    return "handeye --set='" + RenderedSet().string() + "' --camchain='" + camchain.string() +
           "' --out='" + out.string() + "'";
  };
  ToolRun run = RunTool(args(dir / "camchain.yaml", dir / "OUT"), dir / "run.log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("sigmas include the camchain's uncertainty of: cam0 intrinsics"),
            std::string::npos)
      << run.output;
  const io::HandEyeCalibration with = io::ReadHandEye(dir / "OUT" / "handeye.yaml");
  EXPECT_EQ(with.sigma_includes, std::vector<std::string>{"cam0 intrinsics"});
  run = RunTool(args(RenderedSet() / "truth" / "camchain.yaml", dir / "OUT_exact"),
                dir / "exact.log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const io::HandEyeCalibration exact = io::ReadHandEye(dir / "OUT_exact" / "handeye.yaml");
  EXPECT_TRUE(exact.sigma_includes.empty());
  EXPECT_GT(with.camera0.sigma_translation_mm.norm(),
            1.5 * exact.camera0.sigma_translation_mm.norm());
  EXPECT_GT(with.camera0.sigma_rotation_deg.norm(), 1.5 * exact.camera0.sigma_rotation_deg.norm());
  // The same estimate: considering the uncertainty changes the sigmas only.
  EXPECT_LT(PoseDistance(with.camera0.T, exact.camera0.T).second, 1e-9);

  chain.extras[0].lists["intrinsics_covariance"].pop_back();
  io::WriteCamchain(dir / "bad_camchain.yaml", chain);
  run = RunTool(args(dir / "bad_camchain.yaml", dir / "OUT_bad"), dir / "bad.log");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("cam0.intrinsics_covariance: expected " + std::to_string(n * n)),
            std::string::npos)
      << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT_bad"));
}

TEST(HandEyeCommand, WrongCommandLine) {
  const fs::path dir = testing::ScratchDir("usage");
  ToolRun run =
      RunTool(HandEyeArgs(RenderedSet(), dir / "OUT") + " --setup=eye_on_hand", dir / "run.log");
  EXPECT_EQ(run.exit_code, 64) << run.output;
  run = RunTool("handeye --out='" + (dir / "OUT").string() + "'", dir / "run.log");
  EXPECT_EQ(run.exit_code, 64) << run.output;
  EXPECT_FALSE(fs::exists(dir / "OUT"));
}

}  // namespace
}  // namespace dualspec
