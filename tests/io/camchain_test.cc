// camchain.yaml: round trips, a Kalibr-style file, and every malformed input.
#include "estimation/io/camchain.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "estimation/io/yaml_util.h"
#include "tests/io/io_test_util.h"
#include "tests/test_support.h"

namespace dualspec::io {
namespace {

using testing::ErrorMessage;
using testing::LineOf;
using testing::ListDir;
using testing::ReadText;
using testing::Replace;
using testing::WriteText;

// A camchain in Kalibr's own layout and key order (alphabetical, as PyYAML dumps it), with the
// rostopic and cam_overlaps keys Kalibr writes. Rotation of cam1: 0.1 rad about z.
const char kKalibrCamchain[] = R"(cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.9950041652780258, -0.09983341664682815, 0.0, -0.110073808127187]
  - [0.09983341664682815, 0.9950041652780258, 0.0, 0.000399121547014]
  - [0.0, 0.0, 1.0, -0.000853702503357]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.1, 0.02, -0.003, 0.0004]
  distortion_model: equidistant
  intrinsics: [457.587, 456.134, 379.999, 255.238]
  resolution: [640, 512]
  rostopic: /cam1/image_raw
)";

CameraIntrinsics MakeCamera(CameraModelType model, int n_distortion, std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  CameraIntrinsics camera;
  camera.model = model;
  camera.params.resize(4 + n_distortion);
  camera.params << 500.0 + 10 * u(*rng), 501.0 + 10 * u(*rng), 320.0 + u(*rng), 240.0 + u(*rng),
      Eigen::VectorXd::Random(n_distortion) * 0.1;
  camera.params[5] = 1.234e-5;  // exercises the exponent format
  camera.width = 640;
  camera.height = 512;
  return camera;
}

SE3d RandomPose(std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return SE3d::Exp(
      (Vec6<double>() << n(*rng), n(*rng), n(*rng), n(*rng), n(*rng), n(*rng)).finished());
}

void ExpectSameRig(const CameraRig& a, const CameraRig& b) {
  ASSERT_EQ(a.cameras.size(), b.cameras.size());
  for (size_t i = 0; i < a.cameras.size(); ++i) {
    EXPECT_EQ(a.cameras[i].model, b.cameras[i].model) << i;
    ASSERT_EQ(a.cameras[i].params.size(), b.cameras[i].params.size()) << i;
    for (Eigen::Index k = 0; k < a.cameras[i].params.size(); ++k)
      EXPECT_EQ(a.cameras[i].params[k], b.cameras[i].params[k]) << i << " " << k;  // exact text
    EXPECT_EQ(a.cameras[i].width, b.cameras[i].width);
    EXPECT_EQ(a.cameras[i].height, b.cameras[i].height);
    const auto [angle, distance] = PoseDistance(a.T_Ci_C0[i], b.T_Ci_C0[i]);
    EXPECT_LT(angle, 1e-12) << i;
    EXPECT_LT(distance, 1e-12) << i;
  }
}

TEST(Camchain, RoundTripTwoCameras) {
  std::mt19937 rng(1);
  Camchain chain;
  chain.rig.names = {"cam0", "cam1"};
  chain.rig.cameras = {MakeCamera(CameraModelType::kPinholeRadtan, 4, &rng),
                       MakeCamera(CameraModelType::kPinholeEquidistant, 4, &rng)};
  chain.rig.T_Ci_C0 = {SE3d::Identity(), RandomPose(&rng)};
  chain.extras.resize(2);
  chain.extras[0].rostopic = "/cam0/image_raw";
  chain.extras[1].lists["intrinsics_sigma"] = {0.5, 0.25, 1e-3, 2e-3};
  chain.extras[1].scalars["reprojection_rms_px"] = 0.21;

  const auto dir = dualspec::testing::ScratchDir("camchain");
  WriteCamchain(dir / "camchain.yaml", chain);
  const Camchain back = ReadCamchain(dir / "camchain.yaml");
  ExpectSameRig(chain.rig, back.rig);
  EXPECT_EQ(back.rig.names, (std::vector<std::string>{"cam0", "cam1"}));
  ASSERT_EQ(back.extras.size(), 2u);
  EXPECT_EQ(back.extras[0].rostopic, "/cam0/image_raw");
  EXPECT_EQ(back.extras[1].lists.at("intrinsics_sigma"), chain.extras[1].lists["intrinsics_sigma"]);
  EXPECT_EQ(back.extras[1].scalars.at("reprojection_rms_px"), 0.21);

  // Kalibr's layout: a block list of flow rows, floats that PyYAML reads as floats.
  const std::string text = ReadText(dir / "camchain.yaml");
  EXPECT_CONTAINS(text, "cam1:\n  T_cn_cnm1:\n  - [");
  EXPECT_CONTAINS(text, "  camera_model: pinhole\n");
  EXPECT_CONTAINS(text, "  distortion_model: equidistant\n");
  EXPECT_CONTAINS(text, "  resolution: [640, 512]\n");
  EXPECT_CONTAINS(text, "1.234e-05");
  EXPECT_EQ(text.find("1.234e-5"), std::string::npos);
  EXPECT_EQ(ListDir(dir), std::vector<std::string>{"camchain.yaml"});
}

TEST(Camchain, SpectrumRoundTripAndAThermalCam0IsSaidInTheHeader) {
  std::mt19937 rng(2);
  Camchain chain;
  chain.rig.names = {"cam0"};
  chain.rig.cameras = {MakeCamera(CameraModelType::kPinholeRadtan, 4, &rng)};
  chain.rig.T_Ci_C0 = {SE3d::Identity()};
  chain.extras.resize(1);
  chain.extras[0].spectrum = "thermal";
  const auto dir = dualspec::testing::ScratchDir("camchain");
  WriteCamchain(dir / "camchain.yaml", chain);
  EXPECT_EQ(ReadCamchain(dir / "camchain.yaml").extras[0].spectrum, "thermal");
  const std::string text = ReadText(dir / "camchain.yaml");
  EXPECT_CONTAINS(text, "cam0 is the thermal camera");
  EXPECT_CONTAINS(text, "  spectrum: thermal\n");
  // Anything else is refused at its line.
  WriteText(dir / "bad.yaml", Replace(text, "spectrum: thermal", "spectrum: infrared"));
  EXPECT_CONTAINS(ErrorMessage([&] { ReadCamchain(dir / "bad.yaml"); }),
                  "cam0.spectrum: spectrum must be visible or thermal, not 'infrared'");
  chain.extras[0].spectrum = "uv";
  EXPECT_THROW(WriteCamchain(dir / "uv.yaml", chain), OutputError);
  EXPECT_FALSE(std::filesystem::exists(dir / "uv.yaml"));
}

TEST(Camchain, RoundTripThreeCamerasAllModels) {
  std::mt19937 rng(2);
  CameraRig rig;
  rig.cameras = {MakeCamera(CameraModelType::kPinholeRadtan, 5, &rng),
                 MakeCamera(CameraModelType::kPinholeRadtan, 4, &rng),
                 MakeCamera(CameraModelType::kPinholeEquidistant, 4, &rng)};
  rig.T_Ci_C0 = {SE3d::Identity(), RandomPose(&rng), RandomPose(&rng)};
  const auto dir = dualspec::testing::ScratchDir("camchain");
  WriteCamchain(dir / "camchain.yaml", rig);
  const Camchain back = ReadCamchain(dir / "camchain.yaml");
  ExpectSameRig(rig, back.rig);
  EXPECT_EQ(back.rig.names, (std::vector<std::string>{"cam0", "cam1", "cam2"}));

  // T_cn_cnm1 of cam2 is T_C2_C1 = T_C2_C0 * T_C1_C0^-1.
  const YamlNode root = YamlNode::LoadFile(dir / "camchain.yaml");
  const SE3d T_C2_C1 = root.Get("cam2", "").Get("T_cn_cnm1", "").AsTransform();
  const auto [angle, distance] = PoseDistance(T_C2_C1, rig.T_Ci_C0[2] * rig.T_Ci_C0[1].inverse());
  EXPECT_LT(angle, 1e-12);
  EXPECT_LT(distance, 1e-12);
}

TEST(Camchain, ReadsKalibrFile) {
  const auto dir = dualspec::testing::ScratchDir("camchain");
  WriteText(dir / "camchain.yaml", kKalibrCamchain);
  const Camchain chain = ReadCamchain(dir / "camchain.yaml");
  ASSERT_EQ(chain.rig.cameras.size(), 2u);
  const CameraIntrinsics& cam0 = chain.rig.cameras[0];
  EXPECT_EQ(cam0.model, CameraModelType::kPinholeRadtan);
  ASSERT_EQ(cam0.params.size(), 8);
  EXPECT_EQ(cam0.params[0], 458.654);
  EXPECT_EQ(cam0.params[3], 248.375);
  EXPECT_EQ(cam0.params[7], 1.76187114e-05);
  EXPECT_EQ(cam0.width, 752);
  EXPECT_EQ(cam0.height, 480);
  const CameraIntrinsics& cam1 = chain.rig.cameras[1];
  EXPECT_EQ(cam1.model, CameraModelType::kPinholeEquidistant);
  EXPECT_EQ(cam1.params[4], -0.1);
  EXPECT_EQ(cam1.width, 640);
  EXPECT_EQ(chain.extras[0].rostopic, "/cam0/image_raw");
  EXPECT_EQ(chain.extras[1].rostopic, "/cam1/image_raw");
  EXPECT_TRUE(chain.extras[0].lists.empty()) << "cam_overlaps is dropped";

  // T_cn_cnm1 maps cam0 coordinates to cam1 coordinates: x_C1 = R x_C0 + t.
  const SE3d& T_C1_C0 = chain.rig.T_Ci_C0[1];
  EXPECT_TRUE(T_C1_C0.translation().isApprox(
      Eigen::Vector3d(-0.110073808127187, 0.000399121547014, -0.000853702503357), 1e-15));
  const Eigen::Vector3d x_C1 = T_C1_C0 * Eigen::Vector3d(1, 0, 0);
  EXPECT_NEAR(x_C1.x(), 0.9950041652780258 - 0.110073808127187, 1e-12);
  EXPECT_NEAR(x_C1.y(), 0.09983341664682815 + 0.000399121547014, 1e-12);
  EXPECT_NEAR(LogQuaternion(T_C1_C0.rotation()).z(), 0.1, 1e-12);
}

TEST(Camchain, ChainsThreeCameras) {
  // cam2 is 1 m along x of cam1: T_C2_C0 = T_C2_C1 * T_C1_C0.
  const std::string text = std::string(kKalibrCamchain) + R"(cam2:
  T_cn_cnm1:
  - [1.0, 0.0, 0.0, 1.0]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: pinhole
  distortion_coeffs: [0.1, 0.01, 0.001, 0.0001, 0.00001]
  distortion_model: radtan
  intrinsics: [400.0, 400.0, 320.0, 256.0]
  resolution: [640, 512]
)";
  const auto dir = dualspec::testing::ScratchDir("camchain");
  WriteText(dir / "camchain.yaml", text);
  const Camchain chain = ReadCamchain(dir / "camchain.yaml");
  ASSERT_EQ(chain.rig.cameras.size(), 3u);
  EXPECT_EQ(chain.rig.cameras[2].params.size(), 9);
  const SE3d expected =
      SE3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(1, 0, 0)) * chain.rig.T_Ci_C0[1];
  const auto [angle, distance] = PoseDistance(chain.rig.T_Ci_C0[2], expected);
  EXPECT_LT(angle, 1e-15);
  EXPECT_LT(distance, 1e-15);
}

TEST(Camchain, SlightlyNonOrthonormalRotationIsProjected) {
  // Seven printed digits: |R^T R - I| ~ 4e-7, accepted as is.
  // Four printed digits: |R^T R - I| ~ 3e-5, projected onto SO(3) with a warning.
  for (const char* row : {"[0.995004, -0.099833, 0.0,", "[0.9950, -0.0998, 0.0,"}) {
    SCOPED_TRACE(row);
    const std::string text =
        Replace(kKalibrCamchain, "[0.9950041652780258, -0.09983341664682815, 0.0,", row);
    const auto dir = dualspec::testing::ScratchDir("camchain");
    WriteText(dir / "camchain.yaml", text);
    const Camchain chain = ReadCamchain(dir / "camchain.yaml");
    const Eigen::Matrix3d R = chain.rig.T_Ci_C0[1].R();
    EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-12);
    EXPECT_NEAR(LogQuaternion(chain.rig.T_Ci_C0[1].rotation()).z(), 0.1, 1e-4);
  }
}

struct BadCase {
  const char* name;
  std::string from, to;  // edit of kKalibrCamchain
  std::string line_of;   // the message's line is the line of this text in the edited file
  std::string expected;  // the message after "path:line: "
};

TEST(Camchain, MalformedInputNamesFileLineAndKey) {
  const std::vector<BadCase> cases = {
      {"missing intrinsics", "  intrinsics: [457.587, 456.134, 379.999, 255.238]\n", "",
       "cam1:", "cam1: missing key 'intrinsics' \u2014 add intrinsics: [fx, fy, cx, cy]"},
      {"short intrinsics", "[458.654, 457.296, 367.215, 248.375]", "[458.654, 457.296, 367.215]",
       "[458.654, 457.296, 367.215]",
       "cam0.intrinsics: expected 4 values [fx, fy, cx, cy], found 3"},
      {"negative focal length", "[458.654, 457.296,", "[-458.654, 457.296,", "[-458.654",
       "cam0.intrinsics: focal lengths must be positive"},
      {"non-finite intrinsic", "367.215, 248.375]", ".nan, 248.375]", ".nan",
       "cam0.intrinsics[2]: '.nan' is not finite"},
      {"nan spelled as text", "367.215, 248.375]", "nan, 248.375]", "nan, 248",
       "cam0.intrinsics[2]: 'nan' is not finite"},
      {"garbage number", "0.00019359,", "0.00019359abc,", "0.00019359abc",
       "cam0.distortion_coeffs[2]: '0.00019359abc' is not a number"},
      {"radtan with 3 coefficients", "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]",
       "[-0.28340811, 0.07395907, 0.00019359]", "[-0.28340811",
       "cam0.distortion_coeffs: 3 coefficients for distortion_model radtan \u2014 radtan takes"},
      {"equidistant with 5 coefficients", "[-0.1, 0.02, -0.003, 0.0004]",
       "[-0.1, 0.02, -0.003, 0.0004, 0.1]", "[-0.1, 0.02",
       "cam1.distortion_coeffs: 5 coefficients for distortion_model equidistant \u2014 "
       "equidistant takes [k1, k2, k3, k4]"},
      {"unknown camera model", "  camera_model: pinhole\n  distortion_coeffs: [-0.28",
       "  camera_model: omni\n  distortion_coeffs: [-0.28", "camera_model: omni",
       "cam0.camera_model: unsupported camera_model 'omni' \u2014 dualspec supports"},
      {"unknown distortion model", "distortion_model: equidistant", "distortion_model: fov",
       "distortion_model: fov", "cam1.distortion_model: unsupported distortion_model 'fov'"},
      {"missing distortion model", "  distortion_model: radtan\n", "",
       "cam0:", "cam0: missing key 'distortion_model'"},
      {"fractional resolution", "[752, 480]", "[752.5, 480]", "[752.5",
       "cam0.resolution[0]: '752.5' is not an integer"},
      {"zero resolution", "[640, 512]", "[0, 512]", "[0, 512]",
       "cam1.resolution: image size must be positive"},
      {"focal length in nm", "[458.654, 457.296, 367.215, 248.375]",
       "[1.0e300, 457.296, 367.215, 248.375]", "[1.0e300",
       "cam0.intrinsics: intrinsics beyond any camera (fx = 1e+300"},
      {"distortion typed wrong", "[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]",
       "[-0.28340811, 1.0e308, 0.00019359, 1.76187114e-05]", "[-0.28340811, 1.0e308",
       "cam0.distortion_coeffs: coefficient 2 is 1e+308, beyond any lens (at most 1e+06 in "
       "magnitude)"},
      {"huge resolution", "[640, 512]", "[1000000, 512]", "[1000000, 512]",
       "cam1.resolution: image size must be positive and at most 30000"},
      {"baseline in mm", "[0.0, 0.0, 1.0, -0.000853702503357]", "[0.0, 0.0, 1.0, 1.0e300]",
       "T_cn_cnm1:", "cam1.T_cn_cnm1: a baseline of 1e+300 m is not a camera rig's"},
      {"missing T_cn_cnm1", "  T_cn_cnm1:\n", "  T_other:\n", "cam1:",
       "cam1: missing key 'T_cn_cnm1' \u2014 add T_cn_cnm1: the 4x4 transform from cam0 to cam1"},
      {"scaled rotation", "[0.0, 0.0, 1.0, -0.000853702503357]",
       "[0.0, 0.0, 1.1, -0.000853702503357]",
       "T_cn_cnm1:", "cam1.T_cn_cnm1: rotation block is not orthonormal"},
      {"reflection", "[0.0, 0.0, 1.0, -0.000853702503357]", "[0.0, 0.0, -1.0, -0.000853702503357]",
       "T_cn_cnm1:", "cam1.T_cn_cnm1: rotation block has determinant -1"},
      {"bad last row", "  - [0.0, 0.0, 0.0, 1.0]\n", "  - [0.0, 0.0, 0.0, 2.0]\n",
       "T_cn_cnm1:", "cam1.T_cn_cnm1: last row of the transform is not [0, 0, 0, 1]"},
      {"three rows", "  - [0.0, 0.0, 0.0, 1.0]\n", "",
       "T_cn_cnm1:", "cam1.T_cn_cnm1: expected 4 rows, found 3"},
      {"short row", "[0.0, 0.0, 1.0, -0.000853702503357]", "[0.0, 0.0, 1.0]", "[0.0, 0.0, 1.0]",
       "cam1.T_cn_cnm1[2]: expected 4 numbers, found 3"},
      {"flat matrix", "  T_cn_cnm1:\n  - [0.9950041652780258",
       "  T_cn_cnm1: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n  other:\n  - [0.99500416",
       "T_cn_cnm1:", "cam1.T_cn_cnm1: expected 4 rows of 4 numbers, found a flat list of 16"},
      {"camera gap", "cam1:", "cam2:", "cam2:", "cam2: found cam2 but no cam1"},
      {"no cam0", "cam0:", "camera0:", "camera0:", "no cam0 entry"},
      {"duplicate key", "  rostopic: /cam1/image_raw\n",
       "  rostopic: /cam1/image_raw\n  resolution: [640, 512]\n", "  rostopic: /cam1",
       "cam1: duplicate key 'resolution'"},
      {"camera not a mapping", "cam1:\n  T_cn_cnm1:", "cam1: 3\nx:\n  T_cn_cnm1:", "cam1: 3",
       "cam1: expected a mapping"},
      {"YAML syntax", "  resolution: [752, 480]", "  resolution: [752, 480", "rostopic: /cam0",
       "YAML syntax error"},
  };
  const auto dir = dualspec::testing::ScratchDir("camchain");
  const auto file = dir / "camchain.yaml";
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string text = Replace(kKalibrCamchain, c.from, c.to);
    WriteText(file, text);
    int line = LineOf(text, c.line_of);
    if (c.expected.rfind("cam1: duplicate key", 0) == 0) line += 1;  // the second occurrence
    const std::string msg = ErrorMessage([&] { ReadCamchain(file); });
    EXPECT_CONTAINS(msg, file.string() + ":" + std::to_string(line) + ": " + c.expected);
  }
}

TEST(Camchain, MissingOrEmptyFile) {
  const auto dir = dualspec::testing::ScratchDir("camchain");
  std::string msg = ErrorMessage([&] { ReadCamchain(dir / "nope.yaml"); });
  EXPECT_CONTAINS(msg, (dir / "nope.yaml").string() + ": file not found");
  WriteText(dir / "empty.yaml", "# nothing\n");
  msg = ErrorMessage([&] { ReadCamchain(dir / "empty.yaml"); });
  EXPECT_CONTAINS(msg, (dir / "empty.yaml").string() + ": file is empty");
  WriteText(dir / "list.yaml", "- 1\n- 2\n");
  msg = ErrorMessage([&] { ReadCamchain(dir / "list.yaml"); });
  EXPECT_CONTAINS(msg, ":1: expected a mapping of keys at the top level");
}

TEST(Camchain, WriterRefusesInconsistentRigAndWritesNothing) {
  std::mt19937 rng(3);
  const auto dir = dualspec::testing::ScratchDir("camchain");
  const auto file = dir / "camchain.yaml";
  CameraRig rig;
  rig.cameras = {MakeCamera(CameraModelType::kPinholeRadtan, 4, &rng),
                 MakeCamera(CameraModelType::kPinholeRadtan, 4, &rng)};
  rig.T_Ci_C0 = {SE3d::Identity()};
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteCamchain(file, rig); }),
                  "2 cameras but 1 transforms");
  rig.T_Ci_C0 = {RandomPose(&rng), RandomPose(&rng)};
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteCamchain(file, rig); }),
                  "T_Ci_C0[0] is not the identity");
  rig.T_Ci_C0[0] = SE3d::Identity();
  rig.cameras[1].params.resize(7);
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteCamchain(file, rig); }),
                  "cam1: pinhole-radtan needs 8 or 9 parameters");
  rig.cameras[1] = rig.cameras[0];
  rig.cameras[1].params[6] = std::nan("");
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteCamchain(file, rig); }),
                  "parameter 6 is not finite");
  rig.cameras[1] = rig.cameras[0];
  Camchain chain{rig, {{}, {}}};
  chain.extras[1].lists["intrinsics"] = {1.0};
  EXPECT_CONTAINS(ErrorMessage<OutputError>([&] { WriteCamchain(file, chain); }),
                  "extra key 'intrinsics' clashes");
  EXPECT_TRUE(ListDir(dir).empty());
}

}  // namespace
}  // namespace dualspec::io
