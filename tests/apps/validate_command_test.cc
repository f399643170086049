// `dualspec validate` end to end on TUM files: a trajectory passes with its pose count and span;
// a file without a pose, or with a corrupt one, exits 2 naming the file (and the line).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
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

}  // namespace
}  // namespace dualspec
