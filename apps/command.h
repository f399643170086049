// The subcommand table of the dualspec tool. Each command lives in its own apps/<name>_command.cc
// and registers itself with DUALSPEC_REGISTER_COMMAND; main.cc dispatches and prints help.
#pragma once

#include <algorithm>
#include <climits>
#include <filesystem>
#include <functional>
#include <iostream>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "estimation/io/numbers.h"

namespace dualspec::app {

struct Command {
  std::string name;
  std::string summary;             ///< one line for `dualspec help`
  std::string usage;               ///< "dualspec <name> --flag VALUE ..." and a short description
  std::vector<std::string> flags;  ///< gflags names this command reads, for `<name> --help`
  std::function<int()> run;        ///< runs after flags are parsed; returns the exit code
};

/// Exit codes shared by every command.
enum ExitCode : int {
  kExitOk = 0,
  kExitFailure = 1,   ///< the job ran but did not succeed (e.g. a check failed)
  kExitBadInput = 2,  ///< unreadable or invalid input; nothing was written
  kExitUsage = 64,    ///< wrong command line
};

std::vector<Command>& CommandRegistry();

/// Says what is wrong with the command line of `dualspec <command>` and where help is; returns
/// kExitUsage.
inline int UsageError(const std::string& command, const std::string& problem) {
  std::cerr << "dualspec " << command << ": " << problem << ". See `dualspec " << command
            << " --help`.\n";
  return kExitUsage;
}

/// --threads: a count, 0 = every core; std::nullopt (a usage error) when negative.
inline std::optional<int> WorkerThreads(int flag) {
  if (flag < 0) return std::nullopt;
  return flag > 0 ? flag : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

/// Checked before any work (a calibration may detect for minutes first), a usage error: OUT
/// exists and is not a folder, is a link to nowhere, is longer than the system allows, or lies
/// below a file. "" if fine.
inline std::string OutFolderProblem(const std::string& out) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const std::string quoted = "--out " + io::QuotedStart(out, 120);
  if (fs::exists(out, ec) && !fs::is_directory(out, ec))
    return quoted + " exists and is not a folder";
  if (!fs::exists(out, ec) && fs::is_symlink(fs::symlink_status(out, ec)))
    return quoted + " is a link that does not resolve";
  if (out.size() >= PATH_MAX) return quoted + " is longer than the system allows";
  for (const fs::path& part : fs::path(out))
    if (part.string().size() > NAME_MAX)
      return quoted + " has a folder name longer than " + std::to_string(NAME_MAX) + " characters";
  for (fs::path parent = fs::path(out).parent_path(); !parent.empty();
       parent = parent.parent_path()) {
    if (fs::exists(parent, ec)) {
      if (!fs::is_directory(parent, ec)) return quoted + ": " + parent.string() + " is a file";
      break;
    }
    if (fs::is_symlink(fs::symlink_status(parent, ec)))
      return quoted + ": " + parent.string() + " is a link that does not resolve";
    if (parent == parent.parent_path()) break;
  }
  return "";
}

/// For the simulators, which overwrite and clean up their own files (view_NNNN images, truth
/// files, a dataset's streams): an existing non-empty OUT must be an earlier simulated set (it
/// has the simulator's `truth_folder`: truth/ for images, sim_truth/ for datasets), so that no
/// one's own images or flight log are replaced. "" if fine.
inline std::string SimulatedSetOutProblem(const std::string& out,
                                          const std::string& truth_folder = "truth") {
  std::error_code ec;
  namespace fs = std::filesystem;
  // What an interrupted run of ours leaves (a staging folder, a temporary file) does not count.
  bool holds_files = false;
  for (auto it = fs::directory_iterator(out, ec); !ec && it != fs::directory_iterator();
       it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.rfind(".dualspec-staging-", 0) != 0 && name.find(".tmp.") == std::string::npos)
      holds_files = true;
  }
  if (holds_files && !fs::is_directory(fs::path(out) / truth_folder, ec))
    return "--out '" + out + "' holds files but no " + truth_folder +
           "/ folder: it is not a set written by a simulator, whose files this run would "
           "replace. Choose a new or empty folder";
  return "";
}

struct CommandRegistrar {
  explicit CommandRegistrar(Command command) { CommandRegistry().push_back(std::move(command)); }
};

#define DUALSPEC_REGISTER_COMMAND(var, ...)                       \
  static const ::dualspec::app::CommandRegistrar var##_registrar( \
      ::dualspec::app::Command{__VA_ARGS__})

}  // namespace dualspec::app
