// TUM trajectories: exact ns round trip, x,y,z,w quaternion order, malformed input.
#include "estimation/io/tum.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::FirstLine;
using testing::ListDir;
using testing::ReadText;
using testing::WriteText;

std::vector<StampedPose> RandomTrajectory(int n) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> g(0.0, 1.0);
  std::uniform_int_distribution<int64_t> step(1, 10000000);
  std::vector<StampedPose> poses;
  int64_t t = 1403636579758555392LL;  // odd ns digits: a double could not hold them
  for (int i = 0; i < n; ++i) {
    t += step(rng);
    const Vec6<double> xi =
        (Vec6<double>() << g(rng), g(rng), g(rng), g(rng), g(rng), g(rng)).finished();
    poses.push_back({t, SE3d::Exp(xi)});
  }
  return poses;
}

TEST(Tum, RoundTripKeepsNanosecondsExactly) {
  const auto dir = dualspec::testing::ScratchDir("tum");
  const std::vector<StampedPose> poses = RandomTrajectory(500);
  WriteTum(dir / "trajectory.tum", poses);
  const std::vector<StampedPose> back = ReadTum(dir / "trajectory.tum");
  ASSERT_EQ(back.size(), poses.size());
  for (size_t i = 0; i < poses.size(); ++i) {
    EXPECT_EQ(back[i].t_ns, poses[i].t_ns);
    EXPECT_EQ(back[i].pose.translation(), poses[i].pose.translation());
    EXPECT_LT(PoseDistance(back[i].pose, poses[i].pose).first, 1e-15);
  }
  EXPECT_EQ(FirstLine(dir / "trajectory.tum"), "# timestamp tx ty tz qx qy qz qw");
}

TEST(Tum, WritesSecondsWithNineDecimalsAndXyzwOrder) {
  const auto dir = dualspec::testing::ScratchDir("tum");
  // 90 degrees about z: q = (w, x, y, z) = (cos 45, 0, 0, sin 45).
  const Eigen::Quaterniond q(Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  WriteTum(dir / "t.tum", {{1500000000, SE3d(q, Eigen::Vector3d(1, 2, 3))}});
  const std::string text = ReadText(dir / "t.tum");
  EXPECT_EQ(text, "# timestamp tx ty tz qx qy qz qw\n1.500000000 1 2 3 0 0 " +
                      std::string("0.7071067811865475 0.7071067811865476\n"));
}

TEST(Tum, HandWrittenQuaternionIsXyzw) {
  const auto dir = dualspec::testing::ScratchDir("tum");
  // qx qy qz qw = 0 0 0.7071067811865476 0.7071067811865476: +90 degrees about z.
  WriteText(dir / "t.tum",
            "# timestamp tx ty tz qx qy qz qw\n"
            "1403636579.758555392 1.0 2.0 3.0 0 0 0.7071067811865476 0.7071067811865476\n"
            "1403636579.858555392\t1.0 2.0 3.0  1 0 0 0\n");
  const std::vector<StampedPose> poses = ReadTum(dir / "t.tum");
  ASSERT_EQ(poses.size(), 2u);
  EXPECT_EQ(poses[0].t_ns, 1403636579758555392LL);
  EXPECT_EQ(poses[1].t_ns, 1403636579858555392LL);
  const Eigen::Vector3d x_rotated = poses[0].pose.rotation() * Eigen::Vector3d::UnitX();
  EXPECT_TRUE(x_rotated.isApprox(Eigen::Vector3d::UnitY(), 1e-12)) << x_rotated.transpose();
  EXPECT_EQ(poses[0].pose.translation(), Eigen::Vector3d(1, 2, 3));
  // qx = 1: 180 degrees about x.
  const Eigen::Vector3d y_rotated = poses[1].pose.rotation() * Eigen::Vector3d::UnitY();
  EXPECT_TRUE(y_rotated.isApprox(-Eigen::Vector3d::UnitY(), 1e-12));
}

TEST(Tum, AcceptsExponentTimestampsOfOtherTools) {
  const auto dir = dualspec::testing::ScratchDir("tum");
  WriteText(dir / "t.tum", "1.403636579758555e+09 0 0 0 0 0 0 1\n");
  const std::vector<StampedPose> poses = ReadTum(dir / "t.tum");
  ASSERT_EQ(poses.size(), 1u);
  EXPECT_NEAR(static_cast<double>(poses[0].t_ns), 1403636579758555000.0, 1000.0);
}

TEST(Tum, MalformedInputNamesFileAndLine) {
  const auto dir = dualspec::testing::ScratchDir("tum");
  const auto file = dir / "t.tum";
  const std::string ok = "1.0 0 0 0 0 0 0 1\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {ok + "2.0 0 0 0 0 0 1\n", ":2: expected 8 fields, found 7"},
      {"# timestamp tx ty tz qw qx qy qz\n" + ok,
       ":1: the header names column 5 'qw' where the layout has 'qx'"},
      {ok + "2.0 0 0 0x 0 0 0 1\n", ":2: column 4 (tz): '0x' is not a number"},
      {ok + "2.0 nan 0 0 0 0 0 1\n", ":2: column 2 (tx): 'nan' is not finite"},
      {ok + "1.0 0 0 0 0 0 0 1\n", ":2: duplicate timestamp 1000000000 (also on line 1)"},
      {ok + "0.5 0 0 0 0 0 0 1\n", ":2: timestamp 500000000 is earlier than 1000000000"},
      {ok + "2.0 0 0 0 0 0 0 2\n",
       ":2: column 5 (qx) to column 8 (qw): quaternion norm is 2, not 1"},
      {ok + "2.0 0 0 0 0 0 0 0\n", ":2: column 5 (qx) to column 8 (qw): quaternion norm is 0"},
      {"abc 0 0 0 0 0 0 1\n", ":1: column 1 (timestamp): 'abc' is not a number"},
  };
  for (const auto& [text, expected] : cases) {
    SCOPED_TRACE(text);
    WriteText(file, text);
    EXPECT_CONTAINS(ErrorMessage([&] { ReadTum(file); }), file.string() + expected);
  }
  // Slightly off unit norm (printed with few digits) is normalised.
  WriteText(file, "1.0 0 0 0 0 0 0.7071 0.7071\n");
  EXPECT_NEAR(ReadTum(file)[0].pose.rotation().norm(), 1.0, 1e-15);
}

TEST(Tum, FailedWriteLeavesExistingFileUntouched) {
  const auto dir = dualspec::testing::ScratchDir("tum");
  const auto file = dir / "trajectory.tum";
  WriteTum(file, RandomTrajectory(3));
  const std::string before = ReadText(file);

  std::vector<StampedPose> poses = RandomTrajectory(10);
  poses[7].pose.translation().x() = std::nan("");
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteTum(file, poses); }),
                  file.string() + ":9: refusing to write the non-finite value nan");
  poses = RandomTrajectory(10);
  poses[5].t_ns = poses[4].t_ns;
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteTum(file, poses); }),
                  "refusing to write timestamp");
  EXPECT_EQ(ReadText(file), before);
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"trajectory.tum"});
}

}  // namespace
}  // namespace dualspec::io
