// `dualspec simulate-calib` end to end: the built tool writes a calibration set with truth that
// the validating readers accept, prints what it holds, is deterministic per seed, and refuses
// bad flags with a non-zero exit and no output folder.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "estimation/io/board.h"
#include "estimation/io/camchain.h"
#include "estimation/io/csv.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::ReadText;
using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

TEST(SimulateCalibCommandTest, WritesASetWithTruth) {
  const fs::path dir = testing::ScratchDir("set");
  const fs::path out = dir / "SET";
  const ToolRun run = RunTool(
      "simulate-calib --sim_pairs=5 --sim_thermal=80x60 --sim_inverted "
      "--sim_thermal_raw --seed=3 --out='" +
          out.string() + "'",
      dir / "run.log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (int i = 0; i < 5; ++i) {
    const std::string stem = "view_000" + std::to_string(i);
    EXPECT_TRUE(fs::is_regular_file(out / "visible" / (stem + ".png"))) << stem;
    EXPECT_TRUE(fs::is_regular_file(out / "thermal" / (stem + ".png"))) << stem;
  }
  const CheckerboardSpec board = io::ReadBoard(out / "board.yaml");
  EXPECT_EQ(board.NumCorners(), 54);
  const io::Camchain camchain = io::ReadCamchain(out / "truth" / "camchain.yaml");
  ASSERT_EQ(camchain.rig.cameras.size(), 2u);
  EXPECT_EQ(camchain.rig.cameras[1].width, 80);
  int rows = 0;
  io::CsvReader corners(out / "truth" / "corners.csv",
                        {"stem", "camera", "col", "row", "u", "v", "in_image"}, "");
  while (corners.Next()) ++rows;
  EXPECT_EQ(rows, 5 * 2 * 54);
  io::CsvReader poses(out / "truth" / "poses.csv",
                      {"stem", "p_x", "p_y", "p_z", "q_w", "q_x", "q_y", "q_z"}, "");
  rows = 0;
  while (poses.Next()) ++rows;
  EXPECT_EQ(rows, 5);
  EXPECT_NE(run.output.find("5 views of a 9x6 board"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("thermal (cam1) 80x60: board fully in view in 5 of 5"),
            std::string::npos)
      << run.output;

  // Same seed, same images.
  const fs::path again = dir / "AGAIN";
  ASSERT_EQ(RunTool("simulate-calib --sim_pairs=5 --sim_thermal=80x60 --sim_inverted "
                    "--sim_thermal_raw --seed=3 --out='" +
                        again.string() + "'",
                    dir / "again.log")
                .exit_code,
            0);
  EXPECT_EQ(ReadText(out / "thermal" / "view_0002.png"),
            ReadText(again / "thermal" / "view_0002.png"));
  EXPECT_EQ(ReadText(out / "truth" / "corners.csv"), ReadText(again / "truth" / "corners.csv"));

  // A re-run with fewer pairs replaces the set: no image of the larger one stays beside it.
  ASSERT_EQ(RunTool("simulate-calib --sim_pairs=3 --sim_thermal=80x60 --seed=4 --out='" +
                        out.string() + "'",
                    dir / "smaller.log")
                .exit_code,
            0);
  EXPECT_TRUE(fs::exists(out / "visible" / "view_0002.png"));
  EXPECT_FALSE(fs::exists(out / "visible" / "view_0004.png"));
  EXPECT_FALSE(fs::exists(out / "thermal" / "view_0003.png"));

  // Over an earlier simulate-handeye set: its robot poses and hand-eye truth go too (a handeye
  // run on the new set would pair them with unrelated images).
  { std::ofstream(out / "robot_poses.csv") << "#stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z\n"; }
  { std::ofstream(out / "truth" / "handeye.yaml") << "setup: eye_in_hand\n"; }
  { std::ofstream(out / "truth" / "robot_poses.csv") << "#stem\n"; }
  ASSERT_EQ(RunTool("simulate-calib --sim_pairs=3 --sim_thermal=80x60 --seed=4 --out='" +
                        out.string() + "'",
                    dir / "over_handeye.log")
                .exit_code,
            0);
  EXPECT_FALSE(fs::exists(out / "robot_poses.csv"));
  EXPECT_FALSE(fs::exists(out / "truth" / "handeye.yaml"));
  EXPECT_FALSE(fs::exists(out / "truth" / "robot_poses.csv"));
  EXPECT_TRUE(fs::exists(out / "truth" / "camchain.yaml"));
}

TEST(SimulateCalibCommandTest, RefusesAFolderThatIsNotASimulatedSet) {
  // The user's own images must not be replaced: a non-empty OUT without truth/ is refused.
  const fs::path dir = testing::ScratchDir("own");
  { std::ofstream(dir / "visible_IMG_0001.png") << "someone's image"; }
  const ToolRun run = RunTool("simulate-calib --sim_pairs=2 --out='" + dir.string() + "'",
                              dir.parent_path() / "own.log");
  EXPECT_EQ(run.exit_code, 64) << run.output;
  EXPECT_NE(run.output.find("not a set written by a simulator"), std::string::npos) << run.output;
  EXPECT_EQ(ReadText(dir / "visible_IMG_0001.png"), "someone's image");
  EXPECT_FALSE(fs::exists(dir / "visible"));
}

TEST(SimulateCalibCommandTest, BadFlagsWriteNothing) {
  const fs::path dir = testing::ScratchDir("bad");
  const fs::path out = dir / "SET";
  const auto run = [&](const std::string& flags) {
    return RunTool("simulate-calib " + flags + " --out='" + out.string() + "'", dir / "run.log");
  };
  EXPECT_EQ(run("--sim_pairs=0").exit_code, 64);
  EXPECT_EQ(run("--sim_thermal=12x3").exit_code, 64);
  EXPECT_EQ(run("--sim_thermal_bits=12").exit_code, 64);
  EXPECT_EQ(run("--sim_max_distance=0.5 --sim_min_distance=0.6").exit_code, 64);
  // Values outside what the flags can mean (NaN had been taken as 0, a negative contrast ran).
  for (const char* flags :
       {"--sim_min_distance=nan", "--sim_max_distance=0.01", "--sim_thermal_contrast=-1",
        "--sim_visible_noise=1e308", "--sim_column_noise=inf"}) {
    const ToolRun bad = run(flags);
    EXPECT_EQ(bad.exit_code, 64) << flags << "\n" << bad.output;
    EXPECT_NE(
        bad.output.find(std::string(flags).substr(0, std::string(flags).find('=')) + " must be"),
        std::string::npos)
        << bad.output;
  }
  const ToolRun missing = run("--sim_board=/nonexistent/board.yaml");
  EXPECT_EQ(missing.exit_code, 2) << missing.output;
  EXPECT_EQ(RunTool("simulate-calib --sim_pairs=2", dir / "no_out.log").exit_code, 64);
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
}  // namespace dualspec
