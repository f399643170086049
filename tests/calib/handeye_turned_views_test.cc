// Symmetric boards in hand-eye (calib/handeye/turned_views.h): views whose corners were numbered
// from the other end are found from the robot motion alone and turned back, so that SolveHandEye
// gives the same answer as with consistent numbering.
#include "calib/handeye/turned_views.h"
#include "estimation/models/geometry/angles.h"

#include <gtest/gtest.h>

#include <random>
#include <set>

#include "calib/handeye/problem.h"
#include "calib/handeye/simulation.h"

namespace dualspec::calib {
namespace {

HandEyeSimulation SymmetricBoardSimulation(HandEyeSetup setup, int thermal_width, uint64_t seed) {
  HandEyeSimulation sim = DefaultHandEyeSimulation(setup, 20, seed, thermal_width);
  sim.set.board = CheckerboardSpec{8, 6, 0.04};  // 8 + 6 even: looks the same turned by 180 deg
  return sim;
}

// Renumbers the corners of every view in `turn` from the other end, as a detector may.
void TurnViews(const std::set<int>& turn, const SE3d& F, HandEyeInput* input) {
  for (int v : turn)
    for (Eigen::Vector3d& p : input->views[v].points_K) p = F * p;
}

TEST(HalfTurnAboutBoardCentre, MapsTheCornerLatticeOntoItselfAndIsAnInvolution) {
  for (const CheckerboardSpec& board :
       {CheckerboardSpec{8, 6, 0.04}, CheckerboardSpec{9, 6, 0.03}}) {
    const SE3d F = HalfTurnAboutBoardCentre(BoardCentre(board));
    EXPECT_LT(PoseDistance(F * F, SE3d()).second, 1e-15);
    // Corner (c, r) lands on (cols - 1 - c, rows - 1 - r).
    for (int r = 0; r < board.rows; ++r) {
      for (int c = 0; c < board.cols; ++c) {
        const Eigen::Vector3d turned = F * board.CornerInBoard(c, r);
        EXPECT_LT((turned - board.CornerInBoard(board.cols - 1 - c, board.rows - 1 - r)).norm(),
                  1e-12);
      }
    }
  }
}

TEST(FindTurnedViews, FindsExactlyTheTurnedViewsFromTheRobotMotion) {
  for (HandEyeSetup setup : {HandEyeSetup::kEyeInHand, HandEyeSetup::kEyeToHand}) {
    for (uint64_t seed = 1; seed <= 5; ++seed) {
      const HandEyeSimulation sim = SymmetricBoardSimulation(setup, 0, seed);
      const SE3d F = HalfTurnAboutBoardCentre(BoardCentre(sim.set.board));
      const std::vector<SimulatedHandEyePose> poses = SampleHandEyePoses(sim);
      std::mt19937_64 rng(seed);
      std::vector<SE3d> T_W_H, T_C0_K;
      std::vector<bool> truth;
      for (const SimulatedHandEyePose& p : poses) {
        const bool turn = std::bernoulli_distribution(0.35)(rng);
        T_W_H.push_back(setup == HandEyeSetup::kEyeInHand ? p.T_B_E_reported
                                                          : p.T_B_E_reported.inverse());
        // The board pose PnP finds with the renumbered corners: T_C_K F.
        T_C0_K.push_back(turn ? p.T_C0_K * F : p.T_C0_K);
        truth.push_back(turn);
      }
      const TurnedViews found = FindTurnedViews(T_W_H, T_C0_K, F);
      // Up to the global choice, which keeps the majority's order.
      std::vector<bool> expected = truth;
      if (2 * std::count(truth.begin(), truth.end(), true) > static_cast<int>(truth.size()))
        expected.flip();
      EXPECT_EQ(found.turned, expected) << ToString(setup) << " seed " << seed;
      EXPECT_EQ(found.num_undecided, 0);
      // Every view is decided by a wide margin: its wrong order mismatches most pairs.
      for (double m : found.margin) EXPECT_GT(m, 100.0);
    }
  }
}

// Views that cannot turn (a board told apart by its colours in the visible camera) fix the choice;
// only the others are turned, even when they are the majority.
TEST(FindTurnedViews, ViewsThatCannotTurnFixTheChoice) {
  const HandEyeSimulation sim = SymmetricBoardSimulation(HandEyeSetup::kEyeInHand, 0, 2);
  const SE3d F = HalfTurnAboutBoardCentre(BoardCentre(sim.set.board));
  std::vector<SE3d> T_W_H, T_C0_K;
  std::vector<bool> may_turn, truth;
  int v = 0;
  for (const SimulatedHandEyePose& p : SampleHandEyePoses(sim)) {
    const bool fixed = v++ % 4 == 0;  // a quarter of the views keep their order
    T_W_H.push_back(p.T_B_E_reported);
    T_C0_K.push_back(fixed ? p.T_C0_K : p.T_C0_K * F);  // every other view turned
    may_turn.push_back(!fixed);
    truth.push_back(!fixed);
  }
  const TurnedViews found = FindTurnedViews(T_W_H, T_C0_K, F, may_turn);
  EXPECT_EQ(found.turned, truth);
  EXPECT_EQ(found.num_undecided, 0);
  // Without the mask the majority's order wins: the turned ones are kept, the others turned.
  const TurnedViews unmasked = FindTurnedViews(T_W_H, T_C0_K, F);
  for (size_t i = 0; i < truth.size(); ++i) EXPECT_NE(unmasked.turned[i], truth[i]);
}

TEST(FindTurnedViews, TooFewViewsTurnNothing) {
  const SE3d F = HalfTurnAboutBoardCentre(Eigen::Vector3d(0.14, 0.1, 0.0));
  EXPECT_TRUE(FindTurnedViews({}, {}, F).turned.empty());
  const TurnedViews one = FindTurnedViews({SE3d()}, {SE3d()}, F);
  ASSERT_EQ(one.turned.size(), 1u);
  EXPECT_FALSE(one.turned[0]);
  // Beyond kMaxViews the pair table is not built: nothing turned, and said so.
  const std::vector<SE3d> many(kMaxViews + 1);
  const TurnedViews too_many = FindTurnedViews(many, many, F);
  EXPECT_TRUE(too_many.too_many_views);
  EXPECT_EQ(too_many.num_turned, 0);
}

// End to end, both cameras (each image numbered on its own) and both setups: with the board
// marked symmetric, the turned views are turned back and the solution is the one of the
// consistently numbered set; without, the solution is wrong.
TEST(SolveHandEye, TurnsBackTheViewsOfASymmetricBoard) {
  for (HandEyeSetup setup : {HandEyeSetup::kEyeInHand, HandEyeSetup::kEyeToHand}) {
    SCOPED_TRACE(ToString(setup));
    const HandEyeSimulation sim = SymmetricBoardSimulation(setup, 160, 3);
    const Eigen::Vector3d centre = BoardCentre(sim.set.board);
    const SE3d F = HalfTurnAboutBoardCentre(centre);
    std::mt19937_64 rng(4);
    HandEyeInput consistent = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
    for (HandEyeView& view : consistent.views) view.may_be_turned = true;  // as detected
    const HandEyeResult reference = SolveHandEye(consistent, {});

    std::set<int> turn;
    std::mt19937_64 pick(9);
    for (size_t v = 0; v < consistent.views.size(); ++v)
      if (std::bernoulli_distribution(0.3)(pick)) turn.insert(static_cast<int>(v));
    ASSERT_GE(turn.size(), 5u);
    HandEyeInput renumbered = consistent;
    TurnViews(turn, F, &renumbered);
    renumbered.board_centre_K = centre;
    const HandEyeResult r = SolveHandEye(renumbered, {});
    EXPECT_EQ(r.num_turned_views, static_cast<int>(turn.size()));
    for (size_t v = 0; v < r.views.size(); ++v)
      EXPECT_EQ(r.views[v].turned_180, turn.count(static_cast<int>(v)) == 1) << "view " << v;
    const auto [rotation, translation] = PoseDistance(r.camera0.T, reference.camera0.T);
    EXPECT_LT(rotation, 1e-6 * kDegToRad);
    EXPECT_LT(translation, 1e-9);
    EXPECT_NEAR(r.rms_px[0], reference.rms_px[0], 1e-9);
    ASSERT_FALSE(r.warnings.empty());

    // Not told the board is symmetric: the renumbered views cannot be fitted.
    renumbered.board_centre_K.reset();
    bool wrong = true;
    try {
      const HandEyeResult blind = SolveHandEye(renumbered, {});
      wrong = blind.rms_px[0] > 10.0 * reference.rms_px[0] ||
              PoseDistance(blind.camera0.T, sim.X).first > 1.0 * kDegToRad;
    } catch (const HandEyeInputError&) {
      // also an acceptable outcome: refused
    }
    EXPECT_TRUE(wrong);
  }
}

// A 9x6 board (colours tell its order) whose thermal detections rest on a wrongly assumed
// polarity: every thermal view is turned; only those may turn, and all are turned back.
TEST(SolveHandEye, TurnsBackThermalViewsOfAWronglyAssumedPolarity) {
  HandEyeSimulation sim = DefaultHandEyeSimulation(HandEyeSetup::kEyeInHand, 20, 6, 160);
  const SE3d F = HalfTurnAboutBoardCentre(BoardCentre(sim.set.board));
  std::mt19937_64 rng(7);
  HandEyeInput input = SyntheticHandEyeInput(sim, SampleHandEyePoses(sim), 0.15, &rng);
  const HandEyeResult reference = SolveHandEye(input, {});
  int thermal = 0;
  for (HandEyeView& view : input.views) {
    if (view.camera != 1) continue;
    view.may_be_turned = true;
    for (Eigen::Vector3d& p : view.points_K) p = F * p;
    ++thermal;
  }
  ASSERT_GE(thermal, 10);
  input.board_centre_K = BoardCentre(sim.set.board);
  const HandEyeResult r = SolveHandEye(input, {});
  EXPECT_EQ(r.num_turned_views, thermal);
  EXPECT_LT(PoseDistance(r.camera0.T, reference.camera0.T).second, 1e-9);
  EXPECT_NEAR(r.rms_px[1], reference.rms_px[1], 1e-9);
}

}  // namespace
}  // namespace dualspec::calib
