#include "estimation/io/report_script.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <optional>
#include <random>
#include <sstream>
#include <stdexcept>
#include <system_error>

#include "estimation/io/output_set.h"

namespace dualspec::io {
namespace {

namespace fs = std::filesystem;

std::string ReadWholeFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream contents;
  contents << in.rdbuf();
  return contents.str();
}

/// A fresh folder under the system's temporary directory, removed with this object (and on an
/// interrupt, when no destructor runs).
class TempDir {
 public:
  TempDir() {
    std::random_device device;
    for (int attempt = 0; attempt < 100; ++attempt) {
      path_ = fs::temp_directory_path() /
              ("dualspec_report_" + std::to_string(::getpid()) + "_" + std::to_string(device()));
      std::error_code error;
      if (fs::create_directory(path_, error)) {
        on_interrupt_.emplace(path_);
        return;
      }
    }
    throw std::runtime_error("cannot create a temporary folder for the report");
  }
  ~TempDir() {
    std::error_code error;
    fs::remove_all(path_, error);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
  std::optional<RemovedOnInterrupt> on_interrupt_;
};

}  // namespace

std::string ShellQuote(const std::string& text) {
  std::string quoted = "'";
  for (const char ch : text) quoted += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return quoted + "'";
}

fs::path FindReportScript(const std::string& name) {
  if (const char* env = std::getenv("DUALSPEC_REPORT_SCRIPT_DIR"); env != nullptr && *env != '\0') {
    const fs::path candidate = fs::path(env) / name;
    if (fs::is_regular_file(candidate)) return candidate;
  }
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  if (error) return {};
  // Installed: <prefix>/bin/dualspec -> <prefix>/share/dualspec/<name>.
  const fs::path installed = exe.parent_path().parent_path() / "share" / "dualspec" / name;
  if (fs::is_regular_file(installed)) return installed;
  for (fs::path dir = exe.parent_path(); !dir.empty() && dir != dir.root_path();
       dir = dir.parent_path()) {
    if (fs::is_regular_file(dir / "scripts" / name)) return dir / "scripts" / name;
  }
  return {};
}

std::string DefaultPython() {
  if (const char* env = std::getenv("DUALSPEC_PYTHON"); env != nullptr && *env != '\0') return env;
  return fs::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
}

ScriptRun RunPythonScript(const std::string& python, const fs::path& script,
                          const std::vector<std::string>& arguments) {
  const TempDir temp;
  const fs::path log = temp.path() / "script.log";
  // posix_spawn, not std::system: system() ignores SIGINT in the caller while the child runs,
  // so Ctrl-C (or `timeout -s INT`) during a report would be lost.
  std::vector<std::string> words = {python, script.string()};
  words.insert(words.end(), arguments.begin(), arguments.end());
  std::vector<char*> argv;
  for (std::string& word : words) argv.push_back(word.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  ScriptRun run;
  pid_t child = -1;
  const int spawned = posix_spawnp(&child, python.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) {
    run.exit_code = 127;  // as a shell says of a command it cannot run
    run.output = python + ": " + std::strerror(spawned) + "\n";
    return run;
  }
  const TerminatedOnInterrupt passes_signals_on(child);
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  run.output = ReadWholeFile(log);
  return run;
}

namespace {

std::string MissingScriptProblem(const fs::path& script, const std::string& skip_hint) {
  if (!script.empty() && fs::is_regular_file(script)) return "";
  return "the report script was not found" +
         (script.empty() ? std::string() : " at " + script.string()) +
         "; set DUALSPEC_REPORT_SCRIPT_DIR, or " + skip_hint;
}

}  // namespace

std::string ReportToolsProblem(const fs::path& script, const std::string& python,
                               const std::string& skip_hint) {
  if (std::string problem = MissingScriptProblem(script, skip_hint); !problem.empty())
    return problem;
  // `python -c "import matplotlib"`: the interpreter and the one module every script needs.
  const ScriptRun run = RunPythonScript(python, "-c", {"import matplotlib"});
  if (run.exit_code == 0) return "";
  const std::string what =
      run.exit_code == 127 || run.exit_code == 126 ? "cannot be run" : "cannot import matplotlib";
  return "the report's Python interpreter " + python + " " + what +
         ": install python3-matplotlib (Debian), or name an interpreter that has it with "
         "--python or DUALSPEC_PYTHON, or " +
         skip_hint;
}

std::string RenderHtmlReport(const std::string& json, const fs::path& script,
                             const std::string& python, const std::string& skip_hint) {
  if (std::string problem = MissingScriptProblem(script, skip_hint); !problem.empty())
    throw std::runtime_error(problem);
  const TempDir temp;
  const fs::path data = temp.path() / "report.json";
  const fs::path html = temp.path() / "report.html";
  {
    std::ofstream out(data);
    out << json;
    if (!out) throw std::runtime_error("cannot write " + data.string());
  }
  const ScriptRun run =
      RunPythonScript(python, script, {"--data", data.string(), "--out", html.string()});
  if (run.exit_code != 0 || !fs::is_regular_file(html)) {
    throw std::runtime_error(
        "the report script failed (" + python + " " + script.string() + "):\n" + run.output +
        (run.exit_code == kScriptNoMatplotlib ? "Install python3-matplotlib (Debian), or "
                                              : "To skip the report, ") +
        skip_hint);
  }
  return ReadWholeFile(html);
}

}  // namespace dualspec::io
