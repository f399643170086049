// SET/robot_poses.csv: round trip, quaternion order w,x,y,z, malformed input.
#include "estimation/io/robot_poses.h"

#include <gtest/gtest.h>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::FirstLine;
using testing::WriteText;

TEST(RobotPoses, RoundTripAndHeader) {
  const auto dir = dualspec::testing::ScratchDir("robot");
  const std::vector<RobotPose> poses = {
      {"pose_000", SE3d(Eigen::Quaterniond(0.5, 0.5, -0.5, 0.5), Eigen::Vector3d(0.4, 0, 0.6))},
      {"pose_001", SE3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0.1, 0.2, 0.3))}};
  WriteRobotPoses(dir / "robot_poses.csv", poses);
  EXPECT_EQ(FirstLine(dir / "robot_poses.csv"), "#stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z");
  const std::vector<RobotPose> back = ReadRobotPoses(dir / "robot_poses.csv");
  ASSERT_EQ(back.size(), 2u);
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(back[i].stem, poses[i].stem);
    EXPECT_EQ(back[i].T_B_E.translation(), poses[i].T_B_E.translation());
    EXPECT_LT(PoseDistance(back[i].T_B_E, poses[i].T_B_E).first, 1e-15);
  }
}

TEST(RobotPoses, HandWrittenQuaternionIsWxyz) {
  const auto dir = dualspec::testing::ScratchDir("robot");
  // w,x,y,z = cos45, 0, 0, sin45: +90 degrees about z.
  WriteText(dir / "robot_poses.csv",
            "#stem,p_x,p_y,p_z [m],q_w,q_x,q_y,q_z\n"
            "img_07, 0.5, 0.0, 0.25, 0.7071067811865476, 0, 0, 0.7071067811865476\n");
  const std::vector<RobotPose> poses = ReadRobotPoses(dir / "robot_poses.csv");
  ASSERT_EQ(poses.size(), 1u);
  EXPECT_EQ(poses[0].stem, "img_07");
  EXPECT_TRUE((poses[0].T_B_E.rotation() * Eigen::Vector3d::UnitX())
                  .isApprox(Eigen::Vector3d::UnitY(), 1e-12));
}

TEST(RobotPoses, MalformedInput) {
  const auto dir = dualspec::testing::ScratchDir("robot");
  const auto file = dir / "robot_poses.csv";
  WriteText(file, "a,0,0,0,1,0,0,0\nb,0,0,0,1,0,0,0\na,0,0,0,1,0,0,0\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadRobotPoses(file); }),
                  file.string() + ":3: stem 'a' already given on line 1");
  WriteText(file, ",0,0,0,1,0,0,0\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadRobotPoses(file); }),
                  file.string() + ":1: column 1 (stem): empty field");
  WriteText(file, "a,0,0,0,0,0,0,0.5\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadRobotPoses(file); }),
                  file.string() + ":1: column 5 (q_w) to column 8 (q_z): quaternion norm is 0.5");
  // A corrupt file: a NUL in a stem, a position no robot reaches.
  WriteText(file, std::string("v\0iew_0003,0,0,0,1,0,0,0\n", 25));
  EXPECT_CONTAINS(
      ErrorMessage([&] { ReadRobotPoses(file); }),
      file.string() + ":1: column 1 (stem): a control character (byte 0x00 after 1 characters)");
  WriteText(file, "a,0,1e308,0,1,0,0,0\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadRobotPoses(file); }),
                  file.string() + ":1: column 3 (p_y): 1e+308 m is beyond any robot's reach");
  // One row in millimetres among rows in metres: that row is named.
  WriteText(file,
            "a,0.5,0.1,0.3,1,0,0,0\nb,0.6,0.0,0.3,1,0,0,0\nc,600,0,300,1,0,0,0\n"
            "d,0.4,0.2,0.3,1,0,0,0\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadRobotPoses(file); }),
                  file.string() +
                      ":3: the flange of 'c' is 670.8 m from the base, the median "
                      "pose 0.6");
  // A set that is all far (a gantry) is not one row unlike the rest.
  WriteText(file, "a,50,1,3,1,0,0,0\nb,60,0,3,1,0,0,0\nc,40,2,3,1,0,0,0\n");
  EXPECT_EQ(ReadRobotPoses(file).size(), 3u);
}

}  // namespace
}  // namespace dualspec::io
