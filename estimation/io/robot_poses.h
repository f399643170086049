// SET/robot_poses.csv, the hand-eye input (docs/formats.md, "Hand-eye input and output"):
//   #stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z     = T_B_E as the robot reports it, per image stem
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "estimation/models/geometry/se3.h"

namespace dualspec::io {

struct RobotPose {
  std::string stem;  ///< image file name without extension, in visible/ and thermal/
  SE3d T_B_E;        ///< flange E in the robot base B
};

/// Rows in file order. InputError (file:line) for a wrong field count, a bad number, a quaternion
/// far from unit norm or a stem that appears twice.
std::vector<RobotPose> ReadRobotPoses(const std::filesystem::path& file);
/// Writes atomically; OutputError for non-finite values or a stem unfit for a CSV field.
void WriteRobotPoses(const std::filesystem::path& file, const std::vector<RobotPose>& poses);

}  // namespace dualspec::io
