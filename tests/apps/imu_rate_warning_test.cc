// sensors.yaml's imu0.update_rate against the IMU's timestamps, end to end: validate, estimate
// (every mode) and compare warn when update_rate is 1000 Hz on a 200 Hz log, say which period
// they use and what to fix, and the estimators then give exactly what the right rate gives.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "estimation/io/asl_dataset.h"
#include "filter/ekf_test_util.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

std::string ReadAll(const fs::path& file) {
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Whether two outputs hold the same rows, numbers equal to 1e-9 relative. The window smoother's
// last bits depend on the process's memory layout (1e-14 between two runs with --out paths of
// different lengths), so the files are not byte-identical even for the same input.
bool SameNumbers(const fs::path& a_file, const fs::path& b_file, std::string* first_difference) {
  std::istringstream a(ReadAll(a_file)), b(ReadAll(b_file));
  std::string line_a, line_b;
  for (int line = 1;; ++line) {
    const bool more_a = static_cast<bool>(std::getline(a, line_a));
    const bool more_b = static_cast<bool>(std::getline(b, line_b));
    if (!more_a || !more_b) {
      if (more_a != more_b) *first_difference = "line count";
      return more_a == more_b;
    }
    for (char& c : line_a) c = c == ',' ? ' ' : c;
    for (char& c : line_b) c = c == ',' ? ' ' : c;
    std::istringstream fields_a(line_a), fields_b(line_b);
    std::string x, y;
    while (fields_a >> x) {
      if (!(fields_b >> y)) y.clear();
      char* end_x = nullptr;
      char* end_y = nullptr;
      const double u = std::strtod(x.c_str(), &end_x), v = std::strtod(y.c_str(), &end_y);
      const bool numbers = *end_x == '\0' && *end_y == '\0' && !x.empty() && !y.empty();
      if (numbers ? std::abs(u - v) > 1e-9 * std::max(1.0, std::abs(u)) : x != y) {
        *first_difference = "line " + std::to_string(line) + ": " + x + " vs " + y;
        return false;
      }
    }
    if (fields_b >> y) {
      *first_difference = "line " + std::to_string(line) + ": extra field " + y;
      return false;
    }
  }
}

bool Contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

// The same 12 s, 200 Hz dataset twice: sensors.yaml with update_rate 200 and with 1000.
struct Datasets {
  fs::path right, wrong;
};
Datasets WriteDatasets(const fs::path& root) {
  testing::SyntheticConfig c;
  c.duration_s = 12.0;
  io::AslDataset ds = testing::MakeSyntheticData(c).dataset;
  EXPECT_EQ(ds.sensors.imu.update_rate_hz, 200.0);
  io::WriteAslDataset(root / "right", ds);
  ds.sensors.imu.update_rate_hz = 1000.0;
  io::WriteAslDataset(root / "wrong", ds);
  return {root / "right", root / "wrong"};
}

const char* const kWarning =
    "imu0.update_rate is 1000 Hz (a 1 ms period), but the median "
    "interval of imu0/data.csv is 5 ms (200.00 Hz)";

TEST(ImuRateWarning, ValidateSaysWhichRateIsUsedAndWhatToFix) {
  const fs::path root = testing::ScratchDir("imu_rate_validate");
  const Datasets ds = WriteDatasets(root);
  const ToolRun wrong = RunTool("validate --dataset=" + ds.wrong.string(), root / "wrong.txt");
  EXPECT_EQ(wrong.exit_code, 0) << wrong.output;
  EXPECT_TRUE(
      Contains(wrong.output, "warning: " + (ds.wrong / "sensors.yaml").string() + ": " + kWarning))
      << wrong.output;
  EXPECT_TRUE(Contains(wrong.output, "with the measured 5 ms")) << wrong.output;
  EXPECT_TRUE(Contains(wrong.output, "Set update_rate: 200 in sensors.yaml")) << wrong.output;
  const ToolRun right = RunTool("validate --dataset=" + ds.right.string(), root / "right.txt");
  EXPECT_EQ(right.exit_code, 0) << right.output;
  EXPECT_FALSE(Contains(right.output, "warning")) << right.output;
}

TEST(ImuRateWarning, EstimateWarnsAndDiscretisesWithTheMeasuredPeriodInEveryMode) {
  const fs::path root = testing::ScratchDir("imu_rate_estimate");
  const Datasets ds = WriteDatasets(root);
  for (const char* mode : {"ekf", "window", "batch"}) {
    SCOPED_TRACE(mode);
    const fs::path right_out = root / (std::string(mode) + "_right");
    const fs::path wrong_out = root / (std::string(mode) + "_wrong");
    const ToolRun right = RunTool("estimate --dataset=" + ds.right.string() + " --mode=" + mode +
                                      " --out=" + right_out.string(),
                                  root / (std::string(mode) + "_right.txt"));
    ASSERT_EQ(right.exit_code, 0) << right.output;
    EXPECT_FALSE(Contains(right.output, "update_rate")) << right.output;
    const ToolRun wrong = RunTool("estimate --dataset=" + ds.wrong.string() + " --mode=" + mode +
                                      " --out=" + wrong_out.string(),
                                  root / (std::string(mode) + "_wrong.txt"));
    ASSERT_EQ(wrong.exit_code, 0) << wrong.output;
    EXPECT_TRUE(Contains(wrong.output, "dualspec estimate: warning: ")) << wrong.output;
    EXPECT_TRUE(Contains(wrong.output, kWarning)) << wrong.output;
    // The noise was discretised with the samples' real 5 ms: the same numbers as with the right
    // rate (with 1 ms, sigma_theta came out 54% larger and the NEES 10.8 instead of 17.9).
    for (const char* file : {"trajectory.tum", "sigma.csv", "updates.csv"}) {
      std::string difference;
      EXPECT_TRUE(SameNumbers(wrong_out / file, right_out / file, &difference))
          << file << ": " << difference;
    }
  }
}

TEST(ImuRateWarning, CompareWarns) {
  const fs::path root = testing::ScratchDir("imu_rate_compare");
  const Datasets ds = WriteDatasets(root);
  const ToolRun run = RunTool("compare --compare_report=false --dataset=" + ds.wrong.string() +
                                  " --out=" + (root / "out").string(),
                              root / "compare.txt");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_TRUE(Contains(run.output, "dualspec compare: warning: ")) << run.output;
  EXPECT_TRUE(Contains(run.output, kWarning)) << run.output;
}

}  // namespace
}  // namespace dualspec
