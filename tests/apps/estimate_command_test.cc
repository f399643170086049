// `dualspec estimate` end to end: the built tool on small datasets written by the test (and on
// the simulator's when `dualspec simulate` is there): outputs present and well-formed, bad input
// refused with a clear message, a non-zero exit and no output file.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "estimation/io/asl_dataset.h"
#include "estimation/io/tum.h"
#include "estimation/models/geometry/so3.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "filter/ekf_test_util.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

std::vector<std::string> ReadLines(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> fields(1);
  for (char c : line) {
    if (c == ',') {
      fields.emplace_back();
    } else {
      fields.back() += c;
    }
  }
  return fields;
}

// The documented columns of sigma.csv (docs/ekf.md).
const char* const kSigmaHeader15 =
    "#timestamp [ns],sigma_theta_x [rad],sigma_theta_y [rad],sigma_theta_z [rad],"
    "sigma_p_x [m],sigma_p_y [m],sigma_p_z [m],sigma_v_x [m s^-1],sigma_v_y [m s^-1],"
    "sigma_v_z [m s^-1],sigma_bg_x [rad s^-1],sigma_bg_y [rad s^-1],sigma_bg_z [rad s^-1],"
    "sigma_ba_x [m s^-2],sigma_ba_y [m s^-2],sigma_ba_z [m s^-2]";
const char* const kSigmaHeader9 =
    "#timestamp [ns],sigma_theta_x [rad],sigma_theta_y [rad],sigma_theta_z [rad],"
    "sigma_p_x [m],sigma_p_y [m],sigma_p_z [m],sigma_v_x [m s^-1],sigma_v_y [m s^-1],"
    "sigma_v_z [m s^-1]";

bool DirEmptyOrAbsent(const fs::path& dir) { return !fs::exists(dir) || fs::is_empty(dir); }

fs::path WriteSmallDataset(const fs::path& dir, bool with_vo = true) {
  testing::SyntheticConfig c;
  c.duration_s = 12.0;
  if (!with_vo) c.vo_enabled = {false, false};
  io::WriteAslDataset(dir, testing::MakeSyntheticData(c).dataset);
  return dir;
}

TEST(EstimateCommand, WritesWellFormedOutputs) {
  const fs::path root = testing::ScratchDir("run");
  const fs::path ds = WriteSmallDataset(root / "ds");
  const fs::path out = root / "out";
  const ToolRun run = RunTool(
      "estimate --dataset=" + ds.string() + " --mode=ekf --out=" + out.string(), root / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("imu0: 2401 samples"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("vo0 (visible): 13 rows"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("ATE"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("NEES"), std::string::npos) << run.output;

  // trajectory.tum: the io reader accepts it; a pose per IMU sample from the first VO row (t0).
  const std::vector<io::StampedPose> poses = io::ReadTum(out / "trajectory.tum");
  ASSERT_EQ(poses.size(), 2401u);
  const std::vector<std::string> tum = ReadLines(out / "trajectory.tum");
  EXPECT_EQ(tum.front(), "# timestamp tx ty tz qx qy qz qw");

  // sigma.csv: documented header, t_ns + 15 sigmas, one row per pose, same timestamps.
  const std::vector<std::string> sigma = ReadLines(out / "sigma.csv");
  ASSERT_EQ(sigma.size(), poses.size() + 1);
  EXPECT_EQ(sigma.front(), kSigmaHeader15);
  for (size_t k = 1; k < sigma.size(); ++k) {
    const std::vector<std::string> f = Split(sigma[k]);
    ASSERT_EQ(f.size(), 16u) << sigma[k];
    EXPECT_EQ(std::stoll(f[0]), poses[k - 1].t_ns);
    for (size_t i = 1; i < f.size(); ++i) EXPECT_GT(std::stod(f[i]), 0.0) << sigma[k];
  }

  // updates.csv: one row per VO row, statuses from the documented set.
  const std::vector<std::string> updates = ReadLines(out / "updates.csv");
  ASSERT_EQ(updates.size(), 1u + 13u + 12u);
  EXPECT_EQ(updates.front(), "#timestamp [ns],stream,status,accepted,nis");
  int accepted = 0;
  for (size_t k = 1; k < updates.size(); ++k) {
    const std::vector<std::string> f = Split(updates[k]);
    ASSERT_EQ(f.size(), 5u) << updates[k];
    EXPECT_TRUE(f[1] == "vo0" || f[1] == "vo1") << updates[k];
    accepted += f[3] == "1";
    EXPECT_EQ(f[3] == "1", f[2] == "accepted") << updates[k];
  }
  EXPECT_GE(accepted, 22);

  // metrics.yaml: parseable. The VO rows have ~3 cm sigma per axis at this range; the first
  // second (velocity unknown until the VO rows constrain it, sigma 1 m/s) dominates the RMS of a
  // 12 s run, so the RMS gets a loose bound and the final error a 3-sigma one.
  const YAML::Node m = YAML::LoadFile((out / "metrics.yaml").string());
  EXPECT_LT(m["ate"]["position_rms_m"].as<double>(), 0.1);
  EXPECT_LT(m["ate"]["rotation_rms_deg"].as<double>(), 1.0);
  const std::vector<std::string> last = Split(sigma.back());
  const double sigma_p =
      std::sqrt(std::pow(std::stod(last[4]), 2) + std::pow(std::stod(last[5]), 2) +
                std::pow(std::stod(last[6]), 2));
  EXPECT_LT(m["ate"]["final_position_error_m"].as<double>(), 3.0 * sigma_p);
  EXPECT_EQ(m["nees"]["full"]["dof"].as<int>(), 15);
  EXPECT_GT(m["nees"]["full"]["mean"].as<double>(), 0.0);
  // Nothing else was left in OUT (no temporary files).
  int files = 0;
  for (const auto& entry : fs::directory_iterator(out)) {
    (void)entry;
    ++files;
  }
  EXPECT_EQ(files, 4);
}

double AtePositionRms(const fs::path& metrics_yaml) {
  return YAML::LoadFile(metrics_yaml.string())["ate"]["position_rms_m"].as<double>();
}

// The smoothers write the EKF's outputs, and on this small dataset do at least as well as it.
TEST(EstimateCommand, SmootherModesWriteTheSameOutputs) {
  const fs::path root = testing::ScratchDir("smoothers");
  const fs::path ds = WriteSmallDataset(root / "ds");
  const ToolRun ekf =
      RunTool("estimate --dataset=" + ds.string() + " --mode=ekf --out=" + (root / "ekf").string(),
              root / "ekf.txt");
  ASSERT_EQ(ekf.exit_code, 0) << ekf.output;
  const double ekf_ate = AtePositionRms(root / "ekf" / "metrics.yaml");
  for (const char* mode : {"window", "batch"}) {
    SCOPED_TRACE(mode);
    const fs::path out = root / mode;
    const ToolRun run =
        RunTool("estimate --dataset=" + ds.string() + " --mode=" + mode + " --out=" + out.string(),
                root / (std::string(mode) + ".txt"));
    ASSERT_EQ(run.exit_code, 0) << run.output;
    const std::vector<io::StampedPose> poses = io::ReadTum(out / "trajectory.tum");
    EXPECT_EQ(poses.size(), 2401u);
    EXPECT_EQ(ReadLines(out / "sigma.csv").size(), poses.size() + 1);
    EXPECT_LE(AtePositionRms(out / "metrics.yaml"), ekf_ate * 1.05);
  }
}

TEST(EstimateCommand, ThesisVariantAndGroundTruthInit) {
  const fs::path root = testing::ScratchDir("thesis");
  const fs::path ds = WriteSmallDataset(root / "ds");
  const fs::path out = root / "out";
  const ToolRun run =
      RunTool("estimate --dataset=" + ds.string() +
                  " --mode=ekf --variant=thesis --init=groundtruth --out=" + out.string(),
              root / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("thesis_ekf"), std::string::npos) << run.output;
  const std::vector<std::string> sigma = ReadLines(out / "sigma.csv");
  ASSERT_GT(sigma.size(), 1u);
  EXPECT_EQ(sigma.front(), kSigmaHeader9);
  EXPECT_EQ(Split(sigma[1]).size(), 10u);
  const YAML::Node m = YAML::LoadFile((out / "metrics.yaml").string());
  EXPECT_EQ(m["nees"]["full"]["dof"].as<int>(), 9);
}

TEST(EstimateCommand, EmptyVoStreamsAreRefusedAndNothingIsWritten) {
  const fs::path root = testing::ScratchDir("novo");
  const fs::path ds = WriteSmallDataset(root / "ds", /*with_vo=*/false);
  const fs::path out = root / "out";
  const ToolRun run = RunTool(
      "estimate --dataset=" + ds.string() + " --mode=ekf --out=" + out.string(), root / "log.txt");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("VO streams"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("--init groundtruth"), std::string::npos) << run.output;
  EXPECT_TRUE(DirEmptyOrAbsent(out));
}

TEST(EstimateCommand, MissingDatasetIsRefusedAndNothingIsWritten) {
  const fs::path root = testing::ScratchDir("missing");
  const fs::path out = root / "out";
  const ToolRun run = RunTool(
      "estimate --dataset=" + (root / "nowhere").string() + " --mode=ekf --out=" + out.string(),
      root / "log.txt");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("nowhere"), std::string::npos) << run.output;
  EXPECT_TRUE(DirEmptyOrAbsent(out));
}

TEST(EstimateCommand, NanRowIsRejectedByTheReaderEndToEnd) {
  const fs::path root = testing::ScratchDir("nan");
  const fs::path ds = WriteSmallDataset(root / "ds");
  // Replace one IMU row's gyro x by "nan".
  std::vector<std::string> lines = ReadLines(ds / "imu0" / "data.csv");
  ASSERT_GT(lines.size(), 100u);
  std::vector<std::string> f = Split(lines[50]);
  f[1] = "nan";
  std::string row = f[0];
  for (size_t k = 1; k < f.size(); ++k) row += "," + f[k];
  lines[50] = row;
  {
    std::ofstream o(ds / "imu0" / "data.csv");
    for (const std::string& l : lines) o << l << "\n";
  }
  const fs::path out = root / "out";
  const ToolRun run = RunTool(
      "estimate --dataset=" + ds.string() + " --mode=ekf --out=" + out.string(), root / "log.txt");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("imu0/data.csv:51"), std::string::npos) << run.output;
  EXPECT_TRUE(DirEmptyOrAbsent(out));
}

TEST(EstimateCommand, WrongCommandLinesExit64) {
  const fs::path root = testing::ScratchDir("usage");
  const fs::path ds = WriteSmallDataset(root / "ds");
  const fs::path out = root / "out";
  const std::string base = "estimate --dataset=" + ds.string() + " --out=" + out.string();
  // The smoothers start from the standard filter: the thesis variant is an EKF-only option.
  for (const char* mode : {"window", "batch"}) {
    const ToolRun run = RunTool(base + " --mode=" + mode + " --variant=thesis", root / "log.txt");
    EXPECT_EQ(run.exit_code, 64) << run.output;
    EXPECT_NE(run.output.find("applies to --mode ekf only"), std::string::npos) << run.output;
  }
  EXPECT_EQ(RunTool(base + " --mode=kalman", root / "log.txt").exit_code, 64);
  EXPECT_EQ(RunTool(base + " --static_init=always", root / "log.txt").exit_code, 64);
  EXPECT_EQ(RunTool(base + " --variant=fancy", root / "log.txt").exit_code, 64);
  EXPECT_EQ(RunTool(base + " --init=magic", root / "log.txt").exit_code, 64);
  EXPECT_EQ(RunTool(base + " --gate_probability=1.5", root / "log.txt").exit_code, 64);
  EXPECT_EQ(RunTool("estimate --dataset=" + ds.string(), root / "log.txt").exit_code, 64);
  // Calibration is estimated by the batch smoother only, for cameras that exist.
  for (const char* flags :
       {" --mode=ekf --estimate_time_offset=cam1", " --mode=window --estimate_extrinsic=cam1",
        " --mode=batch --estimate_extrinsic=cam2",
        " --mode=batch --estimate_time_offset=cam0,,cam1"}) {
    const ToolRun run = RunTool(base + flags, root / "log.txt");
    EXPECT_EQ(run.exit_code, 64) << flags << "\n" << run.output;
  }
  EXPECT_TRUE(DirEmptyOrAbsent(out));
}

// A camera without VO rows cannot be calibrated: refused, nothing written (no calibration.yaml
// claiming sensors.yaml's values as estimates).
TEST(EstimateCommand, CalibratingACameraWithoutRowsIsRefused) {
  const fs::path root = testing::ScratchDir("no_thermal");
  testing::SyntheticConfig c;
  c.duration_s = 12.0;
  c.vo_enabled = {true, false};
  const fs::path ds = root / "ds";
  io::WriteAslDataset(ds, testing::MakeSyntheticData(c).dataset);
  const fs::path out = root / "out";
  const ToolRun run = RunTool("estimate --dataset=" + ds.string() +
                                  " --mode=batch --estimate_time_offset=cam1 --out=" + out.string(),
                              root / "log.txt");
  EXPECT_EQ(run.exit_code, 2) << run.output;
  EXPECT_NE(run.output.find("cam1 cannot be calibrated"), std::string::npos) << run.output;
  EXPECT_TRUE(DirEmptyOrAbsent(out));
}

// A thermal stream stamped 40 ms late: `--mode batch --estimate_time_offset cam1` finds the
// offset (t_imu = t_cam + td, so td = -40 ms) within 3 sigma and writes it to calibration.yaml.
TEST(EstimateCommand, BatchEstimatesTheThermalTimeOffsetIntoCalibrationYaml) {
  const fs::path root = testing::ScratchDir("calibration");
  ScenarioOptions options;
  options.duration_s = 60.0;
  SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 4, options);
  constexpr int64_t kDelayNs = 40000000;
  for (io::VoMeasurement& m : sim.dataset.vo[1]) m.t_ns += kDelayNs;
  const fs::path ds = root / "ds";
  io::WriteAslDataset(ds, sim.dataset);
  const fs::path out = root / "out";
  const ToolRun run = RunTool("estimate --dataset=" + ds.string() + " --mode=batch" +
                                  " --estimate_time_offset=cam1 --estimate_extrinsic=cam1" +
                                  " --out=" + out.string(),
                              root / "log.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("time offset cam1:"), std::string::npos) << run.output;
  const YAML::Node cal = YAML::LoadFile((out / "calibration.yaml").string());
  const double td = cal["cam1"]["timeshift_cam_imu_s"].as<double>();
  const double td_sigma = cal["cam1"]["timeshift_sigma_s"].as<double>();
  std::printf("  td %.2f ms, sigma %.2f ms\n", 1e3 * td, 1e3 * td_sigma);
  EXPECT_TRUE(cal["cam1"]["time_offset_estimated"].as<bool>());
  EXPECT_FALSE(cal["cam0"]["time_offset_estimated"].as<bool>());
  EXPECT_FALSE(cal["cam0"]["T_imu_cam_estimated"].as<bool>());
  EXPECT_EQ(cal["cam0"]["timeshift_cam_imu_s"].as<double>(), 0.0);
  ASSERT_GT(td_sigma, 0.0);
  // 60 s of the nominal run: sigma about 8 ms (6 ms over 110 s, docs/smoother.md).
  EXPECT_LT(td_sigma, 0.015);
  EXPECT_LE(std::abs(td + 1e-9 * kDelayNs), 3.0 * td_sigma);
  // T_I_C1 started at the truth; the estimate stays within 3 sigma of it.
  Eigen::Matrix4d M;
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j) M(i, j) = cal["cam1"]["T_imu_cam"][i][j].as<double>();
  const Eigen::Matrix3d R_true = sim.dataset.sensors.cams[1]->T_I_C.R();
  const Eigen::Vector3d rotation_error =
      LogSO3<double>(Eigen::Matrix3d(R_true.transpose() * M.topLeftCorner<3, 3>()));
  for (int a = 0; a < 3; ++a) {
    const double sigma = cal["cam1"]["sigma_rotation_rad"][a].as<double>();
    ASSERT_GT(sigma, 0.0);
    EXPECT_LE(std::abs(rotation_error[a]), 3.0 * sigma) << "axis " << a;
  }
}

// The simulator's scenarios, when `dualspec simulate` is built into the tool.
TEST(EstimateCommand, SimulatedScenariosEndToEnd) {
  const fs::path root = testing::ScratchDir("sim");
  const ToolRun help = RunTool("help", root / "help.txt");
  if (help.output.find("simulate") == std::string::npos)
    GTEST_SKIP() << "dualspec simulate is not in this build";
  for (const char* scenario : {"nominal", "washout", "dark", "power_cycling"}) {
    const fs::path ds = root / (std::string(scenario) + "_ds");
    const fs::path out = root / (std::string(scenario) + "_out");
    const ToolRun sim =
        RunTool(std::string("simulate --scenario=") + scenario + " --seed=3 --out=" + ds.string(),
                root / "sim.txt");
    ASSERT_EQ(sim.exit_code, 0) << sim.output;
    const ToolRun run =
        RunTool("estimate --dataset=" + ds.string() + " --mode=ekf --out=" + out.string(),
                root / "est.txt");
    ASSERT_EQ(run.exit_code, 0) << scenario << "\n" << run.output;
    std::printf("--- %s\n%s", scenario, run.output.c_str());
    const YAML::Node m = YAML::LoadFile((out / "metrics.yaml").string());
    if (std::string(scenario) != "dark") {
      // Centimetre-level VO at 0.5-4 m range, at least one stream most of the time.
      EXPECT_LT(m["ate"]["position_rms_m"].as<double>(), 0.15) << scenario;
      EXPECT_LT(m["ate"]["rotation_rms_deg"].as<double>(), 0.5) << scenario;
    } else {
      // 60 s without any VO at the end: MEMS dead reckoning drifts by metres to tens of metres,
      // and the filter must say so: the final error within 3 sigma of the final covariance.
      const std::vector<std::string> sigma = ReadLines(out / "sigma.csv");
      const std::vector<std::string> last = Split(sigma.back());
      ASSERT_EQ(last.size(), 16u);
      const double sigma_p =
          std::sqrt(std::pow(std::stod(last[4]), 2) + std::pow(std::stod(last[5]), 2) +
                    std::pow(std::stod(last[6]), 2));
      EXPECT_LT(m["ate"]["final_position_error_m"].as<double>(), 3.0 * sigma_p);
    }
    // Consistent on every scenario (one run: a loose check of the mean NEES).
    EXPECT_GT(m["nees"]["full"]["mean"].as<double>(), 15.0 / 3);
    EXPECT_LT(m["nees"]["full"]["mean"].as<double>(), 15.0 * 3);
  }
}

}  // namespace
}  // namespace dualspec
