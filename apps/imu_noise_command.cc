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
#include "estimation/io/numbers.h"
#include "estimation/io/output_set.h"
#include "estimation/io/report_script.h"
#include "estimation/metrics/allan_deviation.h"
#include "estimation/metrics/imu_noise_outputs.h"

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

std::string Arg(double value) { return io::FormatDouble(value); }

// Runs plot_allan.py onto `png` (in the staging folder); returns why it could not (no python3, no
// matplotlib, no script), empty when it plotted. A missing plot does not fail the command: the
// numbers are the result.
std::string Plot(const fs::path& csv, const fs::path& png, const ImuAllanAnalysis& a) {
  const fs::path script = FLAGS_plot_script.empty() ? io::FindReportScript("plot_allan.py")
                                                    : fs::path(FLAGS_plot_script);
  if (script.empty()) return "plot_allan.py not found (give --plot_script)";
  const AllanNoiseFit gyro = a.SensorMeanFit(0), accel = a.SensorMeanFit(3);
  const std::string python = io::DefaultPython();
  std::cout.flush();
  const io::ScriptRun run = io::RunPythonScript(
      python, script,
      {"--csv", csv.string(), "--out", png.string(), "--gyro", Arg(gyro.white_noise_density),
       Arg(gyro.random_walk), Arg(gyro.bias_instability), "--accel", Arg(accel.white_noise_density),
       Arg(accel.random_walk), Arg(accel.bias_instability)});
  std::error_code ec;
  if (run.exit_code == 0 && fs::is_regular_file(png, ec)) return "";
  fs::remove(png, ec);  // whatever a failed script left
  if (run.exit_code == io::kScriptNoMatplotlib) {
    // The scripts' exit code for a failed matplotlib import; what the script said, in case it
    // is another script's code for something else.
    std::string said = run.output;
    while (!said.empty() && std::isspace(static_cast<unsigned char>(said.back()))) said.pop_back();
    return "matplotlib is not installed for " + python +
           " (apt-get install python3-matplotlib, or set DUALSPEC_PYTHON)" +
           (said.empty() ? std::string() : "; the script said: " + said.substr(0, 400));
  }
  if (run.exit_code == 127)
    return "cannot run " + python + "; install python3 and python3-matplotlib";
  return script.string() + " failed (exit " + std::to_string(run.exit_code) + "): " + run.output;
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
  // All or nothing: the numbers and the plot land in OUT together; a skipped plot does not leave
  // an earlier run's allan.png beside these numbers.
  io::OutputSet outputs(out, {{"", "allan\\.png", ""}});
  WriteImuNoiseOutputs(outputs.dir(), imu_file, analysis);
  const std::string plot_skipped =
      Plot(outputs.dir() / "allan.csv", outputs.dir() / "allan.png", analysis);
  // OutputSet removes a regular file of that name, not a link or folder.
  const bool earlier_plot_removed = !plot_skipped.empty() &&
                                    !fs::is_symlink(fs::symlink_status(out, ec)) &&
                                    fs::is_regular_file(fs::symlink_status(out / "allan.png", ec));
  outputs.Commit();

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
  if (plot_skipped.empty())
    std::printf("  %s\n", (out / "allan.png").string().c_str());
  else
    std::printf("  plot skipped: %s; the numbers are written%s\n", plot_skipped.c_str(),
                earlier_plot_removed ? " (an earlier run's allan.png was removed)" : "");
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
