// Simulated hand-eye sets (docs/handeye.md): a camera rig on a robot flange (eye-in-hand) or a
// fixed rig watching a board on the flange (eye-to-hand). Board views are sampled like
// simulate-calib's (SampleViews: distance, tilt, roll, in view of every camera), the robot poses
// follow from the true hand-eye transforms, and the robot reports them with noise. Used by the
// tests (synthetic corner observations, fast) and by `dualspec simulate-handeye` (rendered images).
#pragma once

#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "calib/handeye/problem.h"
#include "calib/render/board_renderer.h"

namespace dualspec::calib {

struct HandEyeSimulation {
  HandEyeSetup setup = HandEyeSetup::kEyeInHand;
  /// Rig, board, sensors and board-view distribution; set.num_pairs is the number of poses.
  CalibrationSetSimulation set;
  /// Truth: X = T_H_C0 (T_E_C0 or T_B_C0) and Z = T_W_K (T_B_K or T_E_K).
  SE3d X;
  SE3d Z;
  /// Noise of the robot's reports: R = R_true Exp(n), p = p_true + m, n, m isotropic Gaussian.
  double robot_rotation_sigma_deg = 0.02;
  double robot_translation_sigma_mm = 0.1;
};

/// A realistic default: the built-in rig (640x480 visible; thermal of thermal_width, 0 = none)
/// with a 9x6 board of 40 mm squares. Eye-in-hand: the rig 6-8 cm off the flange, turned about
/// 90 degrees about z (like a flange-mounted camera), the board on the table in front of the robot
/// base. Eye-to-hand: the rig ~1 m from the base looking back at it, the board 5-6 cm off the
/// flange.
HandEyeSimulation DefaultHandEyeSimulation(HandEyeSetup setup, int num_poses, uint64_t seed,
                                           int thermal_width = 160);

struct SimulatedHandEyePose {
  std::string stem;
  SE3d T_C0_K;
  SE3d T_B_E_true;
  SE3d T_B_E_reported;
  std::vector<std::vector<Eigen::Vector2d>> corners;  ///< per camera, exact projections
};

/// Poses (deterministic in the seed; the robot noise has its own stream).
std::vector<SimulatedHandEyePose> SampleHandEyePoses(const HandEyeSimulation& simulation);

/// The hand-eye input of the sampled poses with synthetic corner observations: the exact
/// projections plus Gaussian noise of pixel_sigma per axis (no rendering, no detection).
HandEyeInput SyntheticHandEyeInput(const HandEyeSimulation& simulation,
                                   const std::vector<SimulatedHandEyePose>& poses,
                                   double pixel_sigma, std::mt19937_64* rng);

/// Renders the set (WriteSimulatedCalibrationSet: SET/visible, SET/thermal, SET/board.yaml,
/// SET/truth/{camchain.yaml,poses.csv,corners.csv,views.csv}) and writes SET/robot_poses.csv
/// (reported), SET/truth/robot_poses.csv (true) and SET/truth/handeye.yaml (true transforms).
/// std::invalid_argument for invalid options.
std::vector<SimulatedHandEyePose> WriteSimulatedHandEyeSet(
    const HandEyeSimulation& simulation, const std::filesystem::path& set_dir,
    const std::function<void(int done, int total)>& progress = {});

}  // namespace dualspec::calib
