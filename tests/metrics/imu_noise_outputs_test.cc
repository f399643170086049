// imu_noise.yaml and allan.csv (estimation/metrics/imu_noise_outputs.h) from a hand-made analysis:
// Kalibr's keys with the per-sensor means, the per-axis figures, one csv row per tau with the
// model lines; a file that cannot be put in place leaves the other unwritten.
#include "estimation/metrics/imu_noise_outputs.h"

#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include "estimation/io/error.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

ImuAllanAnalysis MadeUpAnalysis() {
  ImuAllanAnalysis a;
  a.samples = 720000;
  a.duration_s = 3600.0;
  a.sample_period_s = 0.005;
  for (int axis = 0; axis < 6; ++axis) {
    AllanCurve& c = a.curves[axis];
    c.samples = a.samples;
    c.tau_s = {0.005, 0.05, 0.5, 5.0};
    c.cluster_size = {1, 10, 100, 1000};
    c.relative_uncertainty = {0.001, 0.003, 0.01, 0.03};
    for (const double tau : c.tau_s) c.deviation.push_back((axis + 1) * 1e-3 / std::sqrt(tau));
    AllanNoiseFit& f = a.fits[axis];
    f.white_noise_density = (axis < 3 ? 1e-4 : 2e-3) * (1.0 + 0.1 * (axis % 3));
    f.random_walk = (axis < 3 ? 2e-5 : 3e-4) * (1.0 + 0.1 * (axis % 3));
    f.bias_instability = (axis < 3 ? 1e-5 : 1e-4);
    f.tau_at_minimum_s = 100.0;
    f.tau_crossover_s = axis == 5 ? INFINITY : 20.0;  // no random walk found on one axis
    f.random_walk_resolved = axis != 5;
  }
  return a;
}

TEST(ImuNoiseOutputs, KalibrKeysPerAxisFiguresAndTheTable) {
  const fs::path dir = testing::ScratchDir("imu_noise_outputs");
  const ImuAllanAnalysis a = MadeUpAnalysis();
  WriteImuNoiseOutputs(dir, "static/imu0/data.csv", a);

  const YAML::Node yaml = YAML::LoadFile((dir / "imu_noise.yaml").string());
  EXPECT_DOUBLE_EQ(yaml["update_rate"].as<double>(), 200.0);
  // Each Kalibr figure is the mean of the sensor's three axes: (1 + 1.1 + 1.2) / 3 = 1.1 times.
  EXPECT_NEAR(yaml["gyroscope_noise_density"].as<double>(), 1.1e-4, 1e-15);
  EXPECT_NEAR(yaml["accelerometer_noise_density"].as<double>(), 2.2e-3, 1e-15);
  EXPECT_NEAR(yaml["gyroscope_random_walk"].as<double>(), 2.2e-5, 1e-15);
  EXPECT_NEAR(yaml["accelerometer_random_walk"].as<double>(), 3.3e-4, 1e-15);
  EXPECT_NEAR(yaml["gyroscope_bias_instability"].as<double>(), 1e-5, 1e-18);
  const YAML::Node per_axis = yaml["per_axis"];
  EXPECT_NEAR(per_axis["accelerometer_noise_density"][2].as<double>(), 2.4e-3, 1e-15);
  EXPECT_EQ(per_axis["accelerometer_random_walk_resolved"][2].as<int>(), 0);
  EXPECT_EQ(per_axis["accelerometer_tau_crossover"][2].as<double>(), 0.0);  // infinite: 0
  EXPECT_EQ(per_axis["gyroscope_random_walk_resolved"][0].as<int>(), 1);

  // One row per tau: tau, clusters, six deviations, uncertainty, the two model lines.
  std::istringstream csv(testing::ReadText(dir / "allan.csv"));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line.rfind("#tau [s],clusters,", 0), 0u) << line;
  std::vector<std::string> rows;
  while (std::getline(csv, line)) rows.push_back(line);
  ASSERT_EQ(rows.size(), 4u);
  std::vector<double> fields;
  std::istringstream row(rows[2]);
  for (std::string field; std::getline(row, field, ',');) fields.push_back(std::stod(field));
  ASSERT_EQ(fields.size(), 11u);
  EXPECT_DOUBLE_EQ(fields[0], 0.5);
  EXPECT_EQ(fields[1], 7200.0);  // samples / cluster size
  EXPECT_DOUBLE_EQ(fields[7], 6e-3 / std::sqrt(0.5));
  EXPECT_DOUBLE_EQ(fields[9], a.SensorMeanFit(0).ModelDeviation(0.5));
  EXPECT_DOUBLE_EQ(fields[10], a.SensorMeanFit(3).ModelDeviation(0.5));
}

TEST(ImuNoiseOutputs, AFileThatCannotBePutInPlaceLeavesTheOtherUnwritten) {
  const fs::path dir = testing::ScratchDir("imu_noise_outputs_fail");
  fs::create_directories(dir / "allan.csv");  // a folder where the table goes
  EXPECT_THROW(WriteImuNoiseOutputs(dir, "imu.csv", MadeUpAnalysis()), io::OutputError);
  EXPECT_FALSE(fs::exists(dir / "imu_noise.yaml"));
}

}  // namespace
}  // namespace dualspec
