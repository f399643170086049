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
  std::filesystem::path dir =
      std::filesystem::path(DUALSPEC_BINARY_DIR) / "test_scratch" /
      (std::string(info->test_suite_name()) + "." + info->name() + "." + name);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

/// The whole file as bytes; empty when it cannot be read.
inline std::string ReadText(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

/// Occurrences of `what` in `text` (overlapping ones counted).
inline int CountOf(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

/// Debian's chromium; report tests skip when it is absent.
inline constexpr const char* kChromium = "/usr/bin/chromium";

/// Runs headless Chromium with `arguments` (e.g. "--dump-dom file://..."), its own profile in
/// `scratch`, stdout to `stdout_file`, stderr appended to scratch/chromium.log, under a 3 min
/// time limit; returns the shell's exit status (0 on success).
inline int RunHeadlessChromium(const std::filesystem::path& scratch, const std::string& arguments,
                               const std::filesystem::path& stdout_file) {
  const std::string command =
      "timeout 180 " + std::string(kChromium) +
      " --headless --no-sandbox --disable-gpu --disable-background-networking"
      " --disable-component-update --disable-sync --no-first-run --disable-extensions"
      " --user-data-dir='" +
      (scratch / "profile").string() + "' " + arguments + " > '" + stdout_file.string() +
      "' 2>> '" + (scratch / "chromium.log").string() + "'";
  return std::system(command.c_str());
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
  run.output = ReadText(log);
  return run;
}

}  // namespace dualspec::testing

/// Skips the test when ../shared/data/<sub> is not there.
#define DUALSPEC_REQUIRE_SHARED_DATA(sub)                                                        \
  const std::filesystem::path shared_data_dir = ::dualspec::testing::SharedDataDir() / (sub);    \
  if (::dualspec::testing::SharedDataDir().empty() || !std::filesystem::exists(shared_data_dir)) \
  GTEST_SKIP() << "shared data " << (sub) << " not present"
