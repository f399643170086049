// handeye.yaml: round trip of both setups, key names, malformed input; the per-pose report.
#include "estimation/io/handeye.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::ReadText;
using testing::WriteText;

HandEyeTransform Transform(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& p,
                           double sigma) {
  HandEyeTransform t;
  t.T = SE3d(Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis.normalized())), p);
  t.sigma_rotation_deg = Eigen::Vector3d(sigma, 2 * sigma, 3 * sigma);
  t.sigma_translation_mm = Eigen::Vector3d(10 * sigma, 20 * sigma, 30 * sigma);
  return t;
}

void ExpectSame(const HandEyeTransform& a, const HandEyeTransform& b) {
  EXPECT_LT(PoseDistance(a.T, b.T).first, 1e-14);
  EXPECT_LT(PoseDistance(a.T, b.T).second, 1e-15);
  EXPECT_EQ(a.sigma_rotation_deg, b.sigma_rotation_deg);
  EXPECT_EQ(a.sigma_translation_mm, b.sigma_translation_mm);
}

constexpr double kNotUsed = std::numeric_limits<double>::quiet_NaN();

void ExpectSameRms(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(std::isnan(a[i]), std::isnan(b[i])) << i;
    if (!std::isnan(b[i])) {
      EXPECT_EQ(a[i], b[i]) << i;
    }
  }
}

constexpr char kIdentity[] = "\n- [1, 0, 0, 0]\n- [0, 1, 0, 0]\n- [0, 0, 1, 0]\n- [0, 0, 0, 1]\n";

TEST(HandEyeYaml, RoundTripBothSetups) {
  const auto dir = dualspec::testing::ScratchDir("he");
  for (const bool eye_in_hand : {true, false}) {
    HandEyeCalibration c;
    c.eye_in_hand = eye_in_hand;
    c.camera0 = Transform(1.58, {0.01, 0.02, 1}, {0.0577, -0.0339, -0.0423}, 0.011);
    c.has_camera1 = eye_in_hand;
    c.camera1 = Transform(1.6, {0.02, 0.01, 1}, {0.0977, -0.0339, -0.0413}, 0.013);
    c.board = Transform(3.0, {1, 0.1, 0}, {0.53, 0.12, 0.09}, 0.021);
    c.residual_rms_px = Eigen::Vector2d(0.123, eye_in_hand ? 0.2 : kNotUsed);
    c.num_poses = 21;
    c.robot_sigma_rotation_deg = 0.02;
    c.robot_sigma_translation_mm = 0.1;
    c.robot_sigma_estimated = eye_in_hand;
    if (eye_in_hand) {
      c.sigma_includes = {"cam0 intrinsics", "T_C1_C0"};
      c.T_C1_C0 = Transform(0.01, {0, 0, 1}, {-0.04, 0.0, 0.001}, 0.0004);
    }
    const auto file = dir / (eye_in_hand ? "in.yaml" : "to.yaml");
    WriteHandEye(file, c);
    const std::string text = ReadText(file);
    EXPECT_NE(text.find(eye_in_hand ? "T_E_C0:" : "T_B_C0:"), std::string::npos) << text;
    EXPECT_NE(text.find(eye_in_hand ? "T_B_K:" : "T_E_K:"), std::string::npos) << text;
    EXPECT_EQ(text.find(eye_in_hand ? "T_B_C0" : "T_E_C0"), std::string::npos) << text;
    const HandEyeCalibration back = ReadHandEye(file);
    EXPECT_EQ(back.eye_in_hand, eye_in_hand);
    ExpectSame(back.camera0, c.camera0);
    ExpectSame(back.board, c.board);
    EXPECT_EQ(back.has_camera1, c.has_camera1);
    if (c.has_camera1) ExpectSame(back.camera1, c.camera1);
    ExpectSameRms(back.residual_rms_px, c.residual_rms_px);
    // Without the thermal camera its RMS is not written (a 0 would read as a perfect fit).
    EXPECT_NE(
        text.find(eye_in_hand ? "residual_rms_px: [0.123, 0.2]\n" : "residual_rms_px: [0.123]\n"),
        std::string::npos)
        << text;
    EXPECT_EQ(back.num_poses, 21);
    EXPECT_EQ(back.robot_sigma_rotation_deg, 0.02);
    EXPECT_EQ(back.robot_sigma_translation_mm, 0.1);
    EXPECT_EQ(back.robot_sigma_estimated, eye_in_hand);
    // A plain YAML boolean (a quoted "false" is a non-empty string, true in Python).
    EXPECT_NE(text.find(eye_in_hand ? "estimated: true\n" : "estimated: false\n"),
              std::string::npos)
        << text;
    EXPECT_EQ(back.sigma_includes, c.sigma_includes);
    ASSERT_EQ(back.T_C1_C0.has_value(), c.T_C1_C0.has_value());
    if (c.T_C1_C0) ExpectSame(*back.T_C1_C0, *c.T_C1_C0);
    EXPECT_NE(text.find(eye_in_hand ? "sigma_includes: \"cam0 intrinsics, T_C1_C0\""
                                    : "sigma_includes: none"),
              std::string::npos)
        << text;
  }
}

TEST(HandEyeYaml, CameraNotUsedIsNullNotAPerfectFit) {
  // A thermal-only image set with a pair camchain: camera 0 had no points.
  const auto dir = dualspec::testing::ScratchDir("he");
  HandEyeCalibration c;
  c.camera0 = Transform(1.58, {0.01, 0.02, 1}, {0.0577, -0.0339, -0.0423}, 0.011);
  c.has_camera1 = true;
  c.camera1 = Transform(1.6, {0.02, 0.01, 1}, {0.0977, -0.0339, -0.0413}, 0.013);
  c.board = Transform(3.0, {1, 0.1, 0}, {0.53, 0.12, 0.09}, 0.021);
  c.residual_rms_px = Eigen::Vector2d(kNotUsed, 0.039);
  const auto file = dir / "thermal_only.yaml";
  WriteHandEye(file, c);
  const std::string text = ReadText(file);
  EXPECT_NE(text.find("residual_rms_px: [null, 0.039]\n"), std::string::npos) << text;
  ExpectSameRms(ReadHandEye(file).residual_rms_px, c.residual_rms_px);

  // One value for a file with two cameras, no value at all, a negative RMS: refused.
  const std::string head = text.substr(0, text.find("residual_rms_px"));
  const std::string tail = text.substr(text.find('\n', text.find("residual_rms_px")) + 1);
  WriteText(file, head + "residual_rms_px: [0.1]\n" + tail);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "expected 2 value(s), found 1");
  WriteText(file, head + "residual_rms_px: [null, null]\n" + tail);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "no camera has a value");
  WriteText(file, head + "residual_rms_px: [0.1, -0.2]\n" + tail);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "negative RMS");
}

TEST(HandEyeYaml, FileWithoutSetupIsToldByItsKeys) {
  // The spec's keys only (another tool's file): no setup, no sigmas.
  const auto dir = dualspec::testing::ScratchDir("he");
  const auto file = dir / "handeye.yaml";
  WriteText(file, std::string("T_E_C0:") + kIdentity + "T_B_K:" + kIdentity);
  EXPECT_TRUE(ReadHandEye(file).eye_in_hand);
  WriteText(file, std::string("T_B_C0:") + kIdentity + "T_E_K:" + kIdentity);
  const HandEyeCalibration to = ReadHandEye(file);
  EXPECT_FALSE(to.eye_in_hand);
  EXPECT_TRUE(to.sigma_includes.empty());
  EXPECT_FALSE(to.T_C1_C0.has_value());
}

TEST(HandEyeYaml, MalformedInput) {
  const auto dir = dualspec::testing::ScratchDir("he");
  const auto file = dir / "handeye.yaml";
  WriteText(file, std::string("setup: eye_on_hand\nT_E_C0:") + kIdentity);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }),
                  file.string() + ":1: setup: unknown setup 'eye_on_hand'");
  WriteText(file, std::string("setup: eye_in_hand\nT_E_C0:") + kIdentity);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "missing key 'T_B_K'");
  WriteText(file, std::string("setup: eye_in_hand\nT_E_C0:") + kIdentity +
                      "T_B_K:\n- [1, 0, 0, 0]\n- [0, 2, 0, 0]\n- [0, 0, 1, 0]\n- [0, 0, 0, 1]\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "T_B_K");
  WriteText(file, std::string("setup: eye_in_hand\nT_E_C0:") + kIdentity + "T_B_K:" + kIdentity +
                      "sigma:\n  T_B_K: {rotation_deg: [1, 2], translation_mm: [1, 2, 3]}\n");
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "expected 3 numbers, found 2");
  // Eye-to-hand keys in an eye-in-hand file.
  WriteText(file, std::string("setup: eye_in_hand\nT_B_C0:") + kIdentity + "T_E_K:" + kIdentity);
  EXPECT_CONTAINS(ErrorMessage([&] { ReadHandEye(file); }), "missing key 'T_E_C0'");
}

TEST(HandEyeYaml, NonFiniteIsNotWritten) {
  const auto dir = dualspec::testing::ScratchDir("he");
  HandEyeCalibration c;
  c.camera0.sigma_rotation_deg.x() = std::nan("");
  EXPECT_THROW(WriteHandEye(dir / "handeye.yaml", c), OutputError);
  EXPECT_FALSE(std::filesystem::exists(dir / "handeye.yaml"));
}

TEST(HandEyePoseReport, FieldsWithCommasAreKeptReadable) {
  const auto dir = dualspec::testing::ScratchDir("he");
  WriteHandEyePoseReport(dir / "poses.csv", {{"pose_00", true, 2, 0.25, 0.01, 0.05, ""},
                                             {"pose_01", false, 0, 0, 0, 0, "board not found, x"}});
  const std::string text = ReadText(dir / "poses.csv");
  EXPECT_EQ(text,
            "#stem,used,num_views,rms_px,robot_correction_deg,robot_correction_mm,reason\n"
            "pose_00,1,2,0.25,0.01,0.05,-\n"
            "pose_01,0,0,0,0,0,board not found; x\n");
}

}  // namespace
}  // namespace dualspec::io
