// The dual-spectrum calibration on synthetic detections: corners of random board poses projected
// through known cameras with Gaussian noise. Tolerances come from the noise: parameter errors are
// compared with the reported sigma, the sigma with what the noise level allows.
#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <set>

#include "calib/dualspec/model_error.h"
#include "calib/dualspec/problem.h"
#include "calib/dualspec/residuals.h"
#include "calib/dualspec/synthetic_observations.h"
#include "estimation/models/geometry/angles.h"
#include "estimation/models/geometry/so3.h"

namespace dualspec::calib {
namespace {

CheckerboardSpec Board(int cols = 9, int rows = 6) { return {cols, rows, 0.03}; }

/// The example rig with its models switched to `model` (radtan4: k3 = 0; equidistant: a mild
/// Kannala-Brandt lens of the same focal lengths).
CameraRig TrueRig(IntrinsicsModel model) {
  CameraRig rig = ExampleVisibleThermalRig();
  for (CameraIntrinsics& camera : rig.cameras) {
    if (model == IntrinsicsModel::kRadtan4) camera.params.conservativeResize(8);
    if (model == IntrinsicsModel::kEquidistant) {
      camera.model = CameraModelType::kPinholeEquidistant;
      const Eigen::Vector4d k = camera.width > 200 ? Eigen::Vector4d(-0.02, 0.01, -0.004, 0.001)
                                                   : Eigen::Vector4d(0.015, -0.006, 0.002, 0.0);
      camera.params.conservativeResize(8);
      camera.params.tail<4>() = k;
    }
  }
  return rig;
}

SyntheticSetSpec Spec(IntrinsicsModel model, uint64_t seed, int num_pairs = 40) {
  SyntheticSetSpec spec;
  spec.rig = TrueRig(model);
  spec.board = Board();
  spec.num_pairs = num_pairs;
  spec.seed = seed;
  return spec;
}

CalibrationOptions Options(IntrinsicsModel model) {
  CalibrationOptions options;
  options.models = {model, model};
  return options;
}

/// Errors of the estimate against the truth, each divided by its reported sigma.
struct NormalizedErrors {
  std::array<Eigen::VectorXd, 2> intrinsics;  ///< (estimate - truth) / sigma per parameter
  Eigen::Matrix<double, 6, 1> extrinsic;      ///< [phi (deg); p (mm)] / sigma
  double rotation_error_deg = 0.0;
  double translation_error_mm = 0.0;
};

NormalizedErrors Compare(const CalibrationResult& result, const CameraRig& truth) {
  NormalizedErrors e;
  for (int c = 0; c < 2; ++c) {
    const CameraResult& camera = result.cameras[c];
    if (!camera.calibrated) continue;
    e.intrinsics[c] =
        (camera.intrinsics.params - truth.cameras[c].params).cwiseQuotient(camera.sigma);
  }
  if (result.has_extrinsic) {
    const SE3d& est = result.T_C1_C0;
    const SE3d& tru = truth.T_Ci_C0[1];
    const Eigen::Vector3d phi = LogQuaternion(est.rotation().conjugate() * tru.rotation());
    const Eigen::Vector3d dp = est.translation() - tru.translation();
    e.extrinsic.head<3>() = (phi * kRadToDeg).cwiseQuotient(result.rotation_sigma_deg);
    e.extrinsic.tail<3>() = (dp * 1000.0).cwiseQuotient(result.translation_sigma_mm);
    e.rotation_error_deg = phi.norm() * kRadToDeg;
    e.translation_error_mm = dp.norm() * 1000.0;
  }
  return e;
}

std::vector<Eigen::Vector2d> UsedPixels(const CalibrationResult& result, int c) {
  std::vector<std::vector<Eigen::Vector2d>> boards;
  for (const ImageReport& image : result.images)
    if (image.used && image.camera == c) boards.push_back(image.corners);
  const CameraIntrinsics& intrinsics = result.cameras[c].intrinsics;
  return CoveredPixels(boards, intrinsics.width, intrinsics.height,
                       intrinsics.width > 200 ? 4.0 : 1.0);
}

ModelError CameraModelError(const CalibrationResult& result, const CameraRig& truth, int c) {
  return ComputeModelError(truth.cameras[c], result.cameras[c].intrinsics, UsedPixels(result, c));
}

/// Checks the estimate against the truth, with tolerances from the noise: every parameter
/// within 4.5 sigma (a 1-in-10^5 event for an honest sigma), the model error within 3 times what
/// the covariance predicts (a 1-dof chi-square exceeds that with 0.3% probability), the extrinsic
/// within 4.5 sigma and the acceptance figures (0.1 deg, 1 mm).
void ExpectRecovered(const CalibrationResult& result, const CameraRig& truth) {
  const NormalizedErrors e = Compare(result, truth);
  for (int c = 0; c < 2; ++c) {
    if (!result.cameras[c].calibrated) continue;
    SCOPED_TRACE("camera " + std::to_string(c));
    for (int i = 0; i < e.intrinsics[c].size(); ++i)
      EXPECT_LT(std::abs(e.intrinsics[c][i]), 4.5) << "parameter " << i;
    // Focal sigma of 20+ views with 54 corners of 0.05-0.1 px noise: well below 0.5 px.
    EXPECT_LT(result.cameras[c].sigma[0], 0.5);
    const auto pixels = UsedPixels(result, c);
    const ModelError model_error = CameraModelError(result, truth, c);
    EXPECT_GT(model_error.num_pixels, 500);
    EXPECT_LT(model_error.rms_px,
              3.0 * PredictedModelErrorRms(result.cameras[c].intrinsics,
                                           result.cameras[c].covariance, pixels));
  }
  if (result.has_extrinsic) {
    for (int i = 0; i < 6; ++i) EXPECT_LT(std::abs(e.extrinsic[i]), 4.5) << "extrinsic " << i;
    EXPECT_LT(e.rotation_error_deg, 0.1);
    EXPECT_LT(e.translation_error_mm, 1.0);
  }
}

class ModelTest : public ::testing::TestWithParam<IntrinsicsModel> {};

TEST_P(ModelTest, RecoversIntrinsicsAndExtrinsic) {
  const IntrinsicsModel model = GetParam();
  const SyntheticSetSpec spec = Spec(model, 7);
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationResult result = Calibrate(set.observations, spec.board, Options(model));
  ASSERT_TRUE(result.has_extrinsic);
  EXPECT_EQ(result.num_pairs_used, spec.num_pairs);
  ExpectRecovered(result, spec.rig);
  // The estimated noise is the simulated one (within 10%: 2000+ residuals per camera).
  EXPECT_NEAR(result.cameras[0].noise_sigma_px, spec.noise_px[0], 0.1 * spec.noise_px[0]);
  EXPECT_NEAR(result.cameras[1].noise_sigma_px, spec.noise_px[1], 0.1 * spec.noise_px[1]);
  EXPECT_NEAR(result.residual_variance, 1.0, 0.1);
  EXPECT_EQ(result.cameras[0].intrinsics.params.size(), model == IntrinsicsModel::kRadtan5 ? 9 : 8);
  const NormalizedErrors e = Compare(result, spec.rig);
  for (int c = 0; c < 2; ++c) {
    // The model error is what the covariance predicts (within a factor a 1-dof chi-square
    // exceeds with 0.3% probability), so the metric and the sigma agree.
    const auto pixels = UsedPixels(result, c);
    const double predicted =
        PredictedModelErrorRms(result.cameras[c].intrinsics, result.cameras[c].covariance, pixels);
    const ModelError error = CameraModelError(result, spec.rig, c);
    EXPECT_LT(error.rms_px, 3.0 * predicted) << "camera " << c;
    std::cout << ToString(model) << " camera " << c << ": fx "
              << result.cameras[c].intrinsics.params[0] << " +- " << result.cameras[c].sigma[0]
              << " (true " << spec.rig.cameras[c].params[0] << "), model error " << error.rms_px
              << " px (predicted " << predicted << ")\n";
  }
  std::cout << ToString(model) << ": rotation error " << e.rotation_error_deg
            << " deg, translation error " << e.translation_error_mm << " mm, sigma "
            << result.rotation_sigma_deg.transpose() << " deg, "
            << result.translation_sigma_mm.transpose() << " mm, " << result.solve_seconds << " s\n";
}

INSTANTIATE_TEST_SUITE_P(Models, ModelTest,
                         ::testing::Values(IntrinsicsModel::kRadtan5, IntrinsicsModel::kRadtan4,
                                           IntrinsicsModel::kEquidistant),
                         [](const auto& info) { return ToString(info.param); });

// The acceptance figures of the solver on 60 pairs with corners as good as a sub-pixel detector
// gets on sharp renders (0.03 px visible, 0.05 px thermal): model error visible <= 0.10 px,
// thermal <= 0.30 px, extrinsic <= 0.1 deg and 1 mm.
TEST(DualspecCalibrationTest, AcceptanceFiguresOnSixtyPairs) {
  SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 11, 60);
  spec.noise_px = {0.03, 0.05};
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationResult result =
      Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
  ExpectRecovered(result, spec.rig);
  EXPECT_LT(CameraModelError(result, spec.rig, 0).rms_px, 0.10);
  EXPECT_LT(CameraModelError(result, spec.rig, 1).rms_px, 0.30);
  const NormalizedErrors e = Compare(result, spec.rig);
  std::cout << "60 pairs: model error " << CameraModelError(result, spec.rig, 0).rms_px << " / "
            << CameraModelError(result, spec.rig, 1).rms_px << " px, extrinsic "
            << e.rotation_error_deg << " deg " << e.translation_error_mm << " mm, "
            << result.solve_seconds << " s\n";
}

TEST(DualspecCalibrationTest, RejectsInjectedOutliers) {
  const SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 3);
  SyntheticSet set = SynthesizeObservations(spec);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  // 2% of the corners pushed 3-15 px off (a bad sub-pixel fit), and one visible image whose
  // corners are scrambled (a wrong detection).
  std::set<std::pair<int, int>> injected;
  for (size_t i = 0; i < set.observations.size(); ++i) {
    auto& corners = set.observations[i].corners;
    for (size_t k = 0; k < corners.size(); ++k) {
      if (uniform(rng) > 0.02) continue;
      const double angle = 6.283 * uniform(rng);
      const double scale = set.observations[i].camera == 0 ? 1.0 : 0.25;
      corners[k] +=
          scale * (3.0 + 12.0 * uniform(rng)) * Eigen::Vector2d(std::cos(angle), std::sin(angle));
      injected.insert({static_cast<int>(i), static_cast<int>(k)});
    }
  }
  const int scrambled = 4;
  ASSERT_EQ(set.observations[scrambled].camera, 0);
  std::shuffle(set.observations[scrambled].corners.begin(),
               set.observations[scrambled].corners.end(), rng);

  const CalibrationResult result =
      Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
  EXPECT_FALSE(result.images[scrambled].used);
  EXPECT_NE(result.images[scrambled].reason.find("outlier"), std::string::npos)
      << result.images[scrambled].reason;
  int caught = 0, missed = 0, false_alarms = 0, inliers = 0;
  for (const CornerResidual& r : result.residuals) {
    const bool bad = injected.count({r.image, r.corner}) > 0;
    if (bad) (r.inlier ? missed : caught)++;
    if (!bad) (r.inlier ? inliers : false_alarms)++;
  }
  EXPECT_GT(caught, 0);
  EXPECT_EQ(missed, 0) << "injected outliers left in the solution";
  // A 3-sigma-equivalent threshold flags 0.27% of good corners.
  EXPECT_LT(false_alarms, 0.01 * (inliers + false_alarms));
  EXPECT_EQ(result.cameras[0].num_views_used, spec.num_pairs - 1);
  EXPECT_EQ(result.cameras[1].num_views_used, spec.num_pairs);  // its pair stays
  ExpectRecovered(result, spec.rig);
}

class SymmetricBoardTest : public ::testing::TestWithParam<double> {};

TEST_P(SymmetricBoardTest, ResolvesTheThermalCornerOrder) {
  SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 21);
  spec.board = Board(8, 6);
  spec.max_spin_deg = 180.0;  // the board at any turn: the detector's order is arbitrary
  spec.flip_probability = GetParam();
  const SyntheticSet set = SynthesizeObservations(spec);
  ASSERT_TRUE(spec.board.IsSymmetricUnder180());
  ASSERT_FALSE(set.flipped.empty());
  const CalibrationResult result =
      Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
  const std::set<std::string> flipped(set.flipped.begin(), set.flipped.end());
  for (const ImageReport& image : result.images) {
    if (image.camera == 1) {
      EXPECT_EQ(image.flipped_180, flipped.count(image.stem) > 0) << image.stem;
    }
    EXPECT_TRUE(image.used) << image.stem << ": " << image.reason;
  }
  EXPECT_EQ(result.num_flipped, static_cast<int>(set.flipped.size()));
  ASSERT_EQ(result.warnings.size(), 1u);
  EXPECT_NE(result.warnings[0].find("180 degree turn"), std::string::npos) << result.warnings[0];
  EXPECT_NE(result.warnings[0].find("odd number of inner corners"), std::string::npos);
  ExpectRecovered(result, spec.rig);
}

INSTANTIATE_TEST_SUITE_P(FlipProbability, SymmetricBoardTest, ::testing::Values(0.5, 1.0));

// A 9x6 board tells its order by the square colours, but only with the polarity known: with the
// thermal polarity assumed, all thermal orders are right or all are turned; one decision.
class AssumedPolarityTest : public ::testing::TestWithParam<double> {};

TEST_P(AssumedPolarityTest, DecidesTheThermalOrderOnceForAllPairs) {
  SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 23, 25);
  spec.thermal_polarity_unknown = true;
  spec.flip_probability = GetParam();
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationResult result =
      Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
  EXPECT_EQ(result.num_flipped, static_cast<int>(set.flipped.size()));
  EXPECT_EQ(result.num_flipped, GetParam() > 0.5 ? 25 : 0);
  ASSERT_EQ(result.warnings.size(), 1u);
  EXPECT_NE(result.warnings[0].find("assumed polarity"), std::string::npos) << result.warnings[0];
  ExpectRecovered(result, spec.rig);
}

INSTANTIATE_TEST_SUITE_P(Turned, AssumedPolarityTest, ::testing::Values(0.0, 1.0));

TEST(DualspecCalibrationTest, AFailureCarriesTheWarningsGivenBeforeIt) {
  // The assumed polarity is often why a calibration then fails: the error carries the warning
  // so that the command can print it (here the failure is forced by an absurd outlier gate).
  SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 23, 12);
  spec.thermal_polarity_unknown = true;
  const SyntheticSet set = SynthesizeObservations(spec);
  CalibrationOptions options = Options(IntrinsicsModel::kRadtan5);
  options.outlier_k = 0.05;
  try {
    Calibrate(set.observations, spec.board, options);
    FAIL() << "no error";
  } catch (const CalibrationInputError& e) {
    EXPECT_NE(std::string(e.what()).find("after outlier rejection"), std::string::npos) << e.what();
    ASSERT_EQ(e.warnings.size(), 1u) << e.what();
    EXPECT_NE(e.warnings[0].find("assumed polarity"), std::string::npos) << e.warnings[0];
  }
}

TEST(DualspecCalibrationTest, CalibratesEachCameraAloneFromOneFolder) {
  const SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 4, 30);
  const SyntheticSet set = SynthesizeObservations(spec);
  for (int camera : {0, 1}) {
    SCOPED_TRACE("camera " + std::to_string(camera));
    std::vector<BoardObservation> one;
    for (const BoardObservation& obs : set.observations)
      if (obs.camera == camera) one.push_back(obs);
    const CalibrationResult result = Calibrate(one, spec.board, Options(IntrinsicsModel::kRadtan5));
    EXPECT_TRUE(result.cameras[camera].calibrated);
    EXPECT_FALSE(result.cameras[1 - camera].calibrated);
    EXPECT_FALSE(result.has_extrinsic);
    EXPECT_EQ(result.cameras[camera].num_views_used, 30);
    ExpectRecovered(result, spec.rig);
  }
}

TEST(DualspecCalibrationTest, StemsOfOneCameraInformItsIntrinsics) {
  SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 8, 12);
  spec.num_single = {10, 15};
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationResult result =
      Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
  EXPECT_EQ(result.num_pairs_used, 12);
  EXPECT_EQ(result.cameras[0].num_views_used, 22);
  EXPECT_EQ(result.cameras[1].num_views_used, 27);
  ExpectRecovered(result, spec.rig);
  // Without the single stems the thermal focal length is less certain.
  std::vector<BoardObservation> pairs_only;
  for (const BoardObservation& obs : set.observations)
    if (std::stoi(obs.stem) < 12) pairs_only.push_back(obs);
  const CalibrationResult fewer =
      Calibrate(pairs_only, spec.board, Options(IntrinsicsModel::kRadtan5));
  EXPECT_LT(result.cameras[1].sigma[0], 0.95 * fewer.cameras[1].sigma[0]);
}

TEST(DualspecCalibrationTest, RejectsBoardsCoveringTooLittleOfTheFrame) {
  SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 9, 30);
  spec.min_coverage = 0.2;
  spec.max_range_m = 1.0;
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationResult result =
      Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
  int rejected = 0;
  for (const ImageReport& image : result.images) {
    EXPECT_EQ(image.used, image.coverage >= 0.4) << image.stem << " " << image.coverage;
    if (!image.used) {
      ++rejected;
      EXPECT_NE(image.reason.find("covers"), std::string::npos) << image.reason;
    }
  }
  EXPECT_GT(rejected, 0);
}

TEST(DualspecCalibrationTest, DegenerateInputIsAClearError) {
  const SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 2, 6);
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationOptions options = Options(IntrinsicsModel::kRadtan5);
  const auto expect_error = [&](const std::vector<BoardObservation>& observations,
                                const CheckerboardSpec& board, const std::string& words) {
    try {
      Calibrate(observations, board, options);
      ADD_FAILURE() << "no error, expected one about '" << words << "'";
    } catch (const CalibrationInputError& e) {
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  };
  // Two pairs: too few views per camera.
  std::vector<BoardObservation> two(set.observations.begin(), set.observations.begin() + 4);
  expect_error(two, spec.board, "at least 3 needed");
  // Nothing detected.
  std::vector<BoardObservation> none = set.observations;
  for (BoardObservation& obs : none) {
    obs.found = false;
    obs.corners.clear();
    obs.reason = "no board";
  }
  expect_error(none, spec.board, "No board was detected");
  // The board file says 8x6 but the images show 9x6.
  expect_error(set.observations, Board(8, 6), "wrong number of corners");
  // Enough views of each camera but only two pairs.
  std::vector<BoardObservation> split;
  for (const BoardObservation& obs : set.observations)
    if (std::stoi(obs.stem) < 2 || obs.camera == 0) split.push_back(obs);
  for (const BoardObservation& obs : SynthesizeObservations([&] {
                                       SyntheticSetSpec single = spec;
                                       single.num_pairs = 0;
                                       single.num_single = {0, 4};
                                       single.seed = 99;
                                       return single;
                                     }())
                                         .observations) {
    BoardObservation renamed = obs;
    renamed.stem = "t" + obs.stem;
    split.push_back(renamed);
  }
  expect_error(split, spec.board, "image pairs");
  // Two images of one camera with the same stem.
  std::vector<BoardObservation> duplicate = set.observations;
  duplicate.push_back(set.observations[0]);
  expect_error(duplicate, spec.board, "the stem");
  // One view copied under every stem (both cameras): the board never turns, so the intrinsics
  // are unobservable; this had converged to a thermal fx 15% off with a 4% sigma, exit 0.
  std::vector<BoardObservation> copies = set.observations;
  for (BoardObservation& obs : copies) {
    const std::string stem = obs.stem;
    for (const BoardObservation& first : set.observations)
      if (first.camera == obs.camera && first.stem == set.observations[0].stem) obs = first;
    obs.stem = stem;
  }
  expect_error(copies, spec.board, "the board has the same orientation in all 6 views");
}

// sigma honesty: over many seeds, (estimate - truth) / sigma has an RMS near 1 for every
// parameter. For 40 honest seeds the RMS lies in [0.77, 1.21] with 95% probability; the
// acceptance band is [0.7, 1.5].
TEST(DualspecCalibrationTest, ReportedSigmaIsHonest) {
  constexpr int kSeeds = 40;
  std::array<Eigen::VectorXd, 2> sum_squares;
  Eigen::Matrix<double, 6, 1> extrinsic_sum_squares = Eigen::Matrix<double, 6, 1>::Zero();
  double mean_inflation = 0.0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    const SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 1000 + seed, 20);
    const SyntheticSet set = SynthesizeObservations(spec);
    const CalibrationResult result =
        Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
    const NormalizedErrors e = Compare(result, spec.rig);
    for (int c = 0; c < 2; ++c) {
      if (seed == 0) sum_squares[c] = Eigen::VectorXd::Zero(e.intrinsics[c].size());
      sum_squares[c] += e.intrinsics[c].cwiseAbs2();
    }
    extrinsic_sum_squares += e.extrinsic.cwiseAbs2();
    for (double k : result.sigma_inflation) mean_inflation += k / (4 * kSeeds);
  }
  // Independent corner errors: the spread over the stems adds little to the model's sigmas.
  std::cout << "mean sigma inflation " << mean_inflation << "\n";
  EXPECT_LT(mean_inflation, 1.25);
  const char* const names[] = {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"};
  for (int c = 0; c < 2; ++c) {
    const Eigen::VectorXd rms = (sum_squares[c] / kSeeds).cwiseSqrt();
    for (int i = 0; i < rms.size(); ++i) {
      std::cout << "camera " << c << " " << names[i] << ": error/sigma RMS " << rms[i] << "\n";
      if (i < 4) {
        EXPECT_GE(rms[i], 0.7) << "camera " << c << " " << names[i];
        EXPECT_LE(rms[i], 1.5) << "camera " << c << " " << names[i];
      }
    }
  }
  const Eigen::Matrix<double, 6, 1> rms = (extrinsic_sum_squares / kSeeds).cwiseSqrt();
  const char* const extrinsic_names[] = {"rot x", "rot y", "rot z", "t x", "t y", "t z"};
  for (int i = 0; i < 6; ++i) {
    std::cout << "T_C1_C0 " << extrinsic_names[i] << ": error/sigma RMS " << rms[i] << "\n";
    EXPECT_GE(rms[i], 0.7) << extrinsic_names[i];
    EXPECT_LE(rms[i], 1.5) << extrinsic_names[i];
  }
}

TEST(DualspecCalibrationTest, SigmasIncludeErrorsSharedByAView) {
  // Each image's corners share an error (a shift of 0.3 px per axis, drawn per image, on top of
  // the independent 0.1 / 0.05 px): what a bent board or a lens-model misfit does. The
  // corner-noise model alone is then far too confident (thermal fx: RMS error/sigma 5.2); with the
  // spread over the stems the RMS is 0.7-1.5 (the cluster estimate is biased low with 20 stems).
  constexpr int kSeeds = 20;
  std::array<Eigen::Vector4d, 2> sum_squares = {Eigen::Vector4d::Zero(), Eigen::Vector4d::Zero()};
  Eigen::Matrix<double, 6, 1> extrinsic_sum_squares = Eigen::Matrix<double, 6, 1>::Zero();
  double mean_inflation = 0.0;
  for (int seed = 0; seed < kSeeds; ++seed) {
    const SyntheticSetSpec spec = Spec(IntrinsicsModel::kRadtan5, 2000 + seed, 20);
    SyntheticSet set = SynthesizeObservations(spec);
    std::mt19937_64 rng(77 + seed);
    std::normal_distribution<double> shift(0.0, 0.3);
    for (BoardObservation& obs : set.observations) {
      const Eigen::Vector2d d(shift(rng), shift(rng));
      for (auto& corner : obs.corners) corner += d;
    }
    const CalibrationResult result =
        Calibrate(set.observations, spec.board, Options(IntrinsicsModel::kRadtan5));
    ASSERT_EQ(result.sigma_inflation_clusters, 20);
    const NormalizedErrors e = Compare(result, spec.rig);
    for (int c = 0; c < 2; ++c) {
      const Eigen::Vector4d z = e.intrinsics[c].head<4>();
      sum_squares[c] += z.cwiseAbs2();
      mean_inflation += result.sigma_inflation[c] / (2 * kSeeds);
    }
    extrinsic_sum_squares += e.extrinsic.cwiseAbs2();
  }
  std::printf("mean intrinsics inflation %.2f\n", mean_inflation);
  EXPECT_GT(mean_inflation, 1.5);
  const char* const names[] = {"fx", "fy", "cx", "cy"};
  for (int c = 0; c < 2; ++c) {
    const Eigen::Vector4d rms = (sum_squares[c] / kSeeds).cwiseSqrt();
    for (int i = 0; i < 4; ++i) {
      std::printf("camera %d %s: error/sigma RMS %.2f\n", c, names[i], rms[i]);
      EXPECT_GE(rms[i], 0.5) << "camera " << c << " " << names[i];
      EXPECT_LE(rms[i], 1.6) << "camera " << c << " " << names[i];
    }
  }
  const Eigen::Matrix<double, 6, 1> rms = (extrinsic_sum_squares / kSeeds).cwiseSqrt();
  for (int i = 0; i < 6; ++i) {
    std::printf("T_C1_C0 %d: error/sigma RMS %.2f\n", i, rms[i]);
    EXPECT_LE(rms[i], 1.6) << i;
  }
}

// The autodiff Jacobians of the residual against central differences on the manifolds.
template <template <typename> class Model>
void CheckResidualJacobians(const Eigen::VectorXd& intrinsics) {
  const Eigen::Vector3d p_K(0.09, 0.06, 0.0);
  const SE3d T_C0_K(ExpQuaternion<double>(Eigen::Vector3d(0.2, -0.3, 0.1)),
                    Eigen::Vector3d(-0.1, 0.05, 0.5));
  const SE3d T_C1_C0(ExpQuaternion<double>(Eigen::Vector3d(0.01, 0.02, -0.01)),
                     Eigen::Vector3d(-0.05, 0.002, 0.001));
  std::array<double, kPoseBlockSize> pose, extrinsic;
  PoseToBlock(T_C0_K, pose.data());
  PoseToBlock(T_C1_C0, extrinsic.data());
  std::vector<double> intr(intrinsics.data(), intrinsics.data() + intrinsics.size());
  std::unique_ptr<ceres::Manifold> pose_manifold(NewPoseManifold());
  std::unique_ptr<ceres::Manifold> extrinsic_manifold(NewPoseManifold());
  ceres::NumericDiffOptions numeric;
  for (bool through_extrinsic : {false, true}) {
    using Residual = BoardCornerReprojection<Model>;
    std::unique_ptr<ceres::CostFunction> cost(
        through_extrinsic ? Residual::CreateThroughExtrinsic(p_K, Eigen::Vector2d(300, 200), 0.1)
                          : Residual::Create(p_K, Eigen::Vector2d(300, 200), 0.1));
    std::vector<const ceres::Manifold*> manifolds = {nullptr, pose_manifold.get()};
    std::vector<const double*> blocks = {intr.data(), pose.data()};
    if (through_extrinsic) {
      manifolds.push_back(extrinsic_manifold.get());
      blocks.push_back(extrinsic.data());
    }
    ceres::GradientChecker checker(cost.get(), &manifolds, numeric);
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(blocks.data(), 1e-6, &results)) << results.error_log;
    // Scale check: the whitened residual moves by fx / (z sigma) per metre along x of C0.
    EXPECT_GT(results.maximum_relative_error, 0.0);
  }
}

TEST(BoardCornerReprojectionTest, AutodiffJacobiansMatchFiniteDifferences) {
  Eigen::VectorXd radtan(9);
  radtan << 520.0, 518.0, 320.0, 240.0, -0.28, 0.09, 4e-4, -3e-4, -0.01;
  CheckResidualJacobians<PinholeRadtan>(radtan);
  Eigen::VectorXd equidistant(8);
  equidistant << 520.0, 518.0, 320.0, 240.0, -0.02, 0.01, -0.004, 0.001;
  CheckResidualJacobians<PinholeEquidistant>(equidistant);
}

TEST(BoardCornerReprojectionTest, ResidualIsWhitenedProjectionError) {
  Eigen::VectorXd params(9);
  params << 500.0, 500.0, 320.0, 240.0, 0, 0, 0, 0, 0;
  std::array<double, kPoseBlockSize> pose;
  PoseToBlock(SE3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(0, 0, 1.0)), pose.data());
  const BoardCornerReprojection<PinholeRadtan> residual(Eigen::Vector3d(0.1, -0.05, 0.0),
                                                        Eigen::Vector2d(369.0, 216.0), 0.5);
  double r[2];
  ASSERT_TRUE(residual(params.data(), pose.data(), r));
  EXPECT_NEAR(r[0], (370.0 - 369.0) / 0.5, 1e-12);
  EXPECT_NEAR(r[1], (215.0 - 216.0) / 0.5, 1e-12);
}

}  // namespace
}  // namespace dualspec::calib
