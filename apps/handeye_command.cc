// dualspec handeye: detects the board in SET/visible (and SET/thermal), pairs each image with its
// robot pose in SET/robot_poses.csv, and solves the hand-eye calibration (closed form, then one
// Ceres problem with the robot poses as noisy inputs). Writes OUT/handeye.yaml and
// OUT/handeye_poses.csv. See docs/handeye.md.
#include <gflags/gflags.h>

#include <algorithm>
#include <filesystem>
#include <iostream>
#include <optional>
#include <thread>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "calib/detect/image_set.h"
#include "calib/handeye/problem.h"
#include "estimation/io/board.h"
#include "estimation/io/camchain.h"
#include "estimation/io/handeye.h"
#include "estimation/io/output_set.h"
#include "estimation/io/robot_poses.h"

DEFINE_string(set, "",
              "hand-eye set: SET/visible/<stem>.png, SET/thermal/<stem>.png, SET/board.yaml, "
              "SET/robot_poses.csv (docs/formats.md)");
DEFINE_string(setup, "eye_in_hand",
              "eye_in_hand (cameras on the flange) or eye_to_hand (board on the flange)");
DEFINE_double(handeye_robot_sigma_deg, 0.02,
              "1-sigma of the robot's pose rotation, deg; held as given. Without this flag and "
              "--handeye_robot_sigma_mm both are estimated from the data, starting here");
DEFINE_double(handeye_robot_sigma_mm, 0.1,
              "1-sigma of the robot's pose translation, mm (see --handeye_robot_sigma_deg)");
DEFINE_bool(handeye_thermal, true, "use the thermal images (through T_C1_C0 of the camchain)");
DEFINE_bool(handeye_refine_extrinsic, false, "refine T_C1_C0 as well (else held)");
DEFINE_bool(handeye_consider_calibration, true,
            "add the camchain's intrinsics and T_C1_C0 uncertainty (its *_covariance keys, as "
            "calibrate writes them) to the reported sigmas");
DEFINE_double(handeye_max_rms_px, 5.0,
              "refuse a solution whose median view has a larger residual RMS (px) and say which "
              "reading of the input fits; 0 = write it anyway");
DEFINE_double(handeye_min_pair_rotation_deg, 5.0,
              "motion pairs that rotate the flange less than this are dropped");
// Shared with other commands, which define them (one definition per binary).
DECLARE_string(camchain);
DECLARE_string(board);
DECLARE_string(robust_loss);
DECLARE_double(robust_loss_px);
DECLARE_int32(threads);

namespace dualspec::app {
namespace {

int UsageError(const std::string& message) {
  return ::dualspec::app::UsageError("handeye", message);
}

int Run() {
  if (FLAGS_set.empty()) return UsageError("--set SET is required");
  if (FLAGS_camchain.empty()) return UsageError("--camchain FILE is required");
  if (FLAGS_out.empty()) return UsageError("--out OUT is required");
  if (const std::string problem = OutFolderProblem(FLAGS_out); !problem.empty())
    return UsageError(problem);
  calib::HandEyeOptions options;
  calib::HandEyeInput input;
  if (!calib::ParseHandEyeSetup(FLAGS_setup, &input.setup))
    return UsageError("--setup must be eye_in_hand or eye_to_hand, not '" + FLAGS_setup + "'");
  if (!calib::ParseRobustLoss(FLAGS_robust_loss, &options.robust_loss))
    return UsageError("--robust_loss must be huber, cauchy or none");
  for (const std::string& problem :
       {RobustLossPxProblem(),
        FlagOutsideRange("handeye_robot_sigma_deg", FLAGS_handeye_robot_sigma_deg, 1e-6, 10.0,
                         "deg"),
        FlagOutsideRange("handeye_robot_sigma_mm", FLAGS_handeye_robot_sigma_mm, 1e-5, 1e3, "mm"),
        FlagOutsideRange("handeye_min_pair_rotation_deg", FLAGS_handeye_min_pair_rotation_deg, 0.0,
                         90.0, "deg")})
    if (!problem.empty()) return UsageError(problem);
  if (!(FLAGS_handeye_max_rms_px >= 0)) return UsageError("--handeye_max_rms_px must be >= 0");
  options.robot_rotation_sigma_deg = FLAGS_handeye_robot_sigma_deg;
  options.robot_translation_sigma_mm = FLAGS_handeye_robot_sigma_mm;
  // A robot's accuracy is seldom known; given sigmas are the user's statement and are held.
  options.estimate_robot_noise =
      gflags::GetCommandLineFlagInfoOrDie("handeye_robot_sigma_deg").is_default &&
      gflags::GetCommandLineFlagInfoOrDie("handeye_robot_sigma_mm").is_default;
  options.use_thermal = FLAGS_handeye_thermal;
  options.refine_extrinsic = FLAGS_handeye_refine_extrinsic;
  options.consider_calibration_uncertainty = FLAGS_handeye_consider_calibration;
  options.robust_loss_px = FLAGS_robust_loss_px;
  options.pairs.min_pair_rotation_deg = FLAGS_handeye_min_pair_rotation_deg;
  options.max_median_view_rms_px = FLAGS_handeye_max_rms_px;
  const std::optional<int> worker_threads = WorkerThreads(FLAGS_threads);
  if (!worker_threads) return UsageError("--threads must be >= 0 (0 = every core)");
  const int threads = *worker_threads;
  options.num_threads = threads;

  // Every input is read and checked before anything is detected or written.
  const io::Camchain camchain = io::ReadCamchain(FLAGS_camchain);
  if (!camchain.extras.empty() && camchain.extras[0].spectrum == "thermal") {
    std::cerr << "dualspec handeye: error: " << FLAGS_camchain
              << ": cam0 is a thermal camera calibrated alone (spectrum: thermal); hand-eye "
                 "solves the visible camera C0 and chains the thermal one through T_C1_C0. "
                 "Calibrate both cameras from one set (SET/visible and SET/thermal) and give "
                 "that camchain.\nNothing was written.\n";
    return kExitBadInput;
  }
  input.rig = camchain.rig;
  if (options.consider_calibration_uncertainty)  // else its keys are not even read
    input.calibration_uncertainty =
        calib::CalibrationUncertaintyFromCamchain(camchain, FLAGS_camchain);
  std::optional<CheckerboardSpec> board;
  if (!FLAGS_board.empty()) board = io::ReadBoard(FLAGS_board);
  const calib::ImageSet set = calib::ListImageSet(FLAGS_set, board);
  input.robot_poses = io::ReadRobotPoses(set.root / "robot_poses.csv");
  std::cerr << "dualspec handeye (" << calib::ToString(input.setup) << "): " << set.NumImages(0)
            << " visible and " << set.NumImages(1) << " thermal images, "
            << input.robot_poses.size() << " robot poses; board " << set.board.cols << "x"
            << set.board.rows << "\n";
  // All or nothing, and an OUT that cannot be written found now, not after the detection; any
  // return before Commit() leaves OUT as it was.
  const std::filesystem::path dir = FLAGS_out;
  io::OutputSet outputs(dir);

  calib::ImageSetDetectionOptions detection;
  detection.num_threads = threads;
  detection.progress = [](const calib::DetectionProgress&) {};
  const std::vector<calib::BoardObservation> observations = calib::DetectImageSet(set, detection);
  std::cerr << calib::SummarizeDetections(observations) << "\n";
  for (const calib::BoardObservation& obs : observations) {
    if (!obs.found && obs.reason.rfind("unreadable image", 0) == 0) {
      std::cerr << "dualspec handeye: error: " << obs.image_path << ": " << obs.reason
                << "\nFix or remove it; nothing was written.\n";
      return kExitBadInput;
    }
  }
  // Views whose corner order may be the turned one (symmetric board, assumed thermal polarity)
  // are checked against the robot motion; SolveHandEye reports those it turned back.
  input.board_centre_K = calib::BoardCentre(set.board);
  input.views = calib::ViewsFromDetections(observations, set.board);

  calib::HandEyeResult result;
  try {
    result = calib::SolveHandEye(input, options);
  } catch (const calib::HandEyeInputError& e) {
    std::cerr << "dualspec handeye: error: " << e.what() << "\n";
    // Given before the failure and often its cause (the thermal images skipped for their size).
    for (const std::string& warning : e.warnings)
      std::cerr << "dualspec handeye: warning (before the error): " << warning << "\n";
    std::cerr << "Nothing was written.\n";
    return kExitBadInput;
  }

  io::HandEyeCalibration out;
  out.eye_in_hand = input.setup == calib::HandEyeSetup::kEyeInHand;
  const auto copy = [](const calib::TransformEstimate& from, io::HandEyeTransform* to) {
    to->T = from.T;
    to->sigma_rotation_deg = from.rotation_sigma_deg;
    to->sigma_translation_mm = from.translation_sigma_mm;
  };
  copy(result.camera0, &out.camera0);
  out.has_camera1 = result.has_camera1;
  if (result.has_camera1) copy(result.camera1, &out.camera1);
  copy(result.board, &out.board);
  out.sigma_includes = result.considered;
  if (result.extrinsic_refined) {
    out.T_C1_C0.emplace();
    copy(result.extrinsic, &*out.T_C1_C0);
  }
  for (int c = 0; c < 2; ++c)  // NaN (written as null): the camera's images were not used
    if (result.num_points[c] > 0) out.residual_rms_px[c] = result.rms_px[c];
  out.num_poses = result.num_poses_used;
  out.robot_sigma_rotation_deg = result.robot_rotation_sigma_deg;
  out.robot_sigma_translation_mm = result.robot_translation_sigma_mm;
  out.robot_sigma_estimated = result.robot_sigmas_estimated;
  std::vector<io::HandEyePoseRow> rows;
  for (const calib::HandEyePoseReport& p : result.poses) {
    rows.push_back({p.stem, p.used, p.num_views, p.rms_px, p.robot_correction_deg,
                    p.robot_correction_mm, p.reason});
  }
  io::WriteHandEye(outputs.dir() / "handeye.yaml", out);
  io::WriteHandEyePoseReport(outputs.dir() / "handeye_poses.csv", rows);
  outputs.Commit();

  std::cout << calib::SummarizeHandEye(result);
  std::cout << "wrote " << (dir / "handeye.yaml").string() << ", handeye_poses.csv ("
            << result.solve_seconds << " s solve)\n";
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    handeye, "handeye", "hand-eye calibration of the rig on a robot (eye-in-hand or eye-to-hand)",
    "dualspec handeye --set SET --camchain FILE --out OUT [--setup eye_in_hand|eye_to_hand]\n"
    "    [--handeye_robot_sigma_deg 0.02] [--handeye_robot_sigma_mm 0.1] [--handeye_thermal]\n"
    "    [--handeye_refine_extrinsic] [--handeye_consider_calibration] [--robust_loss huber]\n"
    "    [--handeye_max_rms_px 5] [--board board.yaml] [--threads N]\n\n"
    "Detects the board in SET/visible (and SET/thermal), pairs each image with its robot pose\n"
    "(SET/robot_poses.csv: T_B_E per stem), initialises with closed-form AX=XB (Park-Martin)\n"
    "and AX=ZB (Shah), then refines T_E_C0 and T_B_K (eye-to-hand: T_B_C0 and T_E_K) over the\n"
    "reprojection of every corner with the robot poses as noisy inputs. Writes OUT/handeye.yaml\n"
    "(T_E_C0, T_E_C1 chained through the camchain's T_C1_C0, T_B_K, 1-sigmas, residual RMS) and\n"
    "OUT/handeye_poses.csv (per pose: residual RMS, robot correction). The sigmas include the\n"
    "camchain's own uncertainty where it gives one (calibrate writes it). docs/handeye.md.",
    {"set", "camchain", "out", "setup", "board", "handeye_robot_sigma_deg",
     "handeye_consider_calibration", "handeye_robot_sigma_mm", "handeye_thermal",
     "handeye_refine_extrinsic", "handeye_min_pair_rotation_deg", "handeye_max_rms_px",
     "robust_loss", "robust_loss_px", "threads"},
    [] { return Run(); });

}  // namespace dualspec::app
