// The files `dualspec calibrate` writes: camchain.yaml read back through the validating reader,
// camchain_opencv.yml through cv::FileStorage, corners.vnl in mrcal's layout, residuals.csv, and
// no partial output when a step fails.
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/core.hpp>
#include <sstream>

#include "calib/dualspec/outputs.h"
#include "calib/dualspec/problem.h"
#include "calib/dualspec/synthetic_observations.h"
#include "estimation/io/camchain.h"
#include "test_support.h"

namespace dualspec::calib {
namespace {

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

class OutputsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    SyntheticSetSpec spec;
    spec.rig = ExampleVisibleThermalRig();
    spec.board = {9, 6, 0.03};
    spec.num_pairs = 12;
    spec.num_single = {0, 2};
    set_ = new SyntheticSet(SynthesizeObservations(spec));
    // One image without a board, one corner missing.
    set_->observations[1].found = false;
    set_->observations[1].corners.clear();
    set_->observations[1].reason = "no board found in either polarity";
    set_->observations[4].corners[7] = Eigen::Vector2d::Constant(std::nan(""));
    CalibrationOptions options;
    options.models = {IntrinsicsModel::kRadtan4, IntrinsicsModel::kRadtan4};
    result_ = new CalibrationResult(Calibrate(set_->observations, spec.board, options));
  }
  static void TearDownTestSuite() {
    delete set_;
    delete result_;
  }
  static SyntheticSet* set_;
  static CalibrationResult* result_;
};

SyntheticSet* OutputsTest::set_ = nullptr;
CalibrationResult* OutputsTest::result_ = nullptr;

TEST_F(OutputsTest, CamchainReadsBackWithSigmas) {
  const std::filesystem::path out = dualspec::testing::ScratchDir("out");
  OutputOptions options;
  options.report = false;
  options.opencv = true;
  WriteCalibrationOutputs(*result_, out, options);
  const io::Camchain chain = io::ReadCamchain(out / "camchain.yaml");
  ASSERT_EQ(chain.rig.cameras.size(), 2u);
  for (int c = 0; c < 2; ++c) {
    const CameraIntrinsics& written = result_->cameras[c].intrinsics;
    ASSERT_EQ(chain.rig.cameras[c].params.size(), 8);  // radtan4: k1 k2 p1 p2
    EXPECT_LT((chain.rig.cameras[c].params - written.params).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_EQ(chain.rig.cameras[c].width, written.width);
    const io::CamchainExtras& extras = chain.extras[c];
    ASSERT_EQ(extras.lists.at("intrinsics_sigma").size(), 4u);
    EXPECT_NEAR(extras.lists.at("intrinsics_sigma")[0], result_->cameras[c].sigma[0], 1e-12);
    EXPECT_EQ(extras.lists.at("distortion_coeffs_sigma").size(), 4u);
    EXPECT_EQ(extras.lists.at("intrinsics_covariance").size(), 64u);
    EXPECT_NEAR(extras.scalars.at("reprojection_rms_px"), result_->cameras[c].rms_px, 1e-12);
  }
  const auto [angle, distance] = PoseDistance(chain.rig.T_Ci_C0[1], result_->T_C1_C0);
  EXPECT_LT(angle, 1e-9);
  EXPECT_LT(distance, 1e-9);
  EXPECT_EQ(chain.extras[1].lists.at("T_cn_cnm1_rotation_sigma_deg").size(), 3u);
  EXPECT_NEAR(chain.extras[1].lists.at("T_cn_cnm1_translation_sigma_mm")[0],
              result_->translation_sigma_mm.x(), 1e-12);
  EXPECT_EQ(chain.extras[1].lists.at("T_cn_cnm1_covariance").size(), 36u);

  cv::FileStorage fs((out / "camchain_opencv.yml").string(), cv::FileStorage::READ);
  ASSERT_TRUE(fs.isOpened());
  cv::Mat K1, D1, R, T;
  fs["K1"] >> K1;
  fs["D1"] >> D1;
  fs["R"] >> R;
  fs["T"] >> T;
  EXPECT_NEAR(K1.at<double>(0, 0), result_->cameras[1].intrinsics.params[0], 1e-9);
  EXPECT_NEAR(K1.at<double>(1, 2), result_->cameras[1].intrinsics.params[3], 1e-9);
  EXPECT_EQ(D1.total(), 4u);
  EXPECT_NEAR(R.at<double>(0, 1), result_->T_C1_C0.R()(0, 1), 1e-9);
  EXPECT_NEAR(T.at<double>(0), result_->T_C1_C0.translation().x(), 1e-12);
  std::vector<int> size;
  fs["image_size1"] >> size;
  EXPECT_EQ(size, (std::vector<int>{160, 120}));
}

TEST_F(OutputsTest, CornersInMrcalLayout) {
  const std::vector<std::string> lines = Lines(CornersVnl(*result_, {}));
  ASSERT_GE(lines.size(), 2u);
  EXPECT_EQ(lines[1], "# filename x y level");
  size_t expected = 2;
  for (const BoardObservation& obs : set_->observations) expected += obs.found ? 54 : 1;
  EXPECT_EQ(lines.size(), expected);
  // The image without a board is one "- - -" line; the missing corner keeps its slot.
  const std::string& missing_board = set_->observations[1].image_path;
  EXPECT_NE(std::find(lines.begin(), lines.end(), missing_board + " - - -"), lines.end());
  const std::string& with_gap = set_->observations[4].image_path;
  std::vector<std::string> rows;
  for (const std::string& line : lines)
    if (line.rfind(with_gap + " ", 0) == 0) rows.push_back(line);
  ASSERT_EQ(rows.size(), 54u);
  EXPECT_EQ(rows[7], with_gap + " - - -");
  std::istringstream first(rows[0]);
  std::string name, level;
  double x, y;
  first >> name >> x >> y >> level;
  EXPECT_EQ(level, "0");
  EXPECT_NEAR(x, set_->observations[4].corners[0].x(), 1e-6);
}

TEST_F(OutputsTest, CornersVnlNamesAreRelativeToTheSetEvenForLinkedImages) {
  // A set of symbolic links to images elsewhere (the real files outside SET): the names stay
  // SET-relative, as mrcal's globs expect; a name with a blank gets a warning.
  const auto dir = dualspec::testing::ScratchDir("vnl");
  std::filesystem::create_directories(dir / "elsewhere");
  std::filesystem::create_directories(dir / "set" / "visible");
  std::ofstream(dir / "elsewhere" / "a.png") << "x";
  std::filesystem::create_symlink(dir / "elsewhere" / "a.png", dir / "set" / "visible" / "a.png");
  CalibrationResult result = *result_;
  result.images.resize(1);
  result.images[0].image_path = (dir / "set" / "visible" / "a.png").string();
  result.images[0].found = false;
  EXPECT_EQ(Lines(CornersVnl(result, dir / "set")).back(), "visible/a.png - - -");
  EXPECT_EQ(CornersVnlWarning(result, dir / "set"), "");
  result.images[0].image_path = (dir / "set" / "visible" / "sp ace.png").string();
  EXPECT_NE(CornersVnlWarning(result, dir / "set").find("'visible/sp ace.png'"), std::string::npos);
  // A line break would split the vnlog row: warned about too, shown escaped.
  result.images[0].image_path = (dir / "set" / "visible" / "line\nbreak.png").string();
  EXPECT_NE(CornersVnlWarning(result, dir / "set").find("'visible/line\\nbreak.png'"),
            std::string::npos)
      << CornersVnlWarning(result, dir / "set");
}

TEST_F(OutputsTest, ResidualsCsvHasOneRowPerImage) {
  const std::vector<std::string> lines = Lines(ResidualsCsv(*result_));
  ASSERT_EQ(lines.size(), set_->observations.size() + 1);
  EXPECT_EQ(lines[0], "stem,camera,file,status,reason,corners,inliers,coverage,rms_px,flipped_180");
  EXPECT_NE(lines[2].find(",not_found,no board found in either polarity,"), std::string::npos)
      << lines[2];
  EXPECT_NE(lines[1].find(",used,,54,"), std::string::npos) << lines[1];
}

TEST_F(OutputsTest, SummaryNamesCountsAndSigmas) {
  const std::string summary = SummarizeCalibration(*result_);
  EXPECT_NE(summary.find("visible: 12 images, 12 boards found, 12 used"), std::string::npos)
      << summary;
  EXPECT_NE(summary.find("thermal: 14 images, 13 boards found, 13 used"), std::string::npos)
      << summary;
  EXPECT_NE(summary.find("T_C1_C0"), std::string::npos);
}

TEST_F(OutputsTest, NothingIsWrittenWhenTheReportFails) {
  const std::filesystem::path out = dualspec::testing::ScratchDir("out") / "nested";
  OutputOptions options;
  options.report = true;
  options.report_script = "/nonexistent/calibration_report.py";
  EXPECT_THROW(WriteCalibrationOutputs(*result_, out, options), std::runtime_error);
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(OutputsSingleCameraTest, ThermalAloneIsCam0) {
  SyntheticSetSpec spec;
  spec.rig = ExampleVisibleThermalRig();
  spec.board = {9, 6, 0.03};
  spec.num_pairs = 0;
  spec.num_single = {0, 8};
  const SyntheticSet set = SynthesizeObservations(spec);
  const CalibrationResult result = Calibrate(set.observations, spec.board, {});
  const io::Camchain chain = MakeCamchain(result);
  ASSERT_EQ(chain.rig.cameras.size(), 1u);
  EXPECT_EQ(chain.rig.cameras[0].width, 160);
  EXPECT_EQ(chain.extras[0].lists.count("T_cn_cnm1_rotation_sigma_deg"), 0u);
  // The file says so (the spec's cam0 is the visible camera).
  EXPECT_EQ(chain.extras[0].spectrum, "thermal");
}

}  // namespace
}  // namespace dualspec::calib
