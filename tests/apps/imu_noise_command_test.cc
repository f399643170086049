// `dualspec imu-noise` end to end on a static log from `dualspec simulate --scenario static`: the
// Kalibr figures come back, the table and plot are written (or the plot is said to be skipped),
// and unusable input exits non-zero without an output folder.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

bool MatplotlibPresent() {
  return std::system("/usr/bin/python3 -c 'import matplotlib' > /dev/null 2>&1") == 0 ||
         std::system("python3 -c 'import matplotlib' > /dev/null 2>&1") == 0;
}

// A static dataset of `seconds` (the simulator's static scenario).
fs::path SimulateStatic(const fs::path& dir, double seconds) {
  const fs::path ds = dir / "static";
  const ToolRun run =
      RunTool("simulate --scenario=static --seed=5 --duration=" + std::to_string(seconds) +
                  " --out='" + ds.string() + "'",
              dir / "simulate.log");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  return ds;
}

TEST(ImuNoiseCommandTest, RecoversTheSimulatedFigures) {
  const fs::path dir = testing::ScratchDir("static");
  const fs::path ds = SimulateStatic(dir, 600.0);
  const fs::path out = dir / "noise";
  const ToolRun run = RunTool(
      "imu-noise --imu='" + (ds / "imu0" / "data.csv").string() + "' --out='" + out.string() + "'",
      dir / "imu_noise.log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const YAML::Node yaml = YAML::LoadFile((out / "imu_noise.yaml").string());
  // Kalibr's imu.yaml keys.
  for (const char* key :
       {"rostopic", "update_rate", "gyroscope_noise_density", "gyroscope_random_walk",
        "accelerometer_noise_density", "accelerometer_random_walk"})
    EXPECT_TRUE(yaml[key].IsDefined()) << key;
  EXPECT_DOUBLE_EQ(yaml["update_rate"].as<double>(), 200.0);
  // 10 minutes: N within a few percent (delta(1 s) = 2.9% per axis, /sqrt(3) for the mean);
  // K only roughly (delta(45 s) = 20% per axis).
  EXPECT_NEAR(yaml["gyroscope_noise_density"].as<double>() / 1.7e-4, 1.0, 0.05);
  EXPECT_NEAR(yaml["accelerometer_noise_density"].as<double>() / 2.0e-3, 1.0, 0.05);
  EXPECT_NEAR(yaml["gyroscope_random_walk"].as<double>() / 2.0e-5, 1.0, 0.5);
  EXPECT_NEAR(yaml["accelerometer_random_walk"].as<double>() / 3.0e-4, 1.0, 0.5);
  EXPECT_EQ(yaml["per_axis"]["gyroscope_noise_density"].size(), 3u);
  EXPECT_GT(yaml["gyroscope_bias_instability"].as<double>(), 0.0);
  // allan.csv: a header and log-spaced rows of 11 fields.
  std::ifstream csv(out / "allan.csv");
  std::string line;
  ASSERT_TRUE(std::getline(csv, line));
  EXPECT_EQ(line.rfind("#tau [s],clusters,", 0), 0u) << line;
  int rows = 0;
  while (std::getline(csv, line)) {
    EXPECT_EQ(std::count(line.begin(), line.end(), ','), 10) << line;
    ++rows;
  }
  EXPECT_GT(rows, 40);
  // The plot, or the note that it was skipped; never a partial file.
  if (MatplotlibPresent()) {
    EXPECT_TRUE(fs::is_regular_file(out / "allan.png")) << run.output;
    EXPECT_GT(fs::file_size(out / "allan.png"), 10000u);
  } else {
    EXPECT_TRUE(Contains(run.output, "plot skipped")) << run.output;
  }
  EXPECT_FALSE(fs::exists(out / "allan.partial.png"));
  EXPECT_TRUE(Contains(run.output, "gyroscope_noise_density")) << run.output;
  // A dataset folder works as --imu too.
  const ToolRun by_folder =
      RunTool("imu-noise --imu='" + ds.string() + "' --out='" + (dir / "noise2").string() + "'",
              dir / "imu_noise2.log");
  EXPECT_EQ(by_folder.exit_code, 0) << by_folder.output;
  // And its imu0/ folder (it had looked for imu0/imu0/data.csv), with the same figures.
  const ToolRun by_stream = RunTool(
      "imu-noise --imu='" + (ds / "imu0").string() + "' --out='" + (dir / "noise3").string() + "'",
      dir / "imu_noise3.log");
  EXPECT_EQ(by_stream.exit_code, 0) << by_stream.output;
  EXPECT_EQ(testing::ReadText(dir / "noise3" / "imu_noise.yaml"),
            testing::ReadText(dir / "noise2" / "imu_noise.yaml"));
}

TEST(ImuNoiseCommandTest, MissingMatplotlibSkipsThePlotOnly) {
  const fs::path dir = testing::ScratchDir("no_matplotlib");
  const fs::path ds = SimulateStatic(dir, 90.0);
  // A stand-in script that behaves like plot_allan.py without matplotlib.
  const fs::path script = dir / "fake_plot.py";
  { std::ofstream(script) << "import sys\nsys.exit(3)\n"; }
  const fs::path out = dir / "noise";
  // An earlier run's plot of another log must not stay beside these numbers.
  fs::create_directories(out);
  { std::ofstream(out / "allan.png") << "an earlier run's plot"; }
  const ToolRun run = RunTool("imu-noise --imu='" + ds.string() + "' --plot_script='" +
                                  script.string() + "' --out='" + out.string() + "'",
                              dir / "log");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "plot skipped: matplotlib is not installed")) << run.output;
  EXPECT_TRUE(Contains(run.output, "an earlier run's allan.png was removed")) << run.output;
  EXPECT_TRUE(fs::is_regular_file(out / "imu_noise.yaml"));
  EXPECT_TRUE(fs::is_regular_file(out / "allan.csv"));
  EXPECT_FALSE(fs::exists(out / "allan.png"));
  EXPECT_FALSE(fs::exists(out / "allan.partial.png"));
  // 90 s cannot show the random walk: said so.
  EXPECT_TRUE(Contains(run.output, "warning")) << run.output;
}

TEST(ImuNoiseCommandTest, AFailedWriteLeavesTheEarlierResultWhole) {
  // All or nothing: when one file cannot be put in place (here a folder where imu_noise.yaml
  // goes), the earlier run's allan.csv and plot stay as they were, not this run's table beside
  // that run's figures.
  const fs::path dir = testing::ScratchDir("all_or_nothing");
  const fs::path ds = SimulateStatic(dir, 90.0);
  const fs::path out = dir / "noise";
  fs::create_directories(out / "imu_noise.yaml");
  { std::ofstream(out / "allan.csv") << "an earlier run's table\n"; }
  { std::ofstream(out / "allan.png") << "an earlier run's plot"; }
  const ToolRun run =
      RunTool("imu-noise --imu='" + ds.string() + "' --out='" + out.string() + "'", dir / "log");
  EXPECT_NE(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "imu_noise.yaml")) << run.output;
  EXPECT_EQ(testing::ReadText(out / "allan.csv"), "an earlier run's table\n");
  EXPECT_EQ(testing::ReadText(out / "allan.png"), "an earlier run's plot");
  EXPECT_TRUE(fs::is_directory(out / "imu_noise.yaml"));
  for (const auto& entry : fs::directory_iterator(out))
    EXPECT_EQ(entry.path().filename().string().rfind(".dualspec-staging", 0), std::string::npos)
        << entry.path();
}

TEST(ImuNoiseCommandTest, BadInputExitsNonZeroAndWritesNothing) {
  const fs::path dir = testing::ScratchDir("bad");
  const fs::path short_ds = SimulateStatic(dir, 30.0);
  // A moving log: the simulated 110 s rendezvous flight.
  const fs::path flight = dir / "flight";
  ASSERT_EQ(RunTool("simulate --scenario=nominal --seed=1 --out='" + flight.string() + "'",
                    dir / "simulate_flight.log")
                .exit_code,
            0);
  const fs::path broken = dir / "broken.csv";
  {
    std::ofstream(broken) << "#timestamp [ns],w_RS_S_x,w_RS_S_y,w_RS_S_z [rad s^-1],a_RS_S_x,"
                             "a_RS_S_y,a_RS_S_z [m s^-2]\n"
                             "1000,0,0,0,0,0,9.81\n"
                             "2000,0,0,zero,0,0,9.81\n";
  }
  const std::string out = "--out='" + (dir / "out").string() + "'";
  const struct {
    std::string args;
    int exit_code;
    std::string message;
  } cases[] = {
      {"imu-noise --imu='" + short_ds.string() + "' " + out, 2, "at least 60 s"},
      {"imu-noise --imu='" + flight.string() + "' " + out, 2,
       "the IMU moved (or vibrated) during the log"},
      {"imu-noise --imu='" + flight.string() + "' " + out, 2, "record a static log"},
      {"imu-noise --imu='" + (dir / "none.csv").string() + "' " + out, 2, "none.csv"},
      {"imu-noise --imu='" + broken.string() + "' " + out, 2, "broken.csv:3"},
      {"imu-noise " + out, 64, "--imu is required"},
      {"imu-noise --imu='" + broken.string() + "'", 64, "--out is required"},
      {"imu-noise --imu='" + short_ds.string() + "' --plot_script=/no/such.py " + out, 64,
       "--plot_script"},
  };
  int k = 0;
  for (const auto& c : cases) {
    const ToolRun run = RunTool(c.args, dir / ("log" + std::to_string(k++)));
    EXPECT_EQ(run.exit_code, c.exit_code) << c.args << "\n" << run.output;
    EXPECT_TRUE(Contains(run.output, c.message)) << c.args << "\n" << run.output;
    EXPECT_FALSE(fs::exists(dir / "out")) << c.args;
  }
}

}  // namespace
}  // namespace dualspec
