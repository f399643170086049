// `dualspec simulate` end to end: the built tool writes each scenario's dataset in the ASL
// layout (read back through the validating reader), is deterministic per seed, and refuses bad
// flags with a non-zero exit and no output folder.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "estimation/io/asl_dataset.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::ReadText;
using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

TEST(SimulateCommandTest, EachScenarioWritesAReadableDataset) {
  const fs::path dir = testing::ScratchDir("scenarios");
  for (const std::string scenario : {"nominal", "washout", "dark", "power_cycling"}) {
    const fs::path out = dir / scenario;
    const ToolRun run =
        RunTool("simulate --scenario=" + scenario + " --seed=3 --out='" + out.string() + "'",
                dir / (scenario + ".log"));
    ASSERT_EQ(run.exit_code, 0) << run.output;
    for (const char* file :
         {"imu0/data.csv", "vo0/data.csv", "vo1/data.csv", "state_groundtruth_estimate0/data.csv",
          "sensors.yaml", "sim_truth/vo0.csv", "sim_truth/vo1.csv", "sim_truth/scenario.yaml"})
      EXPECT_TRUE(fs::is_regular_file(out / file)) << scenario << ": " << file;
    const io::AslDataset dataset = io::ReadAslDataset(out);
    EXPECT_EQ(dataset.imu.size(), 22001u) << scenario;
    ASSERT_TRUE(dataset.ground_truth.has_value());
    EXPECT_EQ(dataset.ground_truth->size(), 22001u);
    // The summary names duration, every stream, dropouts and outliers.
    EXPECT_TRUE(Contains(run.output, "scenario " + scenario)) << run.output;
    EXPECT_TRUE(Contains(run.output, "110.000 s")) << run.output;
    EXPECT_TRUE(Contains(run.output, "imu0: 22001 rows")) << run.output;
    EXPECT_TRUE(Contains(run.output, "dropped")) << run.output;
    EXPECT_TRUE(Contains(run.output, "outliers")) << run.output;
    if (scenario == "dark") {
      EXPECT_TRUE(dataset.vo[0].empty());
      EXPECT_TRUE(Contains(run.output, "vo0: empty")) << run.output;
    } else {
      EXPECT_FALSE(dataset.vo[0].empty()) << scenario;
    }
    EXPECT_FALSE(dataset.vo[1].empty()) << scenario;
  }
}

TEST(SimulateCommandTest, DeterministicPerSeed) {
  const fs::path dir = testing::ScratchDir("seeds");
  for (const char* name : {"a", "b", "c"}) {
    const std::string seed = std::string(name) == "c" ? "8" : "7";
    const ToolRun run = RunTool("simulate --scenario=power_cycling --seed=" + seed + " --out='" +
                                    (dir / name).string() + "'",
                                dir / (std::string(name) + ".log"));
    ASSERT_EQ(run.exit_code, 0) << run.output;
  }
  for (const char* file : {"imu0/data.csv", "vo0/data.csv", "vo1/data.csv", "sensors.yaml",
                           "state_groundtruth_estimate0/data.csv", "sim_truth/vo1.csv"}) {
    const std::string a = ReadText(dir / "a" / file);
    ASSERT_FALSE(a.empty()) << file;
    EXPECT_EQ(a, ReadText(dir / "b" / file)) << file;
  }
  EXPECT_NE(ReadText(dir / "a" / "imu0/data.csv"), ReadText(dir / "c" / "imu0/data.csv"));
  EXPECT_NE(ReadText(dir / "a" / "vo0/data.csv"), ReadText(dir / "c" / "vo0/data.csv"));
}

TEST(SimulateCommandTest, StaticWithDuration) {
  const fs::path dir = testing::ScratchDir("static");
  const ToolRun run = RunTool("simulate --scenario=static --duration=120 --gravity=0,0,0 --out='" +
                                  (dir / "ds").string() + "'",
                              dir / "log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const io::AslDataset dataset = io::ReadAslDataset(dir / "ds");
  EXPECT_EQ(dataset.imu.size(), 24001u);
  EXPECT_EQ(dataset.sensors.gravity_T, Eigen::Vector3d::Zero());
  // At rest in free fall the accelerometer reads its bias and noise only.
  EXPECT_LT(dataset.imu[1000].accel.norm(), 0.5);
  EXPECT_EQ(dataset.ground_truth->size(), 1201u);  // 10 Hz for static
}

TEST(SimulateCommandTest, AUsersOwnDatasetIsNeverOverwritten) {
  // A folder with files but no sim_truth/ (a flight log) is refused and left byte for byte; an
  // earlier simulated set is rewritten.
  const fs::path dir = testing::ScratchDir("own");
  const fs::path flight = dir / "flight";
  const std::string own_imu = "#timestamp [ns],w_RS_S_x\n1,2\n";
  fs::create_directories(flight / "imu0");
  { std::ofstream(flight / "imu0" / "data.csv") << own_imu; }
  const ToolRun refused = RunTool(
      "simulate --scenario=nominal --duration=5 --out='" + flight.string() + "'", dir / "log1");
  EXPECT_EQ(refused.exit_code, 64) << refused.output;
  EXPECT_TRUE(Contains(refused.output, "holds files but no sim_truth/ folder")) << refused.output;
  EXPECT_EQ(testing::ReadText(flight / "imu0" / "data.csv"), own_imu);
  EXPECT_EQ(
      std::distance(fs::recursive_directory_iterator(flight), fs::recursive_directory_iterator()),
      2);

  // What an interrupted simulate leaves (sim_truth/ comes first, a temporary file) is its own.
  const fs::path interrupted = dir / "interrupted";
  fs::create_directories(interrupted / "sim_truth");
  fs::create_directories(interrupted / "imu0");
  { std::ofstream(interrupted / "imu0" / ".data.csv.tmp.123.0") << "partial"; }
  const ToolRun rerun =
      RunTool("simulate --scenario=nominal --duration=5 --out='" + interrupted.string() + "'",
              dir / "log2");
  EXPECT_EQ(rerun.exit_code, 0) << rerun.output;
  // Nor does a staging folder a killed run of another command left.
  const fs::path staged = dir / "staged";
  fs::create_directories(staged / ".dualspec-staging-999999999-1");
  const ToolRun into_staged = RunTool(
      "simulate --scenario=nominal --duration=5 --out='" + staged.string() + "'", dir / "log3");
  EXPECT_EQ(into_staged.exit_code, 0) << into_staged.output;

  const fs::path simulated = dir / "simulated";
  for (const char* seed : {"1", "2"}) {
    const ToolRun run =
        RunTool("simulate --scenario=nominal --duration=5 --seed=" + std::string(seed) +
                    " --out='" + simulated.string() + "'",
                dir / (std::string("log_") + seed));
    EXPECT_EQ(run.exit_code, 0) << run.output;
  }
}

TEST(SimulateCommandTest, BadFlagsExitNonZeroAndWriteNothing) {
  const fs::path dir = testing::ScratchDir("bad");
  { std::ofstream(dir / "mode.flags") << "--mode=ekf\n"; }
  { std::ofstream(dir / "afile") << "x\n"; }
  fs::create_directory_symlink(dir / "nowhere", dir / "dangling");
  const std::string out = "--out='" + (dir / "ds").string() + "'";
  const struct {
    std::string args;
    int exit_code;  // -1: any non-zero
    std::string message;
  } cases[] = {
      {"simulate --scenario=sunny " + out, 64, "unknown --scenario 'sunny'"},
      {"simulate --scenario=nominal --duration=-1 " + out, 64, "--duration"},
      {"simulate --scenario=nominal --duration=nan " + out, 64, "--duration"},
      {"simulate --scenario=nominal --duration=1e9 " + out, 64, "duration must be"},
      {"simulate --scenario=nominal --gravity=0,-9.81 " + out, 64, "--gravity"},
      {"simulate --scenario=nominal --gravity=0,0,x " + out, 64, "--gravity"},
      {"simulate --scenario=nominal", 64, "--out is required"},
      {"simulate --scenario=nominal " + out + " stray", 64, "unexpected argument"},
      {"simulate --scenario=nominal --seed=-3 " + out, 64, "--seed: '-3' is not a valid uint64"},
      {"simulate --scenario=nominal --duration=abc " + out, 64,
       "--duration: 'abc' is not a valid double"},
      {"simulate --scenario=nominal --static_init auto " + out, 64,
       "--static_init is not a flag of `simulate` (it is one of `"},
      {"simulate --scenario=nominal --nocompare_report " + out, 64,
       "--compare_report is not a flag of `simulate` (it is one of `compare`)"},
      {"simulate --no_such_flag=1 " + out, 64,
       "unknown flag '--no_such_flag'. See `dualspec simulate --help`"},
      {"simulate --scenario nominal --seed", 64, "--seed needs a value (uint64)"},
      {"simulate --scenario=nominal --gravity=0,0,-1e300 " + out, 64,
       "--gravity must be a gravity"},
      // Flags far outside what they can mean are refused before any work (they had failed
      // later, blaming the data or an output file).
      {"simulate --scenario=nominal --duration=1e-300 " + out, 64,
       "--duration must be 0 or 1 to 1e+09 s"},
      {"simulate-handeye --sim_he_robot_sigma_mm=1e308 " + out, 64,
       "--sim_he_robot_sigma_mm must be 0 to 1000 mm (got 1e+308)"},
      {"simulate-handeye --sim_he_robot_sigma_deg=inf " + out, 64,
       "--sim_he_robot_sigma_deg must be 0 to 10 deg (got inf)"},
      {"handeye --set=nowhere --camchain=none --handeye_robot_sigma_deg=1e-300 " + out, 64,
       "--handeye_robot_sigma_deg must be 1e-06 to 10 deg"},
      {"handeye --set=nowhere --camchain=none --handeye_min_pair_rotation_deg=inf " + out, 64,
       "--handeye_min_pair_rotation_deg must be 0 to 90 deg"},
      {"calibrate --images=nowhere --outlier_k=1e-300 " + out, 64,
       "--outlier_k must be 0 or 1 to 1000"},
      {"calibrate --images=nowhere --uncertainty_range_m=inf " + out, 64,
       "--uncertainty_range_m must be 0.001 to 10000 m"},
      // gflags takes the last of a repeated flag silently (`--mode ekf --mode batch` ran batch).
      {"estimate --dataset=nowhere --mode=ekf --mode=batch " + out, 64,
       "--mode is given twice; give it once"},
      {"compare --dataset=nowhere --nocompare_report --compare_report " + out, 64,
       "--compare_report is given twice"},
      // A flag file's value overridden on the command line stays allowed: the dataset is next.
      {"estimate --flagfile='" + (dir / "mode.flags").string() + "' --mode=batch --dataset='" +
           (dir / "nowhere").string() + "' " + out,
       2, "dataset directory not found"},
      // Before the flag file, the file's value would win: refused; the same file twice too.
      {"estimate --mode=batch --flagfile='" + (dir / "mode.flags").string() +
           "' --dataset=nowhere " + out,
       64, "--mode is given on the command line before a --flagfile that sets it again"},
      {"estimate --flagfile='" + (dir / "mode.flags").string() + "' --flagfile='" +
           (dir / "mode.flags").string() + "' --dataset=nowhere " + out,
       64, "--mode is given twice"},
      {"estimate --dataset=nowhere --fromenv " + out, 64, "--fromenv needs a value"},
      {"estimate --dataset=nowhere --variant=thesis --static_init=auto " + out, 64,
       "--static_init auto applies to the standard variant"},
      {"estimate --dataset=nowhere --gate_probability=1e-300 " + out, 64,
       "--gate_probability must be in [0.5, 1) (got 1e-300)"},
      {"estimate --dataset=nowhere --fromenv=init " + out, 64,
       "--fromenv names init, but the environment has no FLAGS_init"},
      {"estimate --dataset=nowhere --tryfromenv=sim_pairs " + out, 64,
       "--sim_pairs is not a flag of `estimate`"},
      // OUT that cannot be made is refused before any work (calibrate had detected first).
      {"calibrate --images=nowhere --out='" + (dir / "afile" / "x").string() + "'", 64,
       (dir / "afile").string() + " is a file"},
      {"simulate --scenario=nominal --out='" + (dir / "dangling").string() + "'", 64,
       "is a link that does not resolve"},
      {"simulate --scenario=nominal --out='" + (dir / "dangling" / "sub").string() + "'", 64,
       (dir / "dangling").string() + " is a link that does not resolve"},
      {"estimate --dataset=nowhere --out=" + std::string(300, 'A'), 64,
       "...' (300 characters) has a folder name longer than 255 characters"},
  };
  int k = 0;
  for (const auto& c : cases) {
    const ToolRun run = RunTool(c.args, dir / ("log" + std::to_string(k++)));
    if (c.exit_code >= 0)
      EXPECT_EQ(run.exit_code, c.exit_code) << c.args << "\n" << run.output;
    else
      EXPECT_NE(run.exit_code, 0) << c.args << "\n" << run.output;
    EXPECT_TRUE(Contains(run.output, c.message)) << c.args << "\n" << run.output;
    EXPECT_FALSE(fs::exists(dir / "ds")) << c.args;
  }
  // Flags from --flagfile are checked as those on the command line.
  { std::ofstream(dir / "unknown.flags") << "# a comment\n--scenario=nominal\n--no_such_flag=1\n"; }
  { std::ofstream(dir / "bad_value.flags") << "--duration=abc\n"; }
  for (const auto& [file, message] :
       {std::make_pair(std::string("unknown.flags"),
                       std::string("unknown flag '--no_such_flag' (in --flagfile ")),
        std::make_pair(std::string("bad_value.flags"),
                       std::string("--duration: 'abc' is not a valid double")),
        std::make_pair(std::string("missing.flags"), std::string("--flagfile: cannot read"))}) {
    const ToolRun run = RunTool("simulate --flagfile='" + (dir / file).string() + "' " + out,
                                dir / ("log_" + file));
    EXPECT_EQ(run.exit_code, 64) << file << "\n" << run.output;
    EXPECT_TRUE(Contains(run.output, message)) << file << "\n" << run.output;
    EXPECT_FALSE(fs::exists(dir / "ds")) << file;
  }
  // --undefok where the file is named reaches the flags inside it, as in gflags.
  // So does it for another command's flag (one flag file shared by several commands).
  {
    std::ofstream(dir / "good.flags")
        << "--scenario=nominal\n  --duration=20\n--other_tool=1\n--static_init=auto\n";
  }
  {
    const ToolRun run = RunTool("simulate --undefok=other_tool,static_init --flagfile='" +
                                    (dir / "good.flags").string() + "' " + out,
                                dir / "log_good");
    EXPECT_EQ(run.exit_code, 0) << run.output;
    EXPECT_TRUE(fs::exists(dir / "ds" / "imu0" / "data.csv"));
    fs::remove_all(dir / "ds");
  }
  // --out naming an existing file: refused, the file untouched.
  { std::ofstream(dir / "file") << "keep"; }
  const ToolRun run = RunTool("simulate --out='" + (dir / "file").string() + "'", dir / "log_file");
  EXPECT_EQ(run.exit_code, 64) << run.output;
  EXPECT_EQ(ReadText(dir / "file"), "keep");
}

TEST(SimulateCommandTest, HelpListsTheFlags) {
  const fs::path dir = testing::ScratchDir("help");
  const ToolRun run = RunTool("simulate --help", dir / "log");
  EXPECT_EQ(run.exit_code, 0);
  for (const char* flag : {"--scenario", "--seed", "--duration", "--gravity", "--out"})
    EXPECT_TRUE(Contains(run.output, flag)) << run.output;
  // A double's default as written in the code, not gflags' 17 digits (0.10000000000000001).
  const ToolRun he = RunTool("simulate-handeye --help", dir / "log_he");
  EXPECT_TRUE(Contains(he.output, "--sim_he_robot_sigma_mm (double, default \"0.1\")"))
      << he.output;
}

}  // namespace
}  // namespace dualspec
