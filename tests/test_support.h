// Helpers shared by the test folders.
#pragma once

#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

namespace dualspec::testing {

/// ../shared/data beside the checkout (or $DUALSPEC_SHARED_DATA); empty path when absent, so
/// tests that use real data skip cleanly in a user's checkout.
inline std::filesystem::path SharedDataDir() {
  if (const char* env = std::getenv("DUALSPEC_SHARED_DATA")) {
    if (std::filesystem::is_directory(env)) return env;
  }
  const std::filesystem::path candidate =
      std::filesystem::path(DUALSPEC_SOURCE_DIR).parent_path() / "shared" / "data";
  return std::filesystem::is_directory(candidate) ? candidate : std::filesystem::path();
}

/// A fresh, empty directory under the build tree for a test's files.
inline std::filesystem::path ScratchDir(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::filesystem::path dir = std::filesystem::path(DUALSPEC_BINARY_DIR) / "test_scratch" /
                              (std::string(info->test_suite_name()) + "." + info->name() + "." +
                               name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// What one run of the built dualspec tool did.
struct ToolRun {
  int exit_code = -1;
  std::string output;  ///< stdout and stderr
};

/// Runs `dualspec <args>` (args are passed to the shell as written), capturing its output in log.
inline ToolRun RunTool(const std::string& args, const std::filesystem::path& log) {
  const std::string command =
      std::string(DUALSPEC_TOOL) + " " + args + " > '" + log.string() + "' 2>&1";
  const int status = std::system(command.c_str());
  ToolRun run;
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  std::stringstream ss;
  ss << in.rdbuf();
  run.output = ss.str();
  return run;
}

}  // namespace dualspec::testing

/// Skips the test when ../shared/data/<sub> is not there.
#define DUALSPEC_REQUIRE_SHARED_DATA(sub)                                          \
  const std::filesystem::path shared_data_dir = ::dualspec::testing::SharedDataDir() / (sub); \
  if (::dualspec::testing::SharedDataDir().empty() ||                             \
      !std::filesystem::exists(shared_data_dir))                                  \
  GTEST_SKIP() << "shared data " << (sub) << " not present"
