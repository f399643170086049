#include "calib/handeye/fit_check.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <sstream>

#include "estimation/io/numbers.h"

namespace dualspec::calib {
namespace {

std::string Px(double value) { return io::FormatFixed(value, value < 10 ? 2 : 1) + " px"; }

int NumChanges(const HandEyeReading& r) { return r.other_setup + r.millimetres + r.xyzw; }

HandEyeSetup Other(HandEyeSetup setup) {
  return setup == HandEyeSetup::kEyeInHand ? HandEyeSetup::kEyeToHand : HandEyeSetup::kEyeInHand;
}

}  // namespace

std::string HandEyeReading::Describe(HandEyeSetup given) const {
  std::vector<std::string> parts;
  if (other_setup) {
    const std::string other = ToString(Other(given));
    parts.push_back("the setup is " + other +
                    " or robot_poses.csv holds T_E_B, the inverse of the spec's T_B_E (rerun with "
                    "--setup " +
                    other + " if that is the rig, else invert the poses)");
  }
  if (millimetres)
    parts.push_back(
        "robot_poses.csv gives translations in millimetres (the spec asks for metres: divide "
        "p_x, p_y, p_z by 1000)");
  if (xyzw)
    parts.push_back(
        "robot_poses.csv gives quaternions as x, y, z, w (the spec asks for q_w, q_x, q_y, q_z: "
        "move the w column first)");
  std::string s;
  for (size_t k = 0; k < parts.size(); ++k) s += (k ? "; and " : "") + parts[k];
  return s;
}

std::vector<HandEyeReading> AlternativeHandEyeReadings() {
  std::vector<HandEyeReading> readings;
  for (int changes = 1; changes <= 3; ++changes)
    for (int bits = 1; bits < 8; ++bits) {
      const HandEyeReading r{(bits & 1) != 0, (bits & 2) != 0, (bits & 4) != 0};
      if (NumChanges(r) == changes) readings.push_back(r);
    }
  return readings;
}

HandEyeInput ReinterpretHandEyeInput(const HandEyeInput& input, const HandEyeReading& reading) {
  HandEyeInput out = input;
  if (reading.other_setup) out.setup = Other(input.setup);
  for (io::RobotPose& pose : out.robot_poses) {
    Eigen::Quaterniond q = pose.T_B_E.rotation();
    Eigen::Vector3d p = pose.T_B_E.translation();
    if (reading.millimetres) p /= 1000.0;
    // Read as w, x, y, z, the columns x, y, z, w landed in w <- x, x <- y, y <- z, z <- w.
    if (reading.xyzw) q = Eigen::Quaterniond(q.z(), q.w(), q.x(), q.y());
    pose.T_B_E = SE3d(q.normalized(), p);
  }
  return out;
}

std::string ExplainHandEyeMisfit(const HandEyeInput& input, const HandEyeOptions& options,
                                 const HandEyeFit& fit) {
  std::ostringstream s;
  const double robot_deg = HandEyeFit::MaxRobotCorrectionDeg(options);
  const double robot_mm = HandEyeFit::MaxRobotCorrectionMm(options);
  const bool pixels_fit = fit.median_view_rms_px <= options.max_median_view_rms_px;
  s << "the solution does not fit the images: ";
  if (pixels_fit) {
    s << "it moves the median robot pose by " << io::FormatFixed(fit.median_robot_correction_deg, 2)
      << " deg / " << io::FormatFixed(fit.median_robot_correction_mm, 1) << " mm (at most "
      << io::FormatFixed(robot_deg, 1) << " deg / " << io::FormatFixed(robot_mm, 1)
      << " mm expected of any robot). ";
  } else {
    s << "the median view is off by " << Px(fit.median_view_rms_px) << " RMS (at most "
      << Px(options.max_median_view_rms_px) << " expected; real sets fit to 0.1-0.5 px). ";
  }
  if (!options.quiet) LOG(INFO) << "hand-eye: the solution does not fit; trying other readings";
  HandEyeOptions quick = options;
  quick.estimate_noise = false;
  quick.max_iterations = 30;
  quick.max_median_view_rms_px = 0.0;
  quick.quiet = true;
  double reach_m = 0.0;
  for (const io::RobotPose& pose : input.robot_poses)
    reach_m = std::max(reach_m, pose.T_B_E.translation().norm());
  // The fewest changes that fit, the best of those: with few poses more than one may. The
  // readings come fewest changes first, so the search ends at the first group with a fit.
  std::optional<HandEyeReading> best;
  double best_px = std::numeric_limits<double>::infinity();
  for (const HandEyeReading& reading : AlternativeHandEyeReadings()) {
    if (best && NumChanges(reading) > NumChanges(*best)) break;
    if (reading.millimetres && reach_m <= kMaxRobotReachM) continue;
    HandEyeFit candidate;
    try {
      candidate = QuickHandEyeFit(ReinterpretHandEyeInput(input, reading), quick);
    } catch (const HandEyeInputError&) {
      continue;  // this reading is not even solvable (e.g. degenerate): not the one
    }
    if (!candidate.Fits(options) || candidate.median_view_rms_px >= best_px) continue;
    if (!pixels_fit && candidate.median_view_rms_px > 0.2 * fit.median_view_rms_px) continue;
    best = reading;
    best_px = candidate.median_view_rms_px;
  }
  if (best) {
    s << "It fits (" << Px(best_px) << ") if " << best->Describe(input.setup) << ".";
  } else {
    s << "No usual misreading fits either (the other setup or inverted robot poses, "
      << (reach_m > kMaxRobotReachM ? "translations in mm, " : "")
      << "quaternions as x, y, z, w): check that each image's stem matches its row of "
         "robot_poses.csv, that the camchain is these cameras' calibration, that board.yaml "
         "gives the right square size";
    if (pixels_fit) s << " and that --handeye_robot_sigma_* are the robot's";
    s << ".";
  }
  s << " (--handeye_max_rms_px 0 writes the solution anyway.)";
  return s.str();
}

}  // namespace dualspec::calib
