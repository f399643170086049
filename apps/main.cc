// dualspec: one tool, many commands. `dualspec help` lists them; `dualspec <command> --help`
// shows a command's flags.
#include <gflags/gflags.h>
#include <glog/logging.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <fstream>
#include <iostream>
#include <mutex>
#include <new>
#include <sstream>
#include <string>
#include <vector>

#include "apps/command.h"
#include "estimation/io/error.h"
#include "estimation/io/numbers.h"
#include "estimation/io/output_set.h"
#include "estimation/smoother/allocator_policy.h"

namespace dualspec::app {
namespace {

void PrintOverview() {
  std::cout << "dualspec: visible + thermal camera rig calibration and relative navigation\n\n"
               "usage: dualspec <command> [--flag=value ...]\n\ncommands:\n";
  std::vector<const Command*> sorted;
  for (const Command& c : CommandRegistry()) sorted.push_back(&c);
  std::sort(sorted.begin(), sorted.end(),
            [](const Command* a, const Command* b) { return a->name < b->name; });
  std::cout << "  "
            << "help" << std::string(18 - 4, ' ') << "this list\n";
  for (const Command* c : sorted)
    std::cout << "  " << c->name << std::string(c->name.size() < 18 ? 18 - c->name.size() : 1, ' ')
              << c->summary << "\n";
  std::cout << "\n`dualspec <command> --help` shows a command's flags.\n";
}

void PrintCommandHelp(const Command& command) {
  std::cout << command.usage << "\n\nflags:\n";
  for (const std::string& name : command.flags) {
    gflags::CommandLineFlagInfo info;
    if (!gflags::GetCommandLineFlagInfo(name.c_str(), &info)) continue;
    // gflags keeps a double's default as "%.17g" ("0.10000000000000001"); show the shortest
    // text that reads back as the same value ("0.1").
    std::string value = info.default_value;
    if (info.type == "double") value = io::FormatDouble(std::strtod(value.c_str(), nullptr));
    std::cout << "  --" << info.name << " (" << info.type << ", default \"" << value
              << "\")\n      " << info.description << "\n";
  }
}

/// The flags of gflags' --flagfile=F[,G]: one per line, lines not starting with '-' skipped
/// (comments, gflags' per-program file name lines). "" in `problem` unless a file is unreadable.
std::vector<std::string> FlagFileArgs(const std::string& files, int depth, std::string* problem) {
  std::vector<std::string> args;
  std::stringstream list(files);
  for (std::string file; std::getline(list, file, ',');) {
    std::ifstream in(file);
    if (!in) {
      *problem = "--flagfile: cannot read '" + file + "'";
      return {};
    }
    for (std::string line; std::getline(in, line);) {
      const size_t begin = line.find_first_not_of(" \t");
      const size_t end = line.find_last_not_of(" \t\r");
      if (begin == std::string::npos || line[begin] != '-') continue;
      args.push_back(line.substr(begin, end - begin + 1));
    }
  }
  if (depth > 10) *problem = "--flagfile: files include each other more than 10 deep";
  return args;
}

const Command* FindCommand(const std::string& name) {
  for (const Command& c : CommandRegistry())
    if (c.name == name) return &c;
  return nullptr;
}

/// "" when `command` reads flag `name` or no command lists it (glog's --v and the like); else
/// why it is refused: gflags would accept another command's flag, which would then do nothing.
std::string OtherCommandsFlag(const Command& command, const std::string& name) {
  const auto reads = [&](const Command& c) {
    return std::find(c.flags.begin(), c.flags.end(), name) != c.flags.end();
  };
  if (reads(command)) return "";
  std::string owners;
  for (const Command& c : CommandRegistry())
    if (reads(c)) owners += (owners.empty() ? "`" : ", `") + c.name + "`";
  if (owners.empty()) return "";
  return "--" + name + " is not a flag of `" + command.name + "` (it is one of " + owners +
         "), so it would do nothing here; remove it (or name it in --undefok)";
}

/// Where a flag was given: depth 0 the command line (or --fromenv), 1 and more a flag file.
struct FlagUse {
  std::string name;
  int depth = 0;
};

/// What is wrong with the flags, or "" (gflags itself would print an error and exit 1 without
/// pointing to the help), including those of --flagfile files; of --fromenv / --tryfromenv,
/// the names (their values are left to gflags). `seen` collects every flag given, across flag
/// files.
std::string FlagProblem(const Command& command, const std::vector<std::string>& args,
                        std::vector<FlagUse>* seen, int depth = 0,
                        std::vector<std::string> undefok = {}) {
  // Names gflags is told to let pass (--undefok=a,b), here or where the flag file was named.
  for (const std::string& arg : args) {
    for (const char* prefix : {"--undefok=", "-undefok="}) {
      if (arg.rfind(prefix, 0) != 0) continue;
      std::stringstream list(arg.substr(std::strlen(prefix)));
      for (std::string name; std::getline(list, name, ',');) undefok.push_back(name);
    }
  }
  // --undefok also lets another command's flag pass (one flag file for several commands).
  const auto allowed = [&](const std::string& n) {
    return std::find(undefok.begin(), undefok.end(), n) != undefok.end();
  };
  // gflags takes the last of a repeated flag silently (`--mode ekf --mode batch` ran batch), and a
  // flag file's value over one given before the --flagfile. Allowed: the command line overriding
  // a flag file named before it (defaults in a file, the change where it is run).
  const auto repeated = [&](const std::string& flag) -> std::string {
    const auto it = std::find_if(seen->begin(), seen->end(),
                                 [&](const FlagUse& use) { return use.name == flag; });
    if (it == seen->end()) {
      seen->push_back({flag, depth});
      return "";
    }
    if (depth == 0 && it->depth > 0) {
      it->depth = 0;
      return "";
    }
    if (depth > 0 && it->depth == 0)
      return "--" + flag +
             " is given on the command line before a --flagfile that sets it again (the file's "
             "value would win); give it after the --flagfile";
    return "--" + flag + " is given twice; give it once";
  };
  for (size_t i = 0; i < args.size(); ++i) {
    std::string arg = args[i];
    if (arg == "--") break;
    if (arg.size() < 2 || arg[0] != '-') continue;  // not a flag: reported after parsing
    arg.erase(0, arg[1] == '-' ? 2 : 1);
    const size_t eq = arg.find('=');
    const std::string name = arg.substr(0, eq);
    if (name == "fromenv" || name == "tryfromenv") {
      // Flags taken from FLAGS_<name> variables get the command line's checks: gflags would
      // print a bare "ERROR" for an unset one (--fromenv) or an unknown name, and accept another
      // command's flag.
      std::string list;
      if (eq != std::string::npos)
        list = arg.substr(eq + 1);
      else if (i + 1 < args.size() && args[i + 1].rfind('-', 0) != 0)
        list = args[++i];
      else
        return "--" + name + " needs a value (a list of flag names)";
      std::stringstream names(list);
      for (std::string flag; std::getline(names, flag, ',');) {
        if (allowed(flag)) continue;
        gflags::CommandLineFlagInfo info;
        if (!gflags::GetCommandLineFlagInfo(flag.c_str(), &info))
          return "unknown flag '--" + flag + "' (in --" + name + ")";
        if (const std::string other = OtherCommandsFlag(command, flag); !other.empty())
          return other;
        const bool set = std::getenv(("FLAGS_" + flag).c_str()) != nullptr;
        if (name == "fromenv" && !set)
          return "--fromenv names " + flag + ", but the environment has no FLAGS_" + flag;
        if (set)
          if (const std::string twice = repeated(flag); !twice.empty()) return twice;
      }
      continue;
    }
    if (name == "undefok") continue;
    if (name == "flagfile") {
      std::string files;
      if (eq != std::string::npos) {
        files = arg.substr(eq + 1);
      } else if (i + 1 < args.size()) {
        files = args[++i];
      } else {
        return "--flagfile needs a value (string)";
      }
      std::string problem;
      const std::vector<std::string> included = FlagFileArgs(files, depth, &problem);
      if (problem.empty()) problem = FlagProblem(command, included, seen, depth + 1, undefok);
      if (!problem.empty())
        return problem.rfind("--flagfile", 0) == 0 ? problem
                                                   : problem + " (in --flagfile " + files + ")";
      continue;
    }
    gflags::CommandLineFlagInfo info;
    if (!gflags::GetCommandLineFlagInfo(name.c_str(), &info)) {
      if (name.rfind("no", 0) == 0 &&
          gflags::GetCommandLineFlagInfo(name.substr(2).c_str(), &info) && info.type == "bool") {
        // --noflag (gflags takes --noflag=... as well)
        const std::string other = OtherCommandsFlag(command, name.substr(2));
        if (!other.empty() && !allowed(name.substr(2))) return other;
        if (const std::string twice = repeated(name.substr(2)); !twice.empty()) return twice;
        continue;
      }
      if (allowed(name)) continue;
      return "unknown flag '--" + name + "'";
    }
    if (const std::string other = OtherCommandsFlag(command, name);
        !other.empty() && !allowed(name))
      return other;
    if (const std::string twice = repeated(name); !twice.empty()) return twice;
    std::string value;
    if (eq != std::string::npos) {
      value = arg.substr(eq + 1);
    } else if (info.type == "bool") {
      continue;
    } else if (i + 1 < args.size()) {
      value = args[++i];
    } else {
      return "--" + name + " needs a value (" + info.type + ")";
    }
    // Sets it as parsing would (parsing sets it again to the same value); "" when refused.
    if (gflags::SetCommandLineOption(name.c_str(), value.c_str()).empty())
      return "--" + name + ": '" + value + "' is not a valid " + info.type;
  }
  return "";
}

// glog's lines as the tool's own: "dualspec <command>: warning: <text>" for the libraries'
// warnings and errors, no file:line prefix. Progress (INFO) and Ceres' internal warnings (a step
// that failed to evaluate and was retried) only with --v=1 or more.
class CommandLogSink : public google::LogSink {
 public:
  explicit CommandLogSink(std::string command) : command_(std::move(command)) {}

  void send(google::LogSeverity severity, const char* full_filename, const char* base_filename,
            int line, const google::LogMessageTime& time, const char* message,
            size_t message_len) override {
    (void)base_filename, (void)line, (void)time;
    const bool verbose = FLAGS_v > 0;
    // Ceres' own sources (internal/ceres/...), not a checkout that happens to be named so.
    const bool from_ceres = std::strstr(full_filename, "internal/ceres/") != nullptr;
    if (!verbose &&
        (severity < google::GLOG_WARNING || (severity == google::GLOG_WARNING && from_ceres)))
      return;
    const char* label = severity >= google::GLOG_ERROR     ? "error: "
                        : severity == google::GLOG_WARNING ? "warning: "
                                                           : "";
    std::lock_guard<std::mutex> lock(mutex_);
    std::cerr << "dualspec " << command_ << ": " << label << std::string(message, message_len)
              << "\n";
  }

 private:
  const std::string command_;
  std::mutex mutex_;
};

}  // namespace

std::vector<Command>& CommandRegistry() {
  static std::vector<Command> registry;
  return registry;
}

}  // namespace dualspec::app

int main(int argc, char** argv) {
  using namespace dualspec::app;
  // Before the first large allocation: long batch solves reuse freed blocks instead of
  // page-faulting fresh ones every pass (a process-wide setting, so it is made here).
  dualspec::smoother::KeepFreedMemoryForLargeSolves();
  if (argc < 2 || std::strcmp(argv[1], "help") == 0 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "-h") == 0) {
    if (argc >= 3 && FindCommand(argv[2])) {
      PrintCommandHelp(*FindCommand(argv[2]));
      return kExitOk;
    }
    PrintOverview();
    return argc < 2 ? kExitUsage : kExitOk;
  }
  const Command* command = FindCommand(argv[1]);
  if (!command) {
    std::cerr << "dualspec: unknown command '" << argv[1] << "'. Run `dualspec help`.\n";
    return kExitUsage;
  }
  // A command's own --help, before gflags would print every flag of the binary.
  for (int i = 2; i < argc; ++i) {
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0 ||
        std::strcmp(argv[i], "-help") == 0) {
      PrintCommandHelp(*command);
      return kExitOk;
    }
  }
  // Drop the command name so gflags sees only flags; anything left over is an error.
  std::vector<char*> args{argv[0]};
  for (int i = 2; i < argc; ++i) args.push_back(argv[i]);
  std::vector<FlagUse> uses;
  if (const std::string problem =
          FlagProblem(*command, std::vector<std::string>(args.begin() + 1, args.end()), &uses);
      !problem.empty())
    return UsageError(command->name, problem);
  int flag_argc = static_cast<int>(args.size());
  char** flag_argv = args.data();
  gflags::SetUsageMessage(command->usage);
  gflags::ParseCommandLineFlags(&flag_argc, &flag_argv, /*remove_flags=*/true);
  if (flag_argc > 1) {
    std::cerr << "dualspec " << command->name << ": unexpected argument '" << flag_argv[1]
              << "'. Flags are written --name=value; see `dualspec " << command->name
              << " --help`.\n";
    return kExitUsage;
  }
  google::InitGoogleLogging(argv[0]);
  // Through the sink only: no glog-formatted lines on stderr, no log files.
  FLAGS_logtostderr = false;
  FLAGS_stderrthreshold = google::GLOG_FATAL;
  for (google::LogSeverity severity = google::GLOG_INFO; severity < google::NUM_SEVERITIES;
       ++severity)
    google::SetLogDestination(severity, "");
  static CommandLogSink log_sink(command->name);  // registered until exit
  google::AddLogSink(&log_sink);
  try {
    return command->run();
  } catch (const dualspec::io::InputError& e) {
    std::cerr << "dualspec " << command->name << ": error: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::bad_alloc&) {
    std::cerr << "dualspec " << command->name
              << ": error: out of memory. The input (or --duration) is too large for the memory "
                 "this process may use. Free memory, or split the input\n";
    return kExitFailure;
  } catch (const std::exception& e) {
    std::cerr << "dualspec " << command->name
              << ": error: " << dualspec::io::WithoutStagingFolders(e.what()) << "\n";
    return kExitFailure;
  }
}
