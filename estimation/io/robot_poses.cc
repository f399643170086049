#include "estimation/io/robot_poses.h"

#include <algorithm>
#include <map>
#include <string>
#include <vector>

#include "estimation/io/csv.h"
#include "estimation/io/csv_geometry.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"

namespace dualspec::io {
namespace {

// A robot's reach is metres; beyond this a typing error or a corrupt file.
constexpr double kMaxRobotPosition = 1e4;
// A flange this far from the base (m), and this many times farther than the median pose, is one
// row in other units (millimetres) or mistyped, not a pose of the same robot.
constexpr double kLoneFarPoseMinM = 5.0;
constexpr double kLoneFarPoseRatio = 50.0;
constexpr char kHeader[] = "#stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z";

}  // namespace

std::vector<RobotPose> ReadRobotPoses(const std::filesystem::path& file) {
  CsvReader reader(file, {"stem", "p_x", "p_y", "p_z [m]", "q_w", "q_x", "q_y", "q_z"},
                   std::string("'") + (kHeader + 1) + "'");
  std::vector<RobotPose> poses;
  std::map<std::string, int> line_of_stem;
  while (reader.Next()) {
    const CsvRow& row = reader.row();
    RobotPose pose;
    pose.stem = row.Text(0);
    const auto [it, inserted] = line_of_stem.emplace(pose.stem, row.line());
    if (!inserted) {
      row.Fail("stem '" + pose.stem + "' already given on line " + std::to_string(it->second),
               "give each image stem one robot pose");
    }
    const Eigen::Vector3d p = ReadVector3(row, 1);
    RefuseBeyond(row, 1, p, kMaxRobotPosition, "m", "any robot's reach", "|p|");
    pose.T_B_E = SE3d(ReadQuaternionWxyz(row, 4), p);
    poses.push_back(pose);
  }
  // One row unlike the rest (all rows in millimetres is the hand-eye fit check's diagnosis).
  std::vector<double> distances;
  for (const RobotPose& pose : poses) distances.push_back(pose.T_B_E.translation().norm());
  if (distances.size() >= 3) {
    std::vector<double> sorted = distances;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double median = sorted[sorted.size() / 2];
    for (size_t k = 0; k < poses.size(); ++k) {
      if (distances[k] > kLoneFarPoseMinM && distances[k] > kLoneFarPoseRatio * median) {
        throw InputError(file, line_of_stem.at(poses[k].stem),
                         "the flange of '" + poses[k].stem + "' is " +
                             FormatFixed(distances[k], 1) + " m from the base, the median pose " +
                             FormatFixed(median, 3) + " m",
                         "check that row's units (metres, as every other row) and digits");
      }
    }
  }
  return poses;
}

void WriteRobotPoses(const std::filesystem::path& file, const std::vector<RobotPose>& poses) {
  CsvWriter csv(file, kHeader);
  for (const RobotPose& pose : poses) {
    csv.Text(pose.stem);
    WriteVector3(csv, pose.T_B_E.translation());
    WriteQuaternionWxyz(csv, pose.T_B_E.rotation());
    csv.EndRow();
  }
  csv.Commit();
}

}  // namespace dualspec::io
