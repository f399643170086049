// report.html of a calibration opens in a browser: headless Chromium loads it offline, the DOM
// holds the result tables and every plot, and the rendered page is not blank.
#include <gtest/gtest.h>

#include <cstdlib>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "calib/dualspec/outputs.h"
#include "calib/dualspec/problem.h"
#include "calib/dualspec/synthetic_observations.h"
#include "test_support.h"

namespace dualspec::calib {
namespace {

using ::dualspec::testing::CountOf;
using ::dualspec::testing::kChromium;
using ::dualspec::testing::ReadText;
using ::dualspec::testing::RunHeadlessChromium;

TEST(ReportRenderTest, ChromiumRendersTablesAndPlots) {
  if (!std::filesystem::exists(kChromium)) GTEST_SKIP() << "chromium not installed";
  if (std::system("/usr/bin/python3 -c 'import matplotlib' > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "python3-matplotlib not installed";
  const std::filesystem::path scratch = dualspec::testing::ScratchDir("report");

  SyntheticSetSpec spec;
  spec.rig = ExampleVisibleThermalRig();
  spec.board = {9, 6, 0.03};
  spec.num_pairs = 15;
  spec.num_single = {0, 3};
  SyntheticSet set = SynthesizeObservations(spec);
  set.observations[2].corners[10] += Eigen::Vector2d(6.0, -4.0);  // an outlier to mark
  const CalibrationResult result = Calibrate(set.observations, spec.board, {});
  OutputOptions options;
  options.report_script =
      std::filesystem::path(DUALSPEC_SOURCE_DIR) / "scripts" / "calibration_report.py";
  const std::filesystem::path out = scratch / "out";
  WriteCalibrationOutputs(result, out, options);
  const std::filesystem::path report = out / "report.html";
  ASSERT_TRUE(std::filesystem::is_regular_file(report));
  const std::string html = ReadText(report);
  // Self-contained: no external resource.
  EXPECT_EQ(CountOf(html, "src=\"http"), 0);
  EXPECT_EQ(CountOf(html, "href=\"http"), 0);

  const std::string url = "file://" + std::filesystem::absolute(report).string();
  ASSERT_EQ(RunHeadlessChromium(scratch, "--dump-dom " + url, scratch / "dom.html"), 0)
      << ReadText(scratch / "chromium.log");
  const std::string dom = ReadText(scratch / "dom.html");
  EXPECT_NE(dom.find("id=\"results-visible\""), std::string::npos);
  EXPECT_NE(dom.find("id=\"results-thermal\""), std::string::npos);
  EXPECT_NE(dom.find("id=\"extrinsic\""), std::string::npos);
  EXPECT_NE(dom.find("id=\"images\""), std::string::npos);
  // Per camera: residual scatter + histogram, per-image RMS, coverage + uncertainty maps.
  EXPECT_EQ(CountOf(dom, "class=\"plot\""), 6);
  EXPECT_EQ(CountOf(dom, "data:image/png;base64,"), 6);
  // One row per image in the images table, plus its header.
  const int image_rows = CountOf(dom, "<tr class=\"used\">") +
                         CountOf(dom, "<tr class=\"rejected\">") +
                         CountOf(dom, "<tr class=\"not_found\">");
  EXPECT_EQ(image_rows, static_cast<int>(set.observations.size()));

  const std::filesystem::path shot = scratch / "report.png";
  ASSERT_EQ(RunHeadlessChromium(scratch,
                                "--window-size=1280,2400 --screenshot=" + shot.string() + " " + url,
                                scratch / "shot.log"),
            0)
      << ReadText(scratch / "chromium.log");
  const cv::Mat image = cv::imread(shot.string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << "no screenshot";
  EXPECT_EQ(image.cols, 1280);
  cv::Scalar mean, stddev;
  cv::meanStdDev(image, mean, stddev);
  // A blank page is one colour; the tables and plots make a wide spread of grey levels.
  EXPECT_GT(stddev[0], 20.0);
  cv::Mat dark;
  cv::threshold(image, dark, 128, 1, cv::THRESH_BINARY_INV);
  EXPECT_GT(cv::countNonZero(dark), image.total() / 100) << "almost nothing drawn";
}

}  // namespace
}  // namespace dualspec::calib
