// dualspec calibrate: detects the board in SET/visible and SET/thermal, calibrates both cameras
// and T_C1_C0 in one problem, and writes OUT/camchain.yaml, residuals.csv, corners.vnl,
// report.html (and camchain_opencv.yml). See docs/calibration.md.
#include <gflags/gflags.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <optional>
#include <sstream>
#include <thread>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "calib/detect/image_set.h"
#include "calib/dualspec/outputs.h"
#include "calib/dualspec/problem.h"
#include "estimation/io/board.h"
#include "estimation/io/error.h"
#include "estimation/io/output_set.h"

DEFINE_string(images, "", "calibration image set: SET/visible, SET/thermal, SET/board.yaml");
DEFINE_string(model, "radtan5", "intrinsics model of both cameras: radtan5|radtan4|equidistant");
DEFINE_string(thermal_model, "",
              "intrinsics model of the thermal camera when it differs from --model (a "
              "low-resolution thermal camera is often better served by radtan4)");
DEFINE_double(min_coverage, 0.4,
              "drop images whose board covers less of the frame than this (0..1)");
DEFINE_string(format, "kalibr",
              "kalibr: camchain.yaml; opencv: camchain.yaml and camchain_opencv.yml");
DEFINE_string(robust_loss, "huber", "robust loss: huber|cauchy|none");
DEFINE_double(robust_loss_px, 1.0, "scale of the robust loss (px)");
DEFINE_double(outlier_k, 3.0, "k of the k-sigma corner outlier rejection; 0 disables it");
DEFINE_string(thermal_polarity, "auto",
              "thermal board appearance: auto|normal|inverted (normal: dark squares look dark)");
DEFINE_double(uncertainty_range_m, 2.0,
              "range of the point of the projection-uncertainty maps (m)");
DEFINE_bool(report, true, "write report.html (needs python3-matplotlib)");
DEFINE_string(report_script, "", "calibration_report.py (default: found beside the tool)");
DEFINE_string(python, "", "Python 3 interpreter for the report (default /usr/bin/python3)");
DEFINE_int32(
    threads, 0,
    "worker threads for detection and the solver; 0 = all cores, 1 = the same bits on every run");
// --board is shared with `dualspec validate`, which defines it (one definition per binary).
DECLARE_string(board);

namespace dualspec::app {
namespace {

bool ParsePolarity(const std::string& name, calib::Polarity* polarity) {
  if (name == "auto")
    *polarity = calib::Polarity::kAuto;
  else if (name == "normal")
    *polarity = calib::Polarity::kNormal;
  else if (name == "inverted")
    *polarity = calib::Polarity::kInverted;
  else
    return false;
  return true;
}

int UsageError(const std::string& message) {
  return ::dualspec::app::UsageError("calibrate", message);
}

std::string ListStems(const std::vector<std::string>& stems) {
  std::ostringstream out;
  for (size_t i = 0; i < stems.size() && i < 8; ++i) out << (i ? ", " : "") << stems[i];
  if (stems.size() > 8) out << ", ... (" << stems.size() << " in all)";
  return out.str();
}

int Run() {
  if (FLAGS_images.empty()) return UsageError("--images SET is required");
  if (FLAGS_out.empty()) return UsageError("--out OUT is required");
  if (const std::string problem = OutFolderProblem(FLAGS_out); !problem.empty())
    return UsageError(problem);
  calib::CalibrationOptions options;
  if (!calib::ParseIntrinsicsModel(FLAGS_model, &options.models[0]))
    return UsageError("--model must be radtan5, radtan4 or equidistant, not '" + FLAGS_model + "'");
  options.models[1] = options.models[0];
  if (!FLAGS_thermal_model.empty() &&
      !calib::ParseIntrinsicsModel(FLAGS_thermal_model, &options.models[1]))
    return UsageError("--thermal_model must be radtan5, radtan4 or equidistant, not '" +
                      FLAGS_thermal_model + "'");
  if (!calib::ParseRobustLoss(FLAGS_robust_loss, &options.robust_loss))
    return UsageError("--robust_loss must be huber, cauchy or none");
  if (FLAGS_format != "kalibr" && FLAGS_format != "opencv")
    return UsageError("--format must be kalibr or opencv");
  if (!(FLAGS_min_coverage >= 0.0 && FLAGS_min_coverage <= 1.0))
    return UsageError("--min_coverage must be in [0, 1]");
  for (const std::string& problem :
       {RobustLossPxProblem(),
        // Below ~1 sigma the rejection takes most good corners and blames the images.
        FlagOutsideRange("outlier_k", FLAGS_outlier_k, 1.0, 1e3, "", /*zero_allowed=*/true),
        FlagOutsideRange("uncertainty_range_m", FLAGS_uncertainty_range_m, 1e-3, 1e4, "m")})
    if (!problem.empty()) return UsageError(problem);
  calib::ImageSetDetectionOptions detection;
  if (!ParsePolarity(FLAGS_thermal_polarity, &detection.camera[1].polarity))
    return UsageError("--thermal_polarity must be auto, normal or inverted");
  const std::optional<int> worker_threads = WorkerThreads(FLAGS_threads);
  if (!worker_threads) return UsageError("--threads must be >= 0 (0 = every core)");
  const int threads = *worker_threads;
  detection.num_threads = threads;
  options.min_coverage = FLAGS_min_coverage;
  options.robust_loss_px = FLAGS_robust_loss_px;
  options.outlier_k = FLAGS_outlier_k;
  options.uncertainty_range_m = FLAGS_uncertainty_range_m;
  options.num_threads = threads;

  calib::OutputOptions output;
  output.opencv = FLAGS_format == "opencv";
  output.report = FLAGS_report;
  output.report_script = FLAGS_report_script;
  output.python = FLAGS_python;
  std::optional<CheckerboardSpec> board;
  if (!FLAGS_board.empty()) board = io::ReadBoard(FLAGS_board);
  const calib::ImageSet set = calib::ListImageSet(FLAGS_images, board);
  output.set_dir = set.root;
  const std::filesystem::path board_file =
      FLAGS_board.empty() ? set.root / "board.yaml" : std::filesystem::path(FLAGS_board);
  std::cerr << "dualspec calibrate: " << set.NumImages(0) << " visible and " << set.NumImages(1)
            << " thermal images, " << set.NumPairs() << " pairs; board " << set.board.cols << "x"
            << set.board.rows << " (" << board_file.string() << ")\n";
  // Before detection and the solve, which may take minutes, not after (and after the input
  // checks: a missing set is the first thing to fix).
  if (const std::string problem = calib::CalibrationReportProblem(output); !problem.empty()) {
    std::cerr << "dualspec calibrate: error: " << problem << ". Nothing was done.\n";
    return kExitFailure;
  }

  // All or nothing, and an OUT that cannot be written found now, not after the detection; an
  // optional file of an earlier run (camchain_opencv.yml, report.html) that this one does not
  // write goes, so that OUT holds one calibration. Any return before Commit() leaves OUT as it was.
  io::OutputSet outputs(FLAGS_out, {{"", "camchain_opencv\\.yml", "# dualspec calibrate"},
                                    {"", "report\\.html", "<title>dualspec calibration report"}});

  for (int camera = 0; camera < 2; ++camera) {
    const std::vector<std::string> unpaired = set.UnpairedStems(camera);
    if (!unpaired.empty() && set.has_folder[1 - camera]) {
      std::cerr << "warning: " << unpaired.size() << " stem" << (unpaired.size() == 1 ? "" : "s")
                << " only in " << calib::CameraFolder(camera) << "/ (used for its intrinsics "
                << "only): " << ListStems(unpaired) << "\n";
    }
  }

  // A live counter on a terminal, a line per 10% in a log.
  const bool terminal = ::isatty(STDERR_FILENO) != 0;
  detection.progress = [terminal](const calib::DetectionProgress& p) {
    const int step = std::max(1, p.total / 10);
    if (!terminal && p.done % step != 0 && p.done != p.total) return;
    std::cerr << (terminal ? "\r" : "") << "detecting " << p.done << "/" << p.total << ":";
    const char* separator = " ";
    for (int camera = 0; camera < 2; ++camera) {
      if (p.images[camera] == 0) continue;  // a one-camera set: no "visible 0/0"
      std::cerr << separator << (camera == 0 ? "visible " : "thermal ") << p.found[camera] << "/"
                << p.images[camera] << " found";
      separator = ", ";
    }
    std::cerr << (!terminal || p.done == p.total ? "\n" : "") << std::flush;
  };
  const std::vector<calib::BoardObservation> observations = calib::DetectImageSet(set, detection);
  std::cerr << calib::SummarizeDetections(observations) << "\n";
  std::vector<std::string> unreadable;
  for (const calib::BoardObservation& obs : observations)
    if (obs.unreadable) unreadable.push_back(obs.image_path + ": " + obs.reason);
  if (!unreadable.empty()) {
    std::cerr << "dualspec calibrate: error: " << unreadable.size() << " unreadable image"
              << (unreadable.size() == 1 ? "" : "s") << ":\n";
    for (const std::string& line : unreadable) std::cerr << "  " << line << "\n";
    std::cerr << "Fix or remove them; nothing was written.\n";
    return kExitBadInput;
  }

  calib::CalibrationResult result;
  try {
    result = calib::Calibrate(observations, set.board, options);
  } catch (const calib::CalibrationInputError& e) {
    for (const std::string& warning : e.warnings) std::cerr << "warning: " << warning << "\n";
    std::cerr << "dualspec calibrate: error: " << e.what() << "\nNothing was written.\n";
    return kExitBadInput;
  }

  calib::WriteCalibrationOutputs(result, outputs.dir(), output);
  outputs.Commit();

  std::cout << calib::SummarizeCalibration(result);
  const std::filesystem::path out = FLAGS_out;
  std::cout << "wrote " << (out / "camchain.yaml").string() << ", residuals.csv, corners.vnl"
            << (output.opencv ? ", camchain_opencv.yml" : "")
            << (output.report ? ", report.html" : "") << " (" << result.solve_seconds
            << " s solve)\n";
  if (const std::string warning = calib::CornersVnlWarning(result, output.set_dir);
      !warning.empty())
    std::cerr << "dualspec calibrate: warning: " << warning << "\n";
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    calibrate, "calibrate", "calibrate a visible + thermal camera pair from checkerboard images",
    "dualspec calibrate --images SET --out OUT [--model radtan5|radtan4|equidistant]\n"
    "    [--thermal_model radtan5|radtan4|equidistant] [--uncertainty_range_m 2] [--threads N]\n"
    "    [--min_coverage 0.4] [--board FILE] [--format kalibr|opencv]\n"
    "    [--robust_loss huber|cauchy|none] [--robust_loss_px 1] [--outlier_k 3]\n"
    "    [--thermal_polarity auto|normal|inverted] [--report=false]\n\n"
    "Detects the board in SET/visible/<stem>.* and SET/thermal/<stem>.* (same stem = same\n"
    "instant), calibrates both cameras' intrinsics and T_C1_C0 in one problem with robust loss\n"
    "and k-sigma outlier rejection, and writes OUT/camchain.yaml (Kalibr layout, sigmas as extra\n"
    "keys), residuals.csv, corners.vnl (mrcal's format), report.html and, with --format opencv,\n"
    "camchain_opencv.yml. A set with one folder calibrates that camera alone. Bad input exits 2\n"
    "and writes nothing (docs/calibration.md).",
    {"images", "out", "model", "thermal_model", "min_coverage", "board", "format", "robust_loss",
     "robust_loss_px", "outlier_k", "thermal_polarity", "uncertainty_range_m", "report",
     "report_script", "python", "threads"},
    Run);

}  // namespace dualspec::app
