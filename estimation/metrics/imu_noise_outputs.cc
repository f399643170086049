#include "estimation/metrics/imu_noise_outputs.h"

#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "estimation/io/csv.h"
#include "estimation/io/numbers.h"
#include "estimation/io/yaml_util.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

io::YamlWriter FormatNoiseYaml(const fs::path& file, const fs::path& imu_file,
                               const ImuAllanAnalysis& a) {
  const ImuNoiseParams kalibr = a.KalibrFigures();
  io::YamlWriter yaml(file);
  yaml.Comment("IMU noise from the Allan deviation of " + imu_file.string() + " (" +
               io::FormatDouble(std::round(a.duration_s * 1000.0) / 1000.0) + " s, " +
               std::to_string(a.samples) + " samples): dualspec imu-noise, docs/imu-noise.md.");
  yaml.Comment(
      "Kalibr imu.yaml keys; each figure is the mean of the sensor's three axes. Kalibr users\n"
      "often inflate these (e.g. x2 to x10) to cover unmodelled effects.");
  yaml.String(0, "rostopic", "/imu0");
  yaml.Number(0, "update_rate", kalibr.update_rate_hz);
  yaml.Number(0, "accelerometer_noise_density", kalibr.accelerometer_noise_density);
  yaml.Number(0, "accelerometer_random_walk", kalibr.accelerometer_random_walk);
  yaml.Number(0, "gyroscope_noise_density", kalibr.gyroscope_noise_density);
  yaml.Number(0, "gyroscope_random_walk", kalibr.gyroscope_random_walk);
  yaml.Comment("Beyond Kalibr: bias instability (flat minimum / 0.664) and the per-axis figures.");
  yaml.Number(0, "gyroscope_bias_instability", a.GyroBiasInstability());
  yaml.Number(0, "accelerometer_bias_instability", a.AccelBiasInstability());
  yaml.Key(0, "per_axis");
  for (int sensor = 0; sensor < 2; ++sensor) {
    const int first = 3 * sensor;
    const std::string prefix = sensor == 0 ? "gyroscope" : "accelerometer";
    std::vector<double> n, k, b, tau_min, tau_cross;
    std::vector<int64_t> resolved;
    for (int axis = first; axis < first + 3; ++axis) {
      n.push_back(a.fits[axis].white_noise_density);
      k.push_back(a.fits[axis].random_walk);
      b.push_back(a.fits[axis].bias_instability);
      tau_min.push_back(a.fits[axis].tau_at_minimum_s);
      // Infinite when no random walk was found: written as 0.
      tau_cross.push_back(std::isfinite(a.fits[axis].tau_crossover_s) ? a.fits[axis].tau_crossover_s
                                                                      : 0.0);
      resolved.push_back(a.fits[axis].random_walk_resolved ? 1 : 0);
    }
    yaml.Numbers(1, prefix + "_noise_density", n);
    yaml.Numbers(1, prefix + "_random_walk", k);
    yaml.Numbers(1, prefix + "_bias_instability", b);
    yaml.Numbers(1, prefix + "_tau_at_minimum", tau_min);
    yaml.Numbers(1, prefix + "_tau_crossover", tau_cross);
    yaml.Integers(1, prefix + "_random_walk_resolved", resolved);
  }
  return yaml;
}

io::CsvWriter FormatAllanCsv(const fs::path& file, const ImuAllanAnalysis& a) {
  io::CsvWriter csv(file,
                    "#tau [s],clusters,sigma_gx,sigma_gy,sigma_gz [rad s^-1],sigma_ax,sigma_ay,"
                    "sigma_az [m s^-2],relative_uncertainty,model_gyro [rad s^-1],"
                    "model_accel [m s^-2]");
  const AllanNoiseFit gyro = a.SensorMeanFit(0), accel = a.SensorMeanFit(3);
  const AllanCurve& reference = a.curves[0];  // every axis has the same taus
  for (size_t j = 0; j < reference.tau_s.size(); ++j) {
    const double tau = reference.tau_s[j];
    csv.Double(tau).Int(static_cast<int64_t>(a.samples) / reference.cluster_size[j]);
    for (int axis = 0; axis < 6; ++axis) csv.Double(a.curves[axis].deviation[j]);
    csv.Double(reference.relative_uncertainty[j])
        .Double(gyro.ModelDeviation(tau))
        .Double(accel.ModelDeviation(tau));
    csv.EndRow();
  }
  return csv;
}

}  // namespace

void WriteImuNoiseOutputs(const fs::path& dir, const fs::path& imu_file,
                          const ImuAllanAnalysis& analysis) {
  io::YamlWriter yaml = FormatNoiseYaml(dir / "imu_noise.yaml", imu_file, analysis);
  io::CsvWriter csv = FormatAllanCsv(dir / "allan.csv", analysis);
  csv.Commit();
  yaml.Commit();
}

}  // namespace dualspec
