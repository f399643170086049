// A hand-eye input prepared the wrong way (the other setup or inverted poses, millimetres,
// quaternions as x, y, z, w, and their combinations) is refused with a message naming the
// mistake, with loose robot sigmas too; a set with a few bad poses is not; a shuffled set, a wrong
// square size and a wrong T_C1_C0 are refused without blaming the robot file; 3-4 poses never
// crash.
#include "calib/handeye/fit_check.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <string>

#include "calib/handeye/problem.h"
#include "calib/handeye/simulation.h"
#include "estimation/models/geometry/angles.h"

namespace dualspec::calib {
namespace {

HandEyeInput GoodInput(HandEyeSetup setup, int thermal_width) {
  const HandEyeSimulation sim = DefaultHandEyeSimulation(setup, 10, 7, thermal_width);
  std::mt19937_64 rng(3);
  return SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.2, &rng);
}

/// The input as a user who made the reading's mistakes would hand it over (written here from
/// the file's side, independently of ReinterpretHandEyeInput).
HandEyeInput MakeMistakes(const HandEyeInput& good, const HandEyeReading& mistakes) {
  HandEyeInput bad = good;
  for (io::RobotPose& pose : bad.robot_poses) {
    SE3d T = pose.T_B_E;
    if (mistakes.other_setup) T = T.inverse();  // the file holds T_E_B
    Eigen::Vector3d p = T.translation();
    if (mistakes.millimetres) p *= 1000.0;
    Eigen::Quaterniond q = T.rotation();
    // Columns written x, y, z, w under the header q_w, q_x, q_y, q_z.
    if (mistakes.xyzw) q = Eigen::Quaterniond(q.x(), q.y(), q.z(), q.w());
    pose.T_B_E = SE3d(q, p);
  }
  return bad;
}

std::string FitErrorOf(const HandEyeInput& input, const HandEyeOptions& options = {}) {
  try {
    SolveHandEye(input, options);
  } catch (const HandEyeFitError& e) {
    return e.what();
  }
  return "";
}

TEST(HandEyeFitCheck, ReinterpretingUndoesEachMistake) {
  const HandEyeInput good = GoodInput(HandEyeSetup::kEyeInHand, 0);
  for (const HandEyeReading& reading : AlternativeHandEyeReadings()) {
    const HandEyeInput back = ReinterpretHandEyeInput(MakeMistakes(good, reading), reading);
    for (size_t k = 0; k < good.robot_poses.size(); ++k) {
      const SE3d& a = good.robot_poses[k].T_B_E;
      SE3d b = back.robot_poses[k].T_B_E;
      // The other setup is read as the inverse poses under the swapped setup.
      if (reading.other_setup) {
        EXPECT_NE(back.setup, good.setup);
        b = b.inverse();
      }
      EXPECT_LT((a.translation() - b.translation()).norm(), 1e-12);
      EXPECT_GT(std::abs(a.rotation().dot(b.rotation())), 1.0 - 1e-12);
    }
  }
}

TEST(HandEyeFitCheck, EachMistakeIsNamed) {
  for (const HandEyeSetup setup : {HandEyeSetup::kEyeInHand, HandEyeSetup::kEyeToHand}) {
    const HandEyeInput good = GoodInput(setup, 160);
    EXPECT_EQ(FitErrorOf(good), "");
    for (const HandEyeReading& mistakes : AlternativeHandEyeReadings()) {
      SCOPED_TRACE(mistakes.Describe(setup));
      const std::string message = FitErrorOf(MakeMistakes(good, mistakes));
      EXPECT_NE(message.find("does not fit the images"), std::string::npos) << message;
      // The whole of the right diagnosis (so no other combination) is named.
      EXPECT_NE(message.find("It fits ("), std::string::npos) << message;
      EXPECT_NE(message.find(mistakes.Describe(setup) + "."), std::string::npos) << message;
    }
  }
}

TEST(HandEyeFitCheck, TwoBadPosesDoNotTripTheCheck) {
  HandEyeInput input = GoodInput(HandEyeSetup::kEyeInHand, 0);
  std::swap(input.robot_poses[2].T_B_E, input.robot_poses[7].T_B_E);
  EXPECT_EQ(FitErrorOf(input), "");
}

TEST(HandEyeFitCheck, ShuffledPosesAreRefusedWithoutAFalseDiagnosis) {
  HandEyeInput input = GoodInput(HandEyeSetup::kEyeInHand, 0);
  std::vector<SE3d> poses;
  for (const io::RobotPose& p : input.robot_poses) poses.push_back(p.T_B_E);
  std::rotate(poses.begin(), poses.begin() + 3, poses.end());
  for (size_t k = 0; k < poses.size(); ++k) input.robot_poses[k].T_B_E = poses[k];
  const std::string message = FitErrorOf(input);
  EXPECT_NE(message.find("No usual misreading fits"), std::string::npos) << message;
  EXPECT_NE(message.find("stem matches its row"), std::string::npos) << message;
}

TEST(HandEyeFitCheck, OtherCausesAreNotBlamedOnTheRobotFile) {
  // A wrong square size: the camera translations scale, the robot's do not.
  {
    const HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 10, 7, 0);
    std::mt19937_64 rng(3);
    HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.2, &rng);
    for (HandEyeView& view : input.views)
      for (Eigen::Vector3d& p : view.points_K) p *= 2.0;  // board.yaml says 80 mm, it is 40 mm
    const std::string message = FitErrorOf(input);
    EXPECT_NE(message.find("No usual misreading fits"), std::string::npos) << message;
    EXPECT_NE(message.find("square size"), std::string::npos) << message;
  }
  // The camchain's T_C1_C0 3 cm off: the visible views fit, the thermal ones do not.
  {
    HandEyeInput input = GoodInput(HandEyeSetup::kEyeInHand, 160);
    input.rig.T_Ci_C0[1] =
        SE3d(input.rig.T_Ci_C0[1].rotation(),
             Eigen::Vector3d(input.rig.T_Ci_C0[1].translation() + Eigen::Vector3d(0.03, 0, 0)));
    const std::string message = FitErrorOf(input);
    EXPECT_NE(message.find("the thermal views do not fit"), std::string::npos) << message;
    EXPECT_NE(message.find("--handeye_refine_extrinsic"), std::string::npos) << message;
  }
}

TEST(HandEyeFitCheck, AThermalCameraThatSeesNothingThroughTSC1C0IsRefused) {
  // T_C1_C0 in millimetres, or turned by half a turn: no thermal corner projects at the start.
  // The thermal views must not drop out silently (T_H_C1 would be X T_C1_C0^-1 of the wrong one).
  const HandEyeInput good = GoodInput(HandEyeSetup::kEyeInHand, 160);
  const SE3d& T = good.rig.T_Ci_C0[1];
  const SE3d millimetres(T.rotation(), T.translation() * 1000.0);
  const SE3d turned(
      Eigen::Quaterniond(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitY())) * T.rotation(),
      T.translation());
  for (const SE3d& wrong : {millimetres, turned}) {
    HandEyeInput input = good;
    input.rig.T_Ci_C0[1] = wrong;
    const std::string message = FitErrorOf(input);
    EXPECT_NE(message.find("thermal"), std::string::npos) << message;
    EXPECT_NE(message.find("T_C1_C0"), std::string::npos) << message;
    EXPECT_NE(message.find("--handeye_thermal=false"), std::string::npos) << message;
  }
}

TEST(HandEyeFitCheck, AThermalFitFarWorseThanTheVisibleOneIsWarnedAbout) {
  // T_C1_C0 1 cm off: within the 5 px limit, but the thermal views fit ten times worse than the
  // visible ones (0.2 px corners here), and T_H_C1 is off by about that centimetre.
  const HandEyeInput good = GoodInput(HandEyeSetup::kEyeInHand, 160);
  const auto thermal_warning = [](const HandEyeResult& r) {
    return std::any_of(r.warnings.begin(), r.warnings.end(), [](const std::string& w) {
      return w.find("the thermal views fit to") != std::string::npos;
    });
  };
  EXPECT_FALSE(thermal_warning(SolveHandEye(good, {})));
  HandEyeInput input = good;
  const SE3d& T = good.rig.T_Ci_C0[1];
  input.rig.T_Ci_C0[1] = SE3d(T.rotation(), T.translation() + Eigen::Vector3d(0.01, 0, 0));
  const HandEyeResult r = SolveHandEye(input, {});
  EXPECT_GT(r.rms_px[1], 10.0 * r.rms_px[0]);
  EXPECT_TRUE(thermal_warning(r));
}

// The thermal view of one stem replaced by another stem's (a misnamed file): the robust loss's
// business, not the camchain's.
void ReplaceThermalView(HandEyeInput* input, int victim, int donor) {
  std::vector<HandEyeView*> thermal;
  for (HandEyeView& v : input->views)
    if (v.camera == 1) thermal.push_back(&v);
  ASSERT_GT(static_cast<int>(thermal.size()), std::max(victim, donor));
  thermal[victim]->pixels = thermal[donor]->pixels;
  thermal[victim]->points_K = thermal[donor]->points_K;
}

// Only the first `count` thermal views stay (the visible ones all do).
void KeepThermalViews(HandEyeInput* input, int count) {
  int kept = 0;
  input->views.erase(
      std::remove_if(input->views.begin(), input->views.end(),
                     [&](const HandEyeView& v) { return v.camera == 1 && ++kept > count; }),
      input->views.end());
}

TEST(HandEyeFitCheck, OneBadThermalViewBlamesNeitherTheCamchainNorTheSolve) {
  const HandEyeInput good = GoodInput(HandEyeSetup::kEyeInHand, 160);
  const auto blames_camchain = [](const HandEyeResult& r) {
    return std::any_of(r.warnings.begin(), r.warnings.end(), [](const std::string& w) {
      return w.find("T_C1_C0 or thermal intrinsics") != std::string::npos;
    });
  };
  HandEyeInput input = good;
  ReplaceThermalView(&input, 1, 7);
  EXPECT_EQ(FitErrorOf(input), "");
  EXPECT_FALSE(blames_camchain(SolveHandEye(input, {})));
  // Two thermal views, one of them bad: too few to judge the thermal camera on its own.
  HandEyeInput two = good;
  KeepThermalViews(&two, 2);
  ReplaceThermalView(&two, 1, 0);
  EXPECT_EQ(FitErrorOf(two), "");
}

TEST(HandEyeFitCheck, WithTheCheckOffAWrongTC1C0IsStillWarnedAbout) {
  // --handeye_max_rms_px 0 writes the solution, but says what is wrong with it: turned by half a
  // turn no thermal corner projects; in millimetres they do, and the solve fits nothing.
  const HandEyeInput good = GoodInput(HandEyeSetup::kEyeInHand, 160);
  const SE3d& T = good.rig.T_Ci_C0[1];
  HandEyeOptions off;
  off.max_median_view_rms_px = 0.0;
  const auto warned = [](const HandEyeResult& r, const std::string& what) {
    return std::any_of(r.warnings.begin(), r.warnings.end(),
                       [&what](const std::string& w) { return w.find(what) != std::string::npos; });
  };
  HandEyeInput turned = good;
  turned.rig.T_Ci_C0[1] =
      SE3d(Eigen::Quaterniond(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitY())) * T.rotation(),
           T.translation());
  const HandEyeResult r_turned = SolveHandEye(turned, off);
  EXPECT_FALSE(r_turned.thermal_used);
  EXPECT_TRUE(warned(r_turned, "none of the 10 thermal views"));
  HandEyeInput millimetres = good;
  millimetres.rig.T_Ci_C0[1] = SE3d(T.rotation(), T.translation() * 1000.0);
  EXPECT_TRUE(warned(SolveHandEye(millimetres, off), "does not fit the images"));
  EXPECT_FALSE(warned(SolveHandEye(good, off), "does not fit the images"));
  // Only the thermal views off (T_C1_C0 3 cm off, 4 thermal views of 14, so the median of all
  // views is a visible one that fits): still what the default check refuses, so warned.
  HandEyeInput few = good;
  few.rig.T_Ci_C0[1] = SE3d(T.rotation(), T.translation() + Eigen::Vector3d(0.03, 0, 0));
  KeepThermalViews(&few, 4);
  EXPECT_NE(FitErrorOf(few).find("the median thermal view is off by"), std::string::npos)
      << FitErrorOf(few);
  EXPECT_TRUE(warned(SolveHandEye(few, off), "median thermal view"));
}

TEST(HandEyeFitCheck, LooseRobotSigmasDoNotHideAMisreading) {
  // With loose robot sigmas the solver moves the poses instead of the pixels.
  const HandEyeInput bad =
      MakeMistakes(GoodInput(HandEyeSetup::kEyeInHand, 0), {true, false, false});
  HandEyeOptions loose;
  loose.robot_rotation_sigma_deg = 0.1;
  loose.robot_translation_sigma_mm = 1.0;
  const std::string message = FitErrorOf(bad, loose);
  EXPECT_NE(message.find("does not fit the images"), std::string::npos) << message;
  EXPECT_NE(message.find("the setup is eye_to_hand"), std::string::npos) << message;
}

TEST(HandEyeFitCheck, FewPosesGiveAnErrorOrAWarningNeverACrash) {
  for (int poses : {3, 4}) {
    for (uint64_t seed : {5, 6, 7}) {
      SCOPED_TRACE(std::to_string(poses) + " poses, seed " + std::to_string(seed));
      const HandEyeSimulation sim =
          DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, poses, seed, 0);
      std::mt19937_64 rng(seed);
      const HandEyeInput good = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.2, &rng);
      for (const HandEyeReading& mistakes : AlternativeHandEyeReadings()) {
        try {
          const HandEyeResult result = SolveHandEye(MakeMistakes(good, mistakes), {});
          // Accepted: only where so few poses cannot tell, and then said.
          bool warned = false;
          for (const std::string& w : result.warnings)
            warned = warned || w.find("poses: a wrong --setup") != std::string::npos;
          EXPECT_TRUE(warned);
        } catch (const HandEyeInputError&) {
          // refused with a message: fine
        }
      }
    }
  }
}

TEST(HandEyeFitCheck, ZeroLimitWritesTheSolutionAnyway) {
  const HandEyeInput bad =
      MakeMistakes(GoodInput(HandEyeSetup::kEyeInHand, 0), {false, true, false});
  HandEyeOptions options;
  options.max_median_view_rms_px = 0.0;
  EXPECT_NO_THROW({
    const HandEyeResult result = SolveHandEye(bad, options);
    EXPECT_GT(result.rms_px[0], 5.0);
  });
}

}  // namespace
}  // namespace dualspec::calib
