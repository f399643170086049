#include "calib/handeye/fit_check.h"

#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

namespace dualspec::calib {
namespace {

std::string Px(double value) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(value < 10 ? 2 : 1);
  s << value;
  return s.str() + " px";
}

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
  for (int bits = 1; bits < 8; ++bits)
    readings.push_back({(bits & 1) != 0, (bits & 2) != 0, (bits & 4) != 0});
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
                                 double median_px) {
  std::ostringstream s;
  s << "the solution does not fit the images: the median view is off by " << Px(median_px)
    << " RMS (at most " << Px(options.max_median_view_rms_px)
    << " expected; real sets fit to 0.1-0.5 px). ";
  LOG(INFO) << "hand-eye: median view residual " << Px(median_px)
            << "; trying other readings of the input";
  HandEyeOptions quick = options;
  quick.estimate_noise = false;
  quick.max_iterations = 30;
  // Camera 0 alone tells a misreading (thermal views only when there is no camera 0 view).
  const bool has_visible = std::any_of(input.views.begin(), input.views.end(),
                                       [](const HandEyeView& v) { return v.camera == 0; });
  quick.use_thermal = !has_visible;
  quick.max_median_view_rms_px = 0.0;
  double best_px = std::numeric_limits<double>::infinity();
  HandEyeReading best;
  for (const HandEyeReading& reading : AlternativeHandEyeReadings()) {
    double px = std::numeric_limits<double>::infinity();
    try {
      px = HandEyeMedianViewRms(ReinterpretHandEyeInput(input, reading), quick);
    } catch (const HandEyeInputError&) {
      continue;  // this reading is not even solvable (e.g. degenerate): not the one
    }
    if (px < best_px) {
      best_px = px;
      best = reading;
    }
  }
  if (best_px <= options.max_median_view_rms_px && best_px <= 0.2 * median_px) {
    s << "It fits (" << Px(best_px) << ") if " << best.Describe(input.setup) << ".";
  } else {
    s << "No usual misreading fits either (the other setup or inverted robot poses, translations "
         "in mm, quaternions as x, y, z, w";
    if (std::isfinite(best_px)) s << "; best " << Px(best_px);
    s << "): check that each image's stem matches its row of robot_poses.csv, that the camchain "
         "is these cameras' calibration and that board.yaml gives the right square size.";
  }
  s << " (--handeye_max_rms_px 0 writes the solution anyway.)";
  return s.str();
}

}  // namespace dualspec::calib
