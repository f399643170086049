// `dualspec validate` end to end on TUM files: a trajectory passes with its pose count and span;
// a file without a pose, or with a corrupt one, exits 2 naming the file (and the line).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <tuple>

#include "test_support.h"

namespace dualspec {
namespace {

namespace fs = std::filesystem;

using ::dualspec::testing::RunTool;
using ::dualspec::testing::ToolRun;

TEST(ValidateCommandTest, TumFiles) {
  const fs::path dir = testing::ScratchDir("validate_tum");
  const auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
    return (dir / name).string();
  };
  const std::string good =
      write("good.tum", "# timestamp tx ty tz qx qy qz qw\n1.0 0 0 0 0 0 0 1\n3.5 1 2 3 0 0 0 1\n");
  ToolRun run = RunTool("validate --tum " + good, dir / "good.log");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find(good + ": 2 poses, 2.500 s"), std::string::npos) << run.output;

  for (const auto& [name, text, message] :
       {std::make_tuple(std::string("empty.tum"), std::string(""), std::string(": no poses")),
        std::make_tuple(std::string("header.tum"),
                        std::string("# timestamp tx ty tz qx qy qz qw\n"),
                        std::string(": no poses")),
        std::make_tuple(std::string("far.tum"), std::string("1.0 0 1e308 0 0 0 0 1\n"),
                        std::string(":1: column 3 (ty): 1e+308 m is beyond"))}) {
    const std::string file = write(name, text);
    run = RunTool("validate --tum " + file, dir / (name + ".log"));
    EXPECT_EQ(run.exit_code, 2) << name << "\n" << run.output;
    EXPECT_NE(run.output.find(file + message), std::string::npos) << name << "\n" << run.output;
  }
}

TEST(ValidateCommandTest, ACamchainWithABaselineInMillimetresIsWarnedAbout) {
  // Legal (under the 100 m refusal), but no visible + thermal rig: said, with the line.
  const fs::path dir = testing::ScratchDir("validate_baseline");
  std::ifstream in(fs::path(DUALSPEC_SOURCE_DIR) / "data" / "demo" / "camchain.yaml");
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string metres = "-0.0600000]", millimetres = "-60.0000000]";
  ASSERT_NE(text.find(metres), std::string::npos);
  const std::string good = (dir / "good.yaml").string(), bad = (dir / "mm.yaml").string();
  std::ofstream(good) << text;
  std::ofstream(bad) << text.replace(text.find(metres), metres.size(), millimetres);
  ToolRun run = RunTool("validate --camchain " + good, dir / "good.log");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_EQ(run.output.find("centimetres apart"), std::string::npos) << run.output;
  run = RunTool("validate --camchain " + bad, dir / "mm.log");
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find(bad + ":9: cam1.T_cn_cnm1: a baseline of 60"), std::string::npos)
      << run.output;
  EXPECT_NE(run.output.find("a translation in millimetres?"), std::string::npos) << run.output;
}

}  // namespace
}  // namespace dualspec
