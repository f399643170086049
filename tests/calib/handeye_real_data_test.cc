// Hand-eye on real data: ViSP's Franka Panda + RealSense sets (../shared/data/handeye_visp_franka,
// GPL test data, never copied into the project; skipped when absent). The set is converted in a
// scratch folder into the dualspec layout (robot poses from ViSP's theta-u pose vectors).
//   eye-in-hand: 9x6 chessboard, reference eMc (= T_E_C0) from ViSP's tutorial;
//   eye-to-hand: an AprilTag 36h11 (48 mm) detected with OpenCV's aruco module (Debian's
//                libopencv-contrib has DICT_APRILTAG_36h11), reference rMc (= T_B_C0).
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <cmath>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#ifdef DUALSPEC_HAVE_ARUCO
#include <opencv2/aruco.hpp>
#endif

#include "calib/detect/image_set.h"
#include "calib/handeye/problem.h"
#include "estimation/io/board.h"
#include "estimation/io/yaml_util.h"
#include "estimation/models/geometry/angles.h"
#include "tests/test_support.h"

namespace dualspec::calib {
namespace {

namespace fs = std::filesystem;

/// A ViSP pose vector [tx ty tz tux tuy tuz] (m, theta-u rad) as T.
SE3d FromVispPose(const Eigen::Matrix<double, 6, 1>& v) {
  return SE3d(ExpQuaternion(Eigen::Vector3d(v.tail<3>())), Eigen::Vector3d(v.head<3>()));
}

SE3d ReadVispPoseFile(const fs::path& file) {
  const io::YamlNode root = io::YamlNode::LoadFile(file);
  const std::vector<io::YamlNode> rows = root.Get("data", "").Elements();
  EXPECT_EQ(rows.size(), 6u) << file;
  Eigen::Matrix<double, 6, 1> v;
  for (int k = 0; k < 6; ++k) v[k] = rows[k].AsDoubles(1)[0];
  return FromVispPose(v);
}

/// The set's camera (franka_camera.xml): px 607.593, py 607.575, u0 323.463, v0 243.255, no
/// distortion (the README's values).
CameraRig FrankaCamera() {
  CameraRig rig;
  CameraIntrinsics c;
  c.model = CameraModelType::kPinholeRadtan;
  c.width = 640;
  c.height = 480;
  c.params.resize(8);
  c.params << 607.5931396484375, 607.574951171875, 323.46282958984375, 243.25529479980469, 0, 0, 0,
      0;
  rig.names = {"cam0"};
  rig.cameras = {c};
  rig.T_Ci_C0 = {SE3d()};
  return rig;
}

/// The camera as ViSP's eye-to-hand tutorial calibrated it (docs/tutorial-calibration-extrinsic-
/// eye-to-hand.dox, "Camera parameters used to compute the pose"): px 601.067, py 602.419,
/// u0 321.392, v0 236.803 and ViSP's radial model u = u0 + px x (1 + kud r^2), i.e. radtan with
/// k1 = kud = 0.0566. Its reference rMc was computed with these, not with the set's camera file.
CameraRig FrankaCameraCalibratedForEyeToHand() {
  CameraRig rig = FrankaCamera();
  rig.cameras[0].params << 601.0670294, 602.4186662, 321.3921431, 236.8025954, 0.05663697965, 0, 0,
      0;
  return rig;
}

std::vector<io::RobotPose> RobotPoses(const fs::path& dir) {
  std::vector<io::RobotPose> poses;
  for (int i = 1; i <= 8; ++i) {
    poses.push_back({"franka_image-" + std::to_string(i),
                     ReadVispPoseFile(dir / ("franka_pose_rPe_" + std::to_string(i) + ".yaml"))});
  }
  return poses;
}

void Report(const char* what, const SE3d& estimate, const SE3d& reference, const HandEyeResult& r) {
  const auto [angle, distance] = PoseDistance(estimate, reference);
  std::cout << what << ": " << angle * kRadToDeg << " deg, " << distance * 1e3
            << " mm from the reference; sigma " << r.camera0.rotation_sigma_deg.transpose()
            << " deg, " << r.camera0.translation_sigma_mm.transpose() << " mm; residual RMS "
            << r.rms_px[0] << " px; robot corrections RMS " << r.robot_rotation_rms_deg << " deg / "
            << r.robot_translation_rms_mm << " mm\n";
}

/// What `dualspec handeye` does without robot sigma flags: the defaults (0.02 deg / 0.1 mm) as
/// the start, the robot's sigmas estimated. Reported against `reference`.
HandEyeResult SolveWithRobotSigmasEstimated(const HandEyeInput& input, const SE3d& reference,
                                            const char* what) {
  HandEyeOptions options;
  options.estimate_robot_noise = true;
  const HandEyeResult r = SolveHandEye(input, options);
  Report(what, r.camera0.T, reference, r);
  std::cout << "  robot sigmas " << r.robot_rotation_sigma_deg << " deg / "
            << r.robot_translation_sigma_mm << " mm; variance factors "
            << r.robot_variance_factor[0] << " / " << r.robot_variance_factor[1] << "\n";
  return r;
}

HandEyeInput VispEyeInHandInput(const fs::path& data) {
  const fs::path set_dir = testing::ScratchDir("set");
  fs::create_directories(set_dir / "visible");
  for (int i = 1; i <= 8; ++i) {
    const std::string name = "franka_image-" + std::to_string(i) + ".png";
    fs::copy_file(data / name, set_dir / "visible" / name, fs::copy_options::overwrite_existing);
  }
  io::WriteBoard(set_dir / "board.yaml", CheckerboardSpec{9, 6, 0.0236});
  const ImageSet set = ListImageSet(set_dir);
  HandEyeInput input;
  input.setup = HandEyeSetup::kEyeInHand;
  input.rig = FrankaCamera();
  input.robot_poses = RobotPoses(data);
  input.views = ViewsFromDetections(DetectImageSet(set), set.board);
  return input;
}

/// Reference eMc from ViSP's tutorial; stated accuracy (its residuals) 0.46 deg / 5.4 mm.
SE3d VispReferenceEMc() {
  Eigen::Matrix<double, 6, 1> ref;
  ref << 0.05771519632, -0.03392488515, -0.04227690244, 0.001783530191, 0.009173747947, 1.581782359;
  return FromVispPose(ref);
}

/// The reference is within 3 sigma of the estimate on every axis (phi: R_ref = R Exp(phi)).
void ExpectWithinThreeSigma(const TransformEstimate& estimate, const SE3d& reference) {
  const Eigen::Vector3d phi =
      LogQuaternion(estimate.T.rotation().conjugate() * reference.rotation()) * kRadToDeg;
  const Eigen::Vector3d dp = (reference.translation() - estimate.T.translation()) * 1e3;
  for (int k = 0; k < 3; ++k) {
    EXPECT_LT(std::abs(phi[k]), 3 * estimate.rotation_sigma_deg[k]) << "axis " << k;
    EXPECT_LT(std::abs(dp[k]), 3 * estimate.translation_sigma_mm[k]) << "axis " << k;
  }
}

TEST(HandEyeRealData, VispFrankaEyeInHand) {
  DUALSPEC_REQUIRE_SHARED_DATA("handeye_visp_franka/data-eye-in-hand");
  const HandEyeInput input = VispEyeInHandInput(shared_data_dir);
  // The robot's absolute accuracy (not its repeatability) and the factory intrinsics without
  // distortion limit this set: ViSP reports residuals of 0.46 deg / 5.4 mm.
  HandEyeOptions options;
  options.robot_rotation_sigma_deg = 0.1;
  options.robot_translation_sigma_mm = 1.0;
  const HandEyeResult r = SolveHandEye(input, options);
  EXPECT_EQ(r.num_poses_used, 8);
  const SE3d eMc = VispReferenceEMc();
  Report("ViSP eye-in-hand T_E_C0", r.camera0.T, eMc, r);
  Report("  closed form AX=XB (Park-Martin)", r.X_park, eMc, r);
  Report("  closed form AX=ZB (Shah)", r.X_shah, eMc, r);
  const auto [angle, distance] = PoseDistance(r.camera0.T, eMc);
  EXPECT_LT(angle * kRadToDeg, 0.46);
  EXPECT_LT(distance * 1e3, 5.4);
}

TEST(HandEyeRealData, VispFrankaEyeInHandWithTheRobotSigmasEstimated) {
  // What `dualspec handeye` does without robot sigma flags: start from the defaults (0.02 deg /
  // 0.1 mm, far tighter than this arm) and estimate them. Held there, the solution was 3.1 deg /
  // 5.6 mm off with a 1-sigma of 0.33 deg / 0.9 mm.
  DUALSPEC_REQUIRE_SHARED_DATA("handeye_visp_franka/data-eye-in-hand");
  const HandEyeInput input = VispEyeInHandInput(shared_data_dir);
  const SE3d eMc = VispReferenceEMc();
  const HandEyeResult r =
      SolveWithRobotSigmasEstimated(input, eMc, "ViSP eye-in-hand T_E_C0, robot sigmas estimated");
  EXPECT_TRUE(r.robot_sigmas_estimated);
  const auto [angle, distance] = PoseDistance(r.camera0.T, eMc);
  EXPECT_LT(angle * kRadToDeg, 0.46);
  EXPECT_LT(distance * 1e3, 5.4);
  ExpectWithinThreeSigma(r.camera0, eMc);
  // Converged: the estimated sigmas explain the robot corrections.
  EXPECT_NEAR(r.robot_variance_factor[0], 1.0, 0.05);
  EXPECT_NEAR(r.robot_variance_factor[1], 1.0, 0.05);
}

TEST(HandEyeRealData, VispFrankaEyeInHandWarnsOfRobotSigmasTooTight) {
  DUALSPEC_REQUIRE_SHARED_DATA("handeye_visp_franka/data-eye-in-hand");
  const HandEyeInput input = VispEyeInHandInput(shared_data_dir);
  const HandEyeResult r = SolveHandEye(input, HandEyeOptions{});  // 0.02 deg / 0.1 mm, held
  EXPECT_FALSE(r.robot_sigmas_estimated);
  EXPECT_GT(std::max(r.robot_variance_factor[0], r.robot_variance_factor[1]), 3.0);
  bool warned = false;
  for (const std::string& w : r.warnings)
    warned |= w.find("the robot is less accurate than that") != std::string::npos;
  EXPECT_TRUE(warned);
}

#ifdef DUALSPEC_HAVE_ARUCO
HandEyeInput VispEyeToHandInput(const fs::path& data) {
  const cv::Ptr<cv::aruco::Dictionary> dictionary =
      cv::aruco::getPredefinedDictionary(cv::aruco::DICT_APRILTAG_36h11);
  cv::Ptr<cv::aruco::DetectorParameters> parameters = cv::aruco::DetectorParameters::create();
  parameters->cornerRefinementMethod = cv::aruco::CORNER_REFINE_APRILTAG;
  // Tag frame K: centre of the tag, x right, y down (as OpenCV orders the corners: top-left,
  // top-right, bottom-right, bottom-left), z into the tag.
  const double h = 0.048 / 2;
  const std::vector<Eigen::Vector3d> corners_K = {{-h, -h, 0}, {h, -h, 0}, {h, h, 0}, {-h, h, 0}};
  HandEyeInput input;
  input.setup = HandEyeSetup::kEyeToHand;
  input.rig = FrankaCameraCalibratedForEyeToHand();
  input.robot_poses = RobotPoses(data);
  for (int i = 1; i <= 8; ++i) {
    const std::string stem = "franka_image-" + std::to_string(i);
    const cv::Mat image = cv::imread((data / (stem + ".png")).string(), cv::IMREAD_GRAYSCALE);
    EXPECT_FALSE(image.empty()) << stem;
    std::vector<std::vector<cv::Point2f>> corners;
    std::vector<int> ids;
    if (!image.empty()) cv::aruco::detectMarkers(image, dictionary, corners, ids, parameters);
    EXPECT_EQ(ids.size(), 1u) << stem;
    if (ids.size() != 1u) continue;
    HandEyeView view;
    view.stem = stem;
    for (int k = 0; k < 4; ++k) {
      view.points_K.push_back(corners_K[k]);
      view.pixels.emplace_back(corners[0][k].x, corners[0][k].y);
    }
    input.views.push_back(view);
  }
  return input;
}

/// Reference rMc (= T_B_C0) from ViSP's tutorial; stated accuracy 0.51 deg / 2.35 mm.
SE3d VispReferenceRMc() {
  Eigen::Matrix<double, 6, 1> ref;
  ref << 0.9540358034, -0.05123574465, 0.4762201018, -1.104108108, -1.112745553, 1.289540899;
  return FromVispPose(ref);
}

TEST(HandEyeRealData, VispFrankaEyeToHandAprilTag) {
  DUALSPEC_REQUIRE_SHARED_DATA("handeye_visp_franka/data-eye-to-hand");
  const HandEyeInput input = VispEyeToHandInput(shared_data_dir);
  ASSERT_EQ(input.views.size(), 8u);
  HandEyeOptions options;
  options.robot_rotation_sigma_deg = 0.1;
  options.robot_translation_sigma_mm = 1.0;
  const HandEyeResult r = SolveHandEye(input, options);
  EXPECT_EQ(r.num_poses_used, 8);
  const SE3d rMc = VispReferenceRMc();
  Report("ViSP eye-to-hand T_B_C0 (AprilTag, aruco)", r.camera0.T, rMc, r);
  Report("  closed form AX=XB (Park-Martin)", r.X_park, rMc, r);
  Report("  closed form AX=ZB (Shah)", r.X_shah, rMc, r);
  // With the intrinsics the reference was computed with, both are within the stated accuracy
  // (measured 0.15 deg / 0.65 mm; with the set's factory camera file, no distortion, the rotation
  // was 0.64 deg off).
  const auto [angle, distance] = PoseDistance(r.camera0.T, rMc);
  EXPECT_LT(angle * kRadToDeg, 0.51);
  EXPECT_LT(distance * 1e3, 2.35);
}

TEST(HandEyeRealData, VispFrankaEyeToHandWithTheRobotSigmasEstimated) {
  DUALSPEC_REQUIRE_SHARED_DATA("handeye_visp_franka/data-eye-to-hand");
  const HandEyeInput input = VispEyeToHandInput(shared_data_dir);
  ASSERT_EQ(input.views.size(), 8u);
  const SE3d rMc = VispReferenceRMc();
  const HandEyeResult r =
      SolveWithRobotSigmasEstimated(input, rMc, "ViSP eye-to-hand T_B_C0, robot sigmas estimated");
  const auto [angle, distance] = PoseDistance(r.camera0.T, rMc);
  EXPECT_LT(angle * kRadToDeg, 0.51);
  EXPECT_LT(distance * 1e3, 2.35);
  ExpectWithinThreeSigma(r.camera0, rMc);
}
#endif

}  // namespace
}  // namespace dualspec::calib
