// dualspec simulate-handeye: renders a hand-eye set with ground truth (docs/handeye.md): the rig on
// a robot flange (eye-in-hand) or fixed, watching a board on the flange (eye-to-hand); board
// images through the calibration renderer, robot poses reported with noise.
#include <gflags/gflags.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "calib/handeye/simulation.h"
#include "estimation/io/board.h"
#include "estimation/io/output_set.h"

DEFINE_int32(sim_he_poses, 20, "number of robot poses (images per camera)");
DEFINE_string(sim_he_thermal, "160x120", "thermal camera: 160x120, 80x60 or none");
DEFINE_double(sim_he_robot_sigma_deg, 0.02, "robot pose rotation noise, deg (1-sigma)");
DEFINE_double(sim_he_robot_sigma_mm, 0.1, "robot pose translation noise, mm (1-sigma, per axis)");
// Defined by simulate-calib and handeye (one definition per binary).
DECLARE_double(sim_visible_noise);
DECLARE_double(sim_visible_blur);
DECLARE_double(sim_thermal_noise);
DECLARE_string(setup);
DECLARE_string(sim_board);

namespace dualspec::app {
namespace {

int Usage(const std::string& problem) { return UsageError("simulate-handeye", problem); }

int Run() {
  if (FLAGS_out.empty()) return Usage("--out is required (the set's folder)");
  if (const std::string problem = OutFolderProblem(FLAGS_out); !problem.empty())
    return Usage(problem);
  if (const std::string problem = SimulatedSetOutProblem(FLAGS_out); !problem.empty())
    return Usage(problem);
  calib::HandEyeSetup setup;
  if (!calib::ParseHandEyeSetup(FLAGS_setup, &setup))
    return Usage("--setup must be eye_in_hand or eye_to_hand");
  int thermal_width = 0;
  if (FLAGS_sim_he_thermal == "160x120") {
    thermal_width = 160;
  } else if (FLAGS_sim_he_thermal == "80x60") {
    thermal_width = 80;
  } else if (FLAGS_sim_he_thermal != "none") {
    return Usage("--sim_he_thermal must be 160x120, 80x60 or none");
  }
  if (FLAGS_sim_he_poses < 3 || FLAGS_sim_he_poses > 10000)
    return Usage("--sim_he_poses must be in [3, 10000]");
  // Flags before any file is read.
  for (const std::string& flag_problem :
       {FlagOutsideRange("sim_he_robot_sigma_deg", FLAGS_sim_he_robot_sigma_deg, 0.0, 10.0, "deg"),
        FlagOutsideRange("sim_he_robot_sigma_mm", FLAGS_sim_he_robot_sigma_mm, 0.0, 1e3, "mm"),
        SimNoiseProblem()})
    if (!flag_problem.empty()) return Usage(flag_problem);
  calib::HandEyeSimulation sim =
      calib::DefaultHandEyeSimulation(setup, FLAGS_sim_he_poses, FLAGS_seed, thermal_width);
  if (!FLAGS_sim_board.empty()) sim.set.board = io::ReadBoard(FLAGS_sim_board);  // InputError: 2
  sim.robot_rotation_sigma_deg = FLAGS_sim_he_robot_sigma_deg;
  sim.robot_translation_sigma_mm = FLAGS_sim_he_robot_sigma_mm;
  sim.set.sensors[0].noise_sigma = FLAGS_sim_visible_noise;
  sim.set.sensors[0].blur_sigma_px = FLAGS_sim_visible_blur;
  if (thermal_width > 0) sim.set.sensors[1].noise_sigma = FLAGS_sim_thermal_noise;
  const std::string problem = sim.set.Validate();
  if (!problem.empty()) return Usage(problem);
  const std::filesystem::path out = FLAGS_out;
  try {
    // All or nothing; a re-run replaces the whole set (no images of a larger earlier one stay).
    io::OutputSet outputs(out, calib::SimulatedSetFiles());
    calib::WriteSimulatedHandEyeSet(sim, outputs.dir(), [](int done, int total) {
      if (done % 10 == 0 || done == total)
        std::cerr << "rendered " << done << "/" << total << " poses\n";
    });
    outputs.Commit();
  } catch (const std::invalid_argument& e) {
    return Usage(e.what());
  }
  std::printf(
      "%s: %d poses (%s), robot noise %.3g deg / %.3g mm; run\n"
      "  dualspec handeye --set %s --camchain %s/truth/camchain.yaml --setup %s --out OUT\n"
      "  truth: "
      "%s/truth/{handeye.yaml,robot_poses.csv,camchain.yaml,poses.csv,corners.csv,views.csv}\n",
      out.string().c_str(), FLAGS_sim_he_poses, calib::ToString(setup).c_str(),
      sim.robot_rotation_sigma_deg, sim.robot_translation_sigma_mm, out.string().c_str(),
      out.string().c_str(), calib::ToString(setup).c_str(), out.string().c_str());
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    simulate_handeye, "simulate-handeye", "render a hand-eye set (rig on a robot) with truth",
    "dualspec simulate-handeye --out SET [--setup eye_in_hand|eye_to_hand] [--sim_he_poses 20]\n"
    "    [--sim_he_thermal 160x120|80x60|none] [--sim_he_robot_sigma_deg 0.02]\n"
    "    [--sim_he_robot_sigma_mm 0.1] [--sim_visible_noise 2] [--sim_board board.yaml] [--seed "
    "1]\n\n"
    "Renders SET/visible/<stem>.png, SET/thermal/<stem>.png, SET/board.yaml and\n"
    "SET/robot_poses.csv (T_B_E as a noisy robot reports it), the input of `dualspec handeye`,\n"
    "and the truth in SET/truth/: handeye.yaml, robot_poses.csv, camchain.yaml, poses.csv,\n"
    "corners.csv, views.csv.",
    {"out", "seed", "setup", "sim_he_poses", "sim_he_thermal", "sim_he_robot_sigma_deg",
     "sim_he_robot_sigma_mm", "sim_visible_noise", "sim_visible_blur", "sim_thermal_noise",
     "sim_board"},
    [] { return Run(); });

}  // namespace dualspec::app
