// Reports and plots are drawn by Python scripts (scripts/*.py, matplotlib) that the commands call:
// one way to find a script, pick the interpreter and run it, for every report (calibration,
// comparison, Allan deviation).
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace dualspec::io {

/// scripts/<name>: $DUALSPEC_REPORT_SCRIPT_DIR/<name>, then <prefix>/share/dualspec/<name> beside
/// the installed tool, then scripts/<name> in a folder above the running executable (a build
/// tree inside the source tree). Empty when none exists.
std::filesystem::path FindReportScript(const std::string& name);

/// $DUALSPEC_PYTHON when set; else /usr/bin/python3 when it exists (Debian's python3-matplotlib
/// lives there, while a pyenv or venv python3 may come first on the PATH without it); else
/// python3 from the PATH.
std::string DefaultPython();

/// Exit code of the scripts when matplotlib cannot be imported (scripts/report_common.py).
inline constexpr int kScriptNoMatplotlib = 3;

struct ScriptRun {
  int exit_code = -1;  ///< the script's; 127 when the interpreter cannot be run; -1 killed
  std::string output;  ///< its stdout and stderr
};

/// Runs `python script arguments...` (each argument passed as one word) and waits for it.
ScriptRun RunPythonScript(const std::string& python, const std::filesystem::path& script,
                          const std::vector<std::string>& arguments);

/// Why the report cannot be drawn, checked before the work it reports on (a calibration may
/// take minutes): the script is missing, or `python` cannot run or cannot import matplotlib.
/// "" when it can. `skip_hint` (e.g. "run with --report=false") ends the message.
std::string ReportToolsProblem(const std::filesystem::path& script, const std::string& python,
                               const std::string& skip_hint);

/// Runs `python script --data JSON --out HTML` in a fresh temporary folder and returns the page.
/// Throws std::runtime_error with the script's output when it fails; `skip_hint` (e.g. "run with
/// --report=false") ends the message. Exit code 3 of a script means matplotlib is missing.
std::string RenderHtmlReport(const std::string& json, const std::filesystem::path& script,
                             const std::string& python, const std::string& skip_hint);

/// 'text' quoted for /bin/sh.
std::string ShellQuote(const std::string& text);

}  // namespace dualspec::io
