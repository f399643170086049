// `dualspec calibrate` end to end: the built tool on image sets made here from the real stereo
// samples (../shared/data/opencv_stereo_9x6) and, when `dualspec simulate-calib` exists, on a
// rendered visible + thermal set; bad input refused with a clear message, a non-zero exit and no
// output.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "estimation/io/camchain.h"
#include "estimation/models/geometry/angles.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

bool HasMatplotlib() {
  return std::system("/usr/bin/python3 -c 'import matplotlib' > /dev/null 2>&1") == 0;
}

void WriteText(const fs::path& file, const std::string& text) {
  fs::create_directories(file.parent_path());
  std::ofstream(file) << text;
}

void WriteBoard(const fs::path& set, int cols, int rows, double square) {
  std::ostringstream yaml;
  yaml << "type: checkerboard\ncols: " << cols << "\nrows: " << rows << "\nsquare_size: " << square
       << "\n";
  WriteText(set / "board.yaml", yaml.str());
}

/// A grey PGM without any board in it.
void WriteBlankPgm(const fs::path& file, int width, int height) {
  fs::create_directories(file.parent_path());
  std::ofstream out(file, std::ios::binary);
  out << "P5\n" << width << " " << height << "\n255\n";
  // A mild deterministic texture, no edges a detector could take for a board.
  const size_t pixels = static_cast<size_t>(width) * static_cast<size_t>(height);
  for (size_t i = 0; i < pixels; ++i) out.put(static_cast<char>(100 + (i * 7919u) % 50u));
}

/// SET/visible/<stem>.jpg = left<stem>.jpg, SET/thermal/<stem>.jpg = right<stem>.jpg.
fs::path StereoSet(const fs::path& data, const fs::path& set, const std::vector<std::string>& stems,
                   bool with_board = true) {
  fs::create_directories(set / "visible");
  fs::create_directories(set / "thermal");
  for (const std::string& stem : stems) {
    fs::copy_file(data / "images" / ("left" + stem + ".jpg"), set / "visible" / (stem + ".jpg"));
    fs::copy_file(data / "images" / ("right" + stem + ".jpg"), set / "thermal" / (stem + ".jpg"));
  }
  if (with_board) WriteBoard(set, 9, 6, 0.025);
  return set;
}

const std::vector<std::string> kAllStems = {"01", "02", "03", "04", "05", "06", "07",
                                            "08", "09", "11", "12", "13", "14"};

void ExpectNoOutput(const fs::path& out) {
  EXPECT_FALSE(fs::exists(out)) << "output written despite the error";
}

TEST(CalibrateCommandTest, CalibratesTheStereoSamplesAsAPair) {
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const fs::path scratch = testing::ScratchDir("pair");
  const fs::path set = StereoSet(shared_data_dir, scratch / "set", kAllStems);
  const fs::path out = scratch / "out";
  const bool report = HasMatplotlib();
  const ToolRun run = RunTool("calibrate --images=" + set.string() + " --out=" + out.string() +
                                  " --format=opencv --thermal_polarity=normal --threads=2" +
                                  (report ? "" : " --report=false"),
                              scratch / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("visible: 13 images, 13 boards found"), std::string::npos)
      << run.output;
  EXPECT_NE(run.output.find("T_C1_C0"), std::string::npos);
  for (const char* file : {"camchain.yaml", "camchain_opencv.yml", "corners.vnl", "residuals.csv"})
    EXPECT_TRUE(fs::is_regular_file(out / file)) << file;
  if (report) {
    EXPECT_TRUE(fs::is_regular_file(out / "report.html"));
  }
  const io::Camchain chain = io::ReadCamchain(out / "camchain.yaml");
  ASSERT_EQ(chain.rig.cameras.size(), 2u);
  // OpenCV's samples: fx about 534 px, a baseline of 8.3 cm.
  EXPECT_NEAR(chain.rig.cameras[0].params[0], 534.0, 5.0);
  EXPECT_NEAR(chain.rig.T_Ci_C0[1].translation().norm(), 0.083, 0.002);
  EXPECT_LT(chain.extras[1].scalars.at("reprojection_rms_px"), 0.3);
  EXPECT_EQ(chain.extras[1].lists.at("T_cn_cnm1_translation_sigma_mm").size(), 3u);

  // A re-run without --format=opencv and the report leaves no camchain_opencv.yml or
  // report.html of this run's predecessor beside its camchain (a user's own report.html stays).
  const fs::path own_report = scratch / "own" / "report.html";
  fs::create_directories(own_report.parent_path());
  std::ofstream(own_report) << "<html><title>my notes</title></html>\n";
  for (const fs::path& folder : {out, own_report.parent_path()}) {
    const ToolRun rerun = RunTool("calibrate --images=" + set.string() +
                                      " --out=" + folder.string() + " --report=false --threads=2",
                                  scratch / "rerun.txt");
    ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  }
  EXPECT_FALSE(fs::exists(out / "camchain_opencv.yml"));
  EXPECT_FALSE(fs::exists(out / "report.html"));
  EXPECT_TRUE(fs::exists(own_report));
}

TEST(CalibrateCommandTest, OneFolderCalibratesThatCameraAlone) {
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const fs::path scratch = testing::ScratchDir("single");
  const fs::path set = StereoSet(shared_data_dir, scratch / "set", kAllStems);
  fs::remove_all(set / "thermal");
  const fs::path out = scratch / "out";
  const ToolRun run = RunTool("calibrate --images=" + set.string() + " --out=" + out.string() +
                                  " --report=false --threads=2",
                              scratch / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const io::Camchain chain = io::ReadCamchain(out / "camchain.yaml");
  EXPECT_EQ(chain.rig.cameras.size(), 1u);
}

TEST(CalibrateCommandTest, UnpairedStemsAreAWarning) {
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const fs::path scratch = testing::ScratchDir("unpaired");
  const fs::path set = StereoSet(shared_data_dir, scratch / "set", kAllStems);
  fs::remove(set / "thermal" / "05.jpg");
  const fs::path out = scratch / "out";
  const ToolRun run = RunTool("calibrate --images=" + set.string() + " --out=" + out.string() +
                                  " --report=false --threads=2",
                              scratch / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("only in visible/"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("05"), std::string::npos);
}

TEST(CalibrateCommandTest, AReportThatCannotBeDrawnFailsBeforeAnyWork) {
  // No interpreter, or no script: said at once (not after detection and the solve), exit 1,
  // nothing written; the message says how to skip the report.
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const fs::path scratch = testing::ScratchDir("no_report_tools");
  const fs::path set = StereoSet(shared_data_dir, scratch / "set", kAllStems);
  const fs::path out = scratch / "out";
  for (const auto& [flag, message] :
       {std::make_pair(std::string("--python=/nonexistent/python3"),
                       std::string("/nonexistent/python3 cannot be run")),
        std::make_pair("--report_script=" + (scratch / "missing.py").string(),
                       std::string("the report script was not found"))}) {
    const ToolRun run =
        RunTool("calibrate --images=" + set.string() + " --out=" + out.string() + " " + flag,
                scratch / "log");
    EXPECT_EQ(run.exit_code, 1) << run.output;
    EXPECT_NE(run.output.find(message), std::string::npos) << run.output;
    EXPECT_NE(run.output.find("--report=false"), std::string::npos) << run.output;
    EXPECT_EQ(run.output.find("detecting"), std::string::npos) << "detection ran:\n" << run.output;
    EXPECT_FALSE(fs::exists(out));
  }
}

TEST(CalibrateCommandTest, AnOutFolderThatCannotBeMadeFailsBeforeAnyWork) {
  // Found before the detection (minutes on a large set), with the folder named; nothing made.
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const fs::path scratch = testing::ScratchDir("unwritable_out");
  const fs::path set = StereoSet(shared_data_dir, scratch / "set", kAllStems);
  const fs::path out = "/proc/dualspec_calibrate_test_out";  // no folder can be made in /proc
  const ToolRun run =
      RunTool("calibrate --images=" + set.string() + " --out=" + out.string() + " --report=false",
              scratch / "log");
  EXPECT_NE(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find(out.string()), std::string::npos) << run.output;
  EXPECT_EQ(run.output.find("detecting"), std::string::npos) << "detection ran:\n" << run.output;
  EXPECT_FALSE(fs::exists(out));
}

TEST(CalibrateCommandTest, BadInputFailsWithoutOutput) {
  DUALSPEC_REQUIRE_SHARED_DATA("opencv_stereo_9x6");
  const fs::path scratch = testing::ScratchDir("bad");
  const std::vector<std::string> few = {"02", "03", "04", "05"};
  struct Case {
    std::string name;
    std::function<fs::path(const fs::path&)> make;  // builds SET under the folder, returns it
    int exit_code;
    std::string message;
  };
  const std::vector<Case> cases = {
      {"missing_folder", [](const fs::path& dir) { return dir / "does_not_exist"; }, 2,
       "not found"},
      {"unreadable_image",
       [&](const fs::path& dir) {
         const fs::path set = StereoSet(shared_data_dir, dir / "set", few);
         WriteText(set / "visible" / "07.png", "this is not a PNG");
         WriteText(set / "thermal" / "07.png", "this is not a PNG");
         return set;
       },
       2, "unreadable image"},
      {"wrong_board_size",
       [&](const fs::path& dir) {
         const fs::path set = StereoSet(shared_data_dir, dir / "set", few);
         WriteBoard(set, 7, 5, 0.025);
         return set;
       },
       2, "grid of inner corners: try cols: 9, rows: 6"},
      {"squares_counted",
       [&](const fs::path& dir) {
         const fs::path set = StereoSet(shared_data_dir, dir / "set", few);
         WriteBoard(set, 10, 7, 0.025);
         return set;
       },
       2, "grid of inner corners: try cols: 9, rows: 6"},
      {"no_detections",
       [](const fs::path& dir) {
         const fs::path set = dir / "set";
         for (int i = 0; i < 4; ++i) {
           WriteBlankPgm(set / "visible" / ("0" + std::to_string(i) + ".pgm"), 640, 480);
           WriteBlankPgm(set / "thermal" / ("0" + std::to_string(i) + ".pgm"), 160, 120);
         }
         WriteBoard(set, 9, 6, 0.025);
         return set;
       },
       2, "No board was detected"},
      {"too_few_pairs",
       [&](const fs::path& dir) {
         // Enough views of each camera, but only two instants seen by both.
         const fs::path set = StereoSet(shared_data_dir, dir / "set", {"02", "03", "04", "05"});
         fs::remove(set / "thermal" / "02.jpg");
         fs::remove(set / "thermal" / "03.jpg");
         fs::remove(set / "visible" / "04.jpg");
         fs::remove(set / "visible" / "05.jpg");
         for (const std::string stem : {"06", "07", "08", "09"}) {
           fs::copy_file(shared_data_dir / "images" / ("left" + stem + ".jpg"),
                         set / "visible" / (stem + ".jpg"));
         }
         fs::copy_file(shared_data_dir / "images" / "right11.jpg", set / "thermal" / "11.jpg");
         fs::copy_file(shared_data_dir / "images" / "right12.jpg", set / "thermal" / "12.jpg");
         fs::copy_file(shared_data_dir / "images" / "right06.jpg", set / "thermal" / "06.jpg");
         fs::copy_file(shared_data_dir / "images" / "right07.jpg", set / "thermal" / "07.jpg");
         return set;
       },
       2, "image pairs"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path dir = scratch / c.name;
    fs::create_directories(dir);
    const fs::path set = c.make(dir);
    const fs::path out = dir / "out";
    const ToolRun run = RunTool("calibrate --images=" + set.string() + " --out=" + out.string() +
                                    " --threads=2 --min_coverage=0",
                                dir / "log.txt");
    EXPECT_EQ(run.exit_code, c.exit_code) << run.output;
    EXPECT_NE(run.output.find(c.message), std::string::npos) << run.output;
    ExpectNoOutput(out);
  }
}

TEST(CalibrateCommandTest, WrongCommandLineIsAUsageError) {
  const fs::path scratch = testing::ScratchDir("usage");
  for (const std::string args :
       {"calibrate --out=x", "calibrate --images=x", "calibrate --images=x --out=y --model=fisheye",
        "calibrate --images=x --out=y --format=matlab",
        "calibrate --images=x --out=y --thermal_model=fisheye",
        "calibrate --images=x --out=y --threads=-3"}) {
    const ToolRun run = RunTool(args, scratch / "log.txt");
    EXPECT_EQ(run.exit_code, 64) << args << "\n" << run.output;
  }
}

/// The rendered set of `dualspec simulate-calib` (visible 640x480 + thermal 160x120) when the
/// command is there: calibrated, and the result close to SET/truth/camchain.yaml.
TEST(CalibrateCommandTest, RecoversTheSimulatedRig) {
  const fs::path scratch = testing::ScratchDir("simulated");
  const ToolRun help = RunTool("help", scratch / "help.txt");
  if (help.output.find("simulate-calib") == std::string::npos)
    GTEST_SKIP() << "dualspec simulate-calib not available yet";
  const fs::path set = scratch / "set";
  const ToolRun simulate =
      RunTool("simulate-calib --out=" + set.string() + " --seed=3", scratch / "simulate.txt");
  ASSERT_EQ(simulate.exit_code, 0) << simulate.output;
  ASSERT_TRUE(fs::is_regular_file(set / "truth" / "camchain.yaml")) << simulate.output;
  const fs::path out = scratch / "out";
  const ToolRun run = RunTool("calibrate --images=" + set.string() + " --out=" + out.string() +
                                  " --report=false --threads=2",
                              scratch / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const io::Camchain truth = io::ReadCamchain(set / "truth" / "camchain.yaml");
  const io::Camchain estimate = io::ReadCamchain(out / "camchain.yaml");
  ASSERT_EQ(estimate.rig.cameras.size(), truth.rig.cameras.size());
  for (size_t c = 0; c < truth.rig.cameras.size(); ++c) {
    // Focal length and principal point within 5 of the reported sigma (honest sigma) plus 0.5%
    // of the focal length for what a rendered set may bias.
    const auto& sigma = estimate.extras[c].lists.at("intrinsics_sigma");
    for (int i = 0; i < 4; ++i) {
      EXPECT_NEAR(estimate.rig.cameras[c].params[i], truth.rig.cameras[c].params[i],
                  5.0 * sigma[i] + 0.005 * truth.rig.cameras[c].params[0])
          << "camera " << c << " parameter " << i;
    }
  }
  if (truth.rig.cameras.size() == 2) {
    const auto [angle, distance] = PoseDistance(estimate.rig.T_Ci_C0[1], truth.rig.T_Ci_C0[1]);
    EXPECT_LT(angle * kRadToDeg, 0.2);
    EXPECT_LT(distance, 0.002);
  }
}

}  // namespace
}  // namespace dualspec
