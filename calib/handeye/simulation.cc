#include "calib/handeye/simulation.h"

#include <stdexcept>

#include "estimation/io/handeye.h"
#include "estimation/io/robot_poses.h"
#include "estimation/models/geometry/angles.h"

namespace dualspec::calib {
namespace {}  // namespace

HandEyeSimulation DefaultHandEyeSimulation(HandEyeSetup setup, int num_poses, uint64_t seed,
                                           int thermal_width) {
  HandEyeSimulation sim;
  sim.setup = setup;
  sim.set.rig = DefaultSimulationRig(thermal_width);
  sim.set.board = CheckerboardSpec{9, 6, 0.04};
  sim.set.sensors = {DefaultVisibleSensor()};
  if (thermal_width > 0) sim.set.sensors.push_back(DefaultThermalSensor());
  sim.set.num_pairs = num_poses;
  sim.set.seed = seed;
  sim.set.poses.max_tilt_deg = 40.0;
  sim.set.poses.max_roll_deg = 90.0;
  if (setup == HandEyeSetup::kEyeInHand) {
    // T_E_C0: camera ~7 cm off the flange axis, looking along the flange's z, turned 90 deg.
    sim.X = SE3d(ExpQuaternion(Eigen::Vector3d(0.02, -0.015, 1.57)),
                 Eigen::Vector3d(0.058, -0.034, 0.042));
    // T_B_K: board on the table 0.5 m in front of the base, facing up (z_K down into the table).
    sim.Z = SE3d(ExpQuaternion(Eigen::Vector3d(kPi, 0.0, 0.0)), Eigen::Vector3d(0.5, -0.1, 0.02));
  } else {
    // T_B_C0: the rig 1 m in front of the base, 0.5 m up, looking back at the robot.
    const Eigen::Matrix3d R_B_C0 =
        (Eigen::Matrix3d() << 0, 0, -1, 1, 0, 0, 0, -1, 0).finished();  // z_C0 = -x_B
    sim.X = SE3d(Eigen::Matrix3d(ProjectToSO3(R_B_C0 * ExpSO3(Eigen::Vector3d(0.05, -0.1, 0.03)))),
                 Eigen::Vector3d(1.0, 0.05, 0.5));
    // T_E_K: board 5.5 cm off the flange, its face along the flange axis.
    sim.Z =
        SE3d(ExpQuaternion(Eigen::Vector3d(0.0, 0.1, 1.2)), Eigen::Vector3d(-0.09, -0.06, 0.055));
  }
  return sim;
}

std::vector<SimulatedHandEyePose> SampleHandEyePoses(const HandEyeSimulation& sim) {
  if (!(sim.robot_rotation_sigma_deg >= 0) || !(sim.robot_translation_sigma_mm >= 0))
    throw std::invalid_argument("robot noise sigmas must be >= 0");
  const std::vector<SimulatedView> views = SampleViews(sim.set);
  std::seed_seq seq{static_cast<uint64_t>(sim.set.seed), uint64_t{0x70b0}};
  std::mt19937_64 rng(seq);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<SimulatedHandEyePose> poses;
  for (const SimulatedView& view : views) {
    SimulatedHandEyePose pose;
    pose.stem = view.stem;
    pose.T_C0_K = view.T_C0_K;
    pose.corners = view.corners;
    // Eye-in-hand: T_B_E = T_B_K T_K_C0 T_C0_E; eye-to-hand: T_B_E = T_B_C0 T_C0_K T_K_E.
    pose.T_B_E_true = sim.setup == HandEyeSetup::kEyeInHand
                          ? sim.Z * view.T_C0_K.inverse() * sim.X.inverse()
                          : sim.X * view.T_C0_K * sim.Z.inverse();
    Eigen::Vector3d n, m;
    for (int k = 0; k < 3; ++k) n[k] = gauss(rng) * sim.robot_rotation_sigma_deg * kDegToRad;
    for (int k = 0; k < 3; ++k) m[k] = gauss(rng) * sim.robot_translation_sigma_mm * 1e-3;
    pose.T_B_E_reported = SE3d(pose.T_B_E_true.rotation() * ExpQuaternion(n),
                               Eigen::Vector3d(pose.T_B_E_true.translation() + m));
    poses.push_back(std::move(pose));
  }
  return poses;
}

HandEyeInput SyntheticHandEyeInput(const HandEyeSimulation& sim,
                                   const std::vector<SimulatedHandEyePose>& poses,
                                   double pixel_sigma, std::mt19937_64* rng) {
  HandEyeInput input;
  input.setup = sim.setup;
  input.rig = sim.set.rig;
  std::normal_distribution<double> gauss(0.0, pixel_sigma);
  const std::vector<Eigen::Vector3d> corners_K = sim.set.board.CornersInBoard();
  for (const SimulatedHandEyePose& pose : poses) {
    input.robot_poses.push_back({pose.stem, pose.T_B_E_reported});
    for (size_t c = 0; c < pose.corners.size(); ++c) {
      HandEyeView view;
      view.stem = pose.stem;
      view.camera = static_cast<int>(c);
      for (size_t k = 0; k < pose.corners[c].size(); ++k) {
        const Eigen::Vector2d& px = pose.corners[c][k];
        const CameraIntrinsics& cam = sim.set.rig.cameras[c];
        if (!px.allFinite() || px.x() < 0 || px.y() < 0 || px.x() > cam.width - 1 ||
            px.y() > cam.height - 1)
          continue;
        view.points_K.push_back(corners_K[k]);
        view.pixels.push_back(px + Eigen::Vector2d(gauss(*rng), gauss(*rng)));
      }
      input.views.push_back(std::move(view));
    }
  }
  return input;
}

std::vector<SimulatedHandEyePose> WriteSimulatedHandEyeSet(
    const HandEyeSimulation& sim, const std::filesystem::path& set_dir,
    const std::function<void(int done, int total)>& progress) {
  const std::vector<SimulatedHandEyePose> poses = SampleHandEyePoses(sim);  // validates
  WriteSimulatedCalibrationSet(sim.set, set_dir, progress);
  std::vector<io::RobotPose> reported, truth;
  for (const SimulatedHandEyePose& pose : poses) {
    reported.push_back({pose.stem, pose.T_B_E_reported});
    truth.push_back({pose.stem, pose.T_B_E_true});
  }
  io::WriteRobotPoses(set_dir / "truth" / "robot_poses.csv", truth);
  io::HandEyeCalibration calibration;
  calibration.eye_in_hand = sim.setup == HandEyeSetup::kEyeInHand;
  calibration.camera0.T = sim.X;
  calibration.has_camera1 = sim.set.rig.cameras.size() > 1;
  if (calibration.has_camera1) calibration.camera1.T = sim.X * sim.set.rig.T_Ci_C0[1].inverse();
  calibration.board.T = sim.Z;
  calibration.num_poses = static_cast<int>(poses.size());
  calibration.robot_sigma_rotation_deg = sim.robot_rotation_sigma_deg;
  calibration.robot_sigma_translation_mm = sim.robot_translation_sigma_mm;
  io::WriteHandEye(set_dir / "truth" / "handeye.yaml", calibration);
  // Last: the set is complete for `dualspec handeye` only once its robot poses are there.
  io::WriteRobotPoses(set_dir / "robot_poses.csv", reported);
  return poses;
}

}  // namespace dualspec::calib
