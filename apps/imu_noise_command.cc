// dualspec imu-noise: the IMU's noise figures from a static log by the Allan deviation
// (docs/imu-noise.md): OUT/imu_noise.yaml (Kalibr imu.yaml keys), OUT/allan.csv and OUT/allan.png.
#include <gflags/gflags.h>

#include <cctype>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/io/csv.h"
#include "estimation/io/numbers.h"
#include "estimation/io/report_script.h"
#include "estimation/io/yaml_util.h"
#include "estimation/metrics/allan_deviation.h"

DEFINE_string(imu, "",
              "static IMU log: an imu0/data.csv in the EuRoC layout, its imu0/ folder, or a "
              "dataset folder holding one");
DEFINE_string(plot_script, "",
              "plot_allan.py to use (default: $DUALSPEC_REPORT_SCRIPT_DIR, share/dualspec beside "
              "the tool, or scripts/ above it)");

namespace dualspec::app {
namespace {

namespace fs = std::filesystem;

const char* const kAxisNames[6] = {"gx", "gy", "gz", "ax", "ay", "az"};

int Usage(const std::string& problem) { return UsageError("imu-noise", problem); }

// The mean of the per-axis fits of one sensor (axes first..first+2), as one model line.
AllanNoiseFit MeanFit(const ImuAllanAnalysis& a, int first) {
  AllanNoiseFit mean;
  for (int axis = first; axis < first + 3; ++axis) {
    mean.white_noise_density += a.fits[axis].white_noise_density / 3.0;
    mean.random_walk += a.fits[axis].random_walk / 3.0;
    mean.flicker_floor += a.fits[axis].flicker_floor / 3.0;
    mean.bias_instability += a.fits[axis].bias_instability / 3.0;
  }
  return mean;
}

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
  const AllanNoiseFit gyro = MeanFit(a, 0), accel = MeanFit(a, 3);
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

std::string Arg(double value) { return io::FormatDouble(value); }

// Runs plot_allan.py into a temporary file and renames it onto `png`; says why when it cannot
// (no python3, no matplotlib, no script), without failing the command: the numbers are the result.
void Plot(const fs::path& csv, const fs::path& png, const ImuAllanAnalysis& a) {
  const fs::path script = FLAGS_plot_script.empty() ? io::FindReportScript("plot_allan.py")
                                                    : fs::path(FLAGS_plot_script);
  // A skipped plot must not leave an earlier run's allan.png beside these numbers (the command
  // replaces that file whenever it plots, so it is this command's).
  const auto skipped = [&png](const std::string& why) {
    std::error_code ec;
    const bool removed = fs::remove(png, ec);
    std::cout << "  plot skipped: " << why << "; the numbers are written"
              << (removed ? " (an earlier run's allan.png was removed)" : "") << "\n";
  };
  if (script.empty()) {
    skipped("plot_allan.py not found (give --plot_script)");
    return;
  }
  const fs::path partial = png.parent_path() / "allan.partial.png";
  const AllanNoiseFit gyro = MeanFit(a, 0), accel = MeanFit(a, 3);
  const std::string python = io::DefaultPython();
  std::cout.flush();
  const io::ScriptRun run = io::RunPythonScript(
      python, script,
      {"--csv", csv.string(), "--out", partial.string(), "--gyro", Arg(gyro.white_noise_density),
       Arg(gyro.random_walk), Arg(gyro.bias_instability), "--accel", Arg(accel.white_noise_density),
       Arg(accel.random_walk), Arg(accel.bias_instability)});
  std::error_code ec;
  std::string why;
  if (run.exit_code == 0 && fs::exists(partial, ec)) {
    fs::rename(partial, png, ec);
    if (!ec) {
      std::cout << "  " << png.string() << "\n";
      return;
    }
    why = "cannot rename " + partial.string() + ": " + ec.message();
  } else if (run.exit_code == io::kScriptNoMatplotlib) {
    // The scripts' exit code for a failed matplotlib import; what the script said, in case it
    // is another script's code for something else.
    std::string said = run.output;
    while (!said.empty() && std::isspace(static_cast<unsigned char>(said.back()))) said.pop_back();
    why = "matplotlib is not installed for " + python +
          " (apt-get install python3-matplotlib, or set DUALSPEC_PYTHON)" +
          (said.empty() ? std::string() : "; the script said: " + said.substr(0, 400));
  } else if (run.exit_code == 127) {
    why = "cannot run " + python + "; install python3 and python3-matplotlib";
  } else {
    why = script.string() + " failed (exit " + std::to_string(run.exit_code) + "): " + run.output;
  }
  fs::remove(partial, ec);
  skipped(why);
}

int Run() {
  if (FLAGS_imu.empty()) return Usage("--imu is required (a static imu0/data.csv)");
  if (FLAGS_out.empty()) return Usage("--out is required (the folder for the results)");
  fs::path imu_file = FLAGS_imu;
  std::error_code ec;
  // A dataset folder, or its imu0/ folder itself.
  if (fs::is_directory(imu_file, ec))
    imu_file = fs::exists(imu_file / "imu0", ec) || !fs::exists(imu_file / "data.csv", ec)
                   ? imu_file / "imu0" / "data.csv"
                   : imu_file / "data.csv";
  const fs::path out = FLAGS_out;
  if (const std::string problem = OutFolderProblem(out.string()); !problem.empty())
    return Usage(problem);
  if (!FLAGS_plot_script.empty() && !fs::is_regular_file(FLAGS_plot_script, ec))
    return Usage("--plot_script '" + FLAGS_plot_script + "' is not a file");

  const std::vector<ImuSample> imu = io::ReadImuCsv(imu_file);  // InputError: exit 2
  ImuAllanAnalysis analysis;
  try {
    analysis = AnalyzeImuNoise(imu);
  } catch (const std::invalid_argument& e) {
    std::cerr << "dualspec imu-noise: error: " << imu_file.string() << ": " << e.what() << "\n";
    return kExitBadInput;
  }
  // Everything formatted before the first file is written.
  io::YamlWriter yaml = FormatNoiseYaml(out / "imu_noise.yaml", imu_file, analysis);
  io::CsvWriter csv = FormatAllanCsv(out / "allan.csv", analysis);
  csv.Commit();
  yaml.Commit();

  const ImuNoiseParams kalibr = analysis.KalibrFigures();
  std::printf("%s: %zu samples, %.1f s at %.2f Hz (%zu irregular intervals)\n",
              imu_file.string().c_str(), analysis.samples, analysis.duration_s,
              kalibr.update_rate_hz, analysis.irregular_intervals);
  std::printf("  gyroscope_noise_density:     %.4g rad/s/sqrt(Hz)\n",
              kalibr.gyroscope_noise_density);
  std::printf("  gyroscope_random_walk:       %.4g rad/s^2/sqrt(Hz)\n",
              kalibr.gyroscope_random_walk);
  std::printf("  accelerometer_noise_density: %.4g m/s^2/sqrt(Hz)\n",
              kalibr.accelerometer_noise_density);
  std::printf("  accelerometer_random_walk:   %.4g m/s^3/sqrt(Hz)\n",
              kalibr.accelerometer_random_walk);
  std::printf("  bias instability: gyroscope %.3g rad/s, accelerometer %.3g m/s^2\n",
              analysis.GyroBiasInstability(), analysis.AccelBiasInstability());
  for (int axis = 0; axis < 6; ++axis) {
    if (!analysis.fits[axis].random_walk_resolved)
      std::printf(
          "  warning: %s: the log is too short to show the +1/2 slope (random walk); "
          "its random walk is poorly determined — record hours of static data\n",
          kAxisNames[axis]);
  }
  std::printf("  %s\n  %s\n", (out / "imu_noise.yaml").string().c_str(),
              (out / "allan.csv").string().c_str());
  Plot(out / "allan.csv", out / "allan.png", analysis);
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    imu_noise, "imu-noise", "IMU noise figures (Kalibr imu.yaml) from a static log, Allan method",
    "dualspec imu-noise --imu FILE --out OUT\n\n"
    "Computes the overlapping Allan deviation of each gyroscope and accelerometer axis of a "
    "static IMU log (EuRoC imu0/data.csv; ideally hours long) and fits its white-noise (-1/2) "
    "and random-walk (+1/2) slopes. Writes OUT/imu_noise.yaml (Kalibr's imu.yaml keys plus bias "
    "instability and per-axis figures), OUT/allan.csv and OUT/allan.png (python3 + matplotlib; "
    "skipped with a note when absent). A log recorded while the IMU moved is refused (exit 2; "
    "its first fitted decade rises where a static IMU's falls). See docs/imu-noise.md. "
    "`dualspec simulate --scenario static` makes a synthetic log to try it on.",
    {"imu", "out", "plot_script"}, Run);

}  // namespace dualspec::app
