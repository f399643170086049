#include "apps/common_flags.h"

#include <cmath>
#include <string>

#include "estimation/io/numbers.h"

// Defined by the commands that own them (calibrate, simulate-calib); checked here for all.
DECLARE_double(robust_loss_px);
DECLARE_double(sim_visible_noise);
DECLARE_double(sim_thermal_noise);

DEFINE_string(out, "", "output folder (created; files in it are written atomically)");
DEFINE_string(dataset, "", "dataset folder in the ASL/EuRoC layout (docs/formats.md)");
DEFINE_uint64(seed, 1, "random seed of generated data");
DEFINE_string(board, "", "board.yaml (checkerboard: cols, rows, square_size; docs/formats.md)");

// The standard EKF's options, for estimate and compare (which runs it before the smoothers).
DEFINE_string(init, "vo",
              "initialisation: vo (from the first VO row) or groundtruth (from the ground truth "
              "at the first IMU sample, as the thesis did)");
DEFINE_double(gate_probability, 0.999,
              "chi-square gate of the standard EKF: VO rows with a NIS above this quantile "
              "(6 dof) are rejected");
DEFINE_string(static_init, "off",
              "standard EKF: auto (zero-velocity updates while the IMU finds the rig at rest "
              "at the start; assumes a target static in the inertial frame) or off");

namespace dualspec::app {

std::string EkfOptionsFromFlags(filter::EkfRunOptions* options) {
  if (FLAGS_init == "vo") {
    options->init = filter::InitMode::kVo;
  } else if (FLAGS_init == "groundtruth") {
    options->init = filter::InitMode::kGroundTruth;
  } else {
    return "unknown --init '" + FLAGS_init + "' (vo or groundtruth)";
  }
  // Below one half the gate rejects most good rows, and the warning would blame sensors.yaml.
  if (!(FLAGS_gate_probability >= 0.5 && FLAGS_gate_probability < 1.0))
    return "--gate_probability must be in [0.5, 1) (got " +
           io::FormatDouble(FLAGS_gate_probability) + ")";
  options->ekf.gate_probability = FLAGS_gate_probability;
  if (FLAGS_static_init == "auto" || FLAGS_static_init == "off") {
    options->static_init.mode =
        FLAGS_static_init == "auto" ? filter::StaticInitMode::kAuto : filter::StaticInitMode::kOff;
  } else {
    return "unknown --static_init '" + FLAGS_static_init + "' (auto or off)";
  }
  return "";
}

std::string FlagOutsideRange(const char* name, double value, double lo, double hi, const char* unit,
                             bool zero_allowed) {
  if (zero_allowed && value == 0.0) return "";
  if (std::isfinite(value) && value >= lo && value <= hi) return "";
  std::string range = io::FormatDouble(lo) + " to " + io::FormatDouble(hi);
  if (*unit != '\0') range += std::string(" ") + unit;
  return std::string("--") + name + " must be " + (zero_allowed ? "0 or " : "") + range + " (got " +
         io::FormatDouble(value) + ")";
}

std::string RobustLossPxProblem() {
  return FlagOutsideRange("robust_loss_px", FLAGS_robust_loss_px, 1e-3, 1e3, "px");
}

std::string SimNoiseProblem() {
  for (const std::string& problem :
       {FlagOutsideRange("sim_visible_noise", FLAGS_sim_visible_noise, 0.0, 255.0, "grey levels"),
        FlagOutsideRange("sim_thermal_noise", FLAGS_sim_thermal_noise, 0.0, 65535.0, "counts")})
    if (!problem.empty()) return problem;
  return "";
}

}  // namespace dualspec::app
