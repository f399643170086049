// dualspec compare (and estimate --mode batch|window) end to end: outputs, metrics table, bad
// input, and the report rendered by headless Chromium offline.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "estimation/io/asl_dataset.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;
using testing::RunTool;
using testing::ScratchDir;

using testing::CountOf;
using testing::kChromium;
using testing::ReadText;
using testing::RunHeadlessChromium;

// A short nominal run (30 s) keeps the three modes quick.
fs::path MakeDataset(const fs::path& scratch) {
  ScenarioOptions options;
  options.duration_s = 30.0;
  const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 2, options);
  const fs::path ds = scratch / "ds";
  io::WriteAslDataset(ds, sim.dataset);
  return ds;
}

TEST(EstimateCommand, BatchAndWindowWriteTheEkfOutputs) {
  const fs::path scratch = ScratchDir("modes");
  const fs::path ds = MakeDataset(scratch);
  for (const std::string mode : {"batch", "window"}) {
    const fs::path out = scratch / mode;
    const testing::ToolRun run =
        RunTool("estimate --dataset " + ds.string() + " --mode " + mode + " --out " + out.string(),
                scratch / (mode + ".log"));
    ASSERT_EQ(run.exit_code, 0) << run.output;
    EXPECT_NE(run.output.find(mode + " smoother"), std::string::npos) << run.output;
    for (const char* f : {"trajectory.tum", "sigma.csv", "updates.csv", "metrics.yaml"})
      EXPECT_TRUE(fs::is_regular_file(out / f)) << mode << " " << f;
    // sigma.csv has the 15 columns and a line per trajectory pose.
    const std::string sigma = ReadText(out / "sigma.csv");
    const std::string tum = ReadText(out / "trajectory.tum");
    EXPECT_EQ(CountOf(sigma, "\n"), CountOf(tum, "\n"));
    EXPECT_EQ(CountOf(sigma.substr(0, sigma.find('\n')), ","), 15);
  }
  // The thesis variant is an EKF option only.
  const testing::ToolRun bad =
      RunTool("estimate --dataset " + ds.string() + " --mode batch --variant thesis --out " +
                  (scratch / "x").string(),
              scratch / "bad.log");
  EXPECT_EQ(bad.exit_code, 64) << bad.output;
  EXPECT_FALSE(fs::exists(scratch / "x"));
}

TEST(CompareCommand, BadInputWritesNothing) {
  const fs::path scratch = ScratchDir("bad");
  const fs::path out = scratch / "out";
  EXPECT_EQ(RunTool("compare --out " + out.string(), scratch / "a.log").exit_code, 64);
  EXPECT_EQ(
      RunTool("compare --dataset " + (scratch / "missing").string() + " --out " + out.string(),
              scratch / "b.log")
          .exit_code,
      2);
  EXPECT_FALSE(fs::exists(out));
}

TEST(CompareCommand, RunsTheEkfWithEstimatesFlagsAndRefusesOtherCommandsFlags) {
  const fs::path scratch = ScratchDir("flags");
  const fs::path ds = MakeDataset(scratch);
  const std::string flags = " --static_init auto --gate_probability 0.99";
  const fs::path out = scratch / "cmp";
  const testing::ToolRun compare = RunTool(
      "compare --dataset " + ds.string() + flags + " --compare_report=false --out " + out.string(),
      scratch / "cmp.log");
  ASSERT_EQ(compare.exit_code, 0) << compare.output;
  const fs::path ekf = scratch / "ekf";
  const testing::ToolRun estimate =
      RunTool("estimate --dataset " + ds.string() + flags + " --mode ekf --out " + ekf.string(),
              scratch / "ekf.log");
  ASSERT_EQ(estimate.exit_code, 0) << estimate.output;
  // The same filter with the same options: the same trajectory, to the bit.
  EXPECT_EQ(ReadText(out / "ekf" / "trajectory.tum"), ReadText(ekf / "trajectory.tum"));
  EXPECT_EQ(ReadText(out / "ekf" / "updates.csv"), ReadText(ekf / "updates.csv"));

  // A flag of another command would do nothing here: refused, nothing written.
  const fs::path none = scratch / "none";
  const testing::ToolRun other =
      RunTool("compare --dataset " + ds.string() + " --mode batch --out " + none.string(),
              scratch / "other.log");
  EXPECT_EQ(other.exit_code, 64) << other.output;
  EXPECT_NE(other.output.find("--mode is not a flag of `compare` (it is one of `estimate`)"),
            std::string::npos)
      << other.output;
  EXPECT_FALSE(fs::exists(none));
}

TEST(CompareCommand, WritesTablesAndAReportThatChromiumRenders) {
  if (std::system("/usr/bin/python3 -c 'import matplotlib' > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "python3-matplotlib not installed";
  const fs::path scratch = ScratchDir("compare");
  const fs::path ds = MakeDataset(scratch);
  const fs::path out = scratch / "out";
  const testing::ToolRun run =
      RunTool("compare --dataset " + ds.string() + " --out " + out.string(), scratch / "c.log");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  for (const char* mode : {"ekf", "window", "batch"})
    for (const char* f : {"trajectory.tum", "sigma.csv", "metrics.yaml"})
      EXPECT_TRUE(fs::is_regular_file(out / mode / f)) << mode << "/" << f;
  const std::string csv = ReadText(out / "metrics.csv");
  EXPECT_EQ(CountOf(csv, "\n"), 4) << csv;
  EXPECT_NE(csv.find("\nbatch,"), std::string::npos);
  EXPECT_EQ(csv.find("nan"), std::string::npos) << csv;  // ground truth: every figure present
  EXPECT_NE(ReadText(out / "metrics.md").find("| window |"), std::string::npos);

  const fs::path report = out / "report.html";
  const std::string html = ReadText(report);
  EXPECT_EQ(CountOf(html, "src=\"http"), 0);  // self-contained
  EXPECT_EQ(CountOf(html, "href=\"http"), 0);
  if (!fs::exists(kChromium)) GTEST_SKIP() << "chromium not installed";
  const std::string url = "file://" + fs::absolute(report).string();
  ASSERT_EQ(RunHeadlessChromium(scratch, "--dump-dom " + url, scratch / "dom.html"), 0)
      << ReadText(scratch / "chromium.log");
  const std::string dom = ReadText(scratch / "dom.html");
  EXPECT_NE(dom.find("id=\"metrics\""), std::string::npos);
  EXPECT_EQ(CountOf(dom, "<tr class=\"mode\">"), 3);
  // Three position plots and three error plots.
  EXPECT_EQ(CountOf(dom, "class=\"plot\""), 6);
  EXPECT_EQ(CountOf(dom, "data:image/png;base64,"), 6);
  const fs::path shot = scratch / "report.png";
  ASSERT_EQ(RunHeadlessChromium(scratch,
                                "--window-size=1100,2600 --screenshot=" + shot.string() + " " + url,
                                "/dev/null"),
            0)
      << ReadText(scratch / "chromium.log");
  // A blank page compresses to a few kB; the table and six plots do not.
  ASSERT_TRUE(fs::is_regular_file(shot)) << "no screenshot";
  EXPECT_GT(fs::file_size(shot), 100000u);
}

}  // namespace
}  // namespace dualspec
