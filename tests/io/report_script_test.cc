// Finding and running the report scripts (estimation/io/report_script.h) with stand-in scripts,
// so that these tests need python3 but not matplotlib.
#include "estimation/io/report_script.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <stdexcept>
#include <string>

#include "io_test_util.h"
#include "test_support.h"

namespace dualspec::io {
namespace {

namespace fs = std::filesystem;
using testing::ReadText;
using testing::WriteText;

bool PythonRuns() {
  return std::system((ShellQuote(DefaultPython()) + " -c pass > /dev/null 2>&1").c_str()) == 0;
}

// Sets an environment variable for one scope.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) {
      old_ = old;
      had_ = true;
    }
    ::setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() {
    if (had_) {
      ::setenv(name_, old_.c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }

 private:
  const char* name_;
  std::string old_;
  bool had_ = false;
};

TEST(ShellQuote, SurvivesQuotesAndSpaces) {
  EXPECT_EQ(ShellQuote("a b"), "'a b'");
  EXPECT_EQ(ShellQuote("it's"), "'it'\\''s'");
  const fs::path dir = ::dualspec::testing::ScratchDir("quote");
  const fs::path file = dir / "it's here.txt";
  ASSERT_EQ(std::system(("printf x > " + ShellQuote(file.string())).c_str()), 0);
  EXPECT_EQ(ReadText(file), "x");
}

TEST(FindReportScript, PrefersTheEnvironmentFolderThenTheSourceTree) {
  const fs::path dir = ::dualspec::testing::ScratchDir("find");
  WriteText(dir / "calibration_report.py", "# stand-in\n");
  {
    const ScopedEnv env("DUALSPEC_REPORT_SCRIPT_DIR", dir.string());
    EXPECT_EQ(FindReportScript("calibration_report.py"), dir / "calibration_report.py");
    // A name the folder does not hold falls through to the next places.
    EXPECT_EQ(FindReportScript("compare_report.py").filename(), "compare_report.py");
  }
  // The test binary sits in a build tree inside the source tree: scripts/ above it.
  const fs::path found = FindReportScript("compare_report.py");
  ASSERT_FALSE(found.empty());
  EXPECT_TRUE(
      fs::equivalent(found, fs::path(DUALSPEC_SOURCE_DIR) / "scripts" / "compare_report.py"));
  EXPECT_TRUE(FindReportScript("no_such_report.py").empty());
}

TEST(DefaultPython, HonoursDualspecPython) {
  {
    const ScopedEnv env("DUALSPEC_PYTHON", "/opt/python/bin/python3");
    EXPECT_EQ(DefaultPython(), "/opt/python/bin/python3");
  }
  const ScopedEnv unset("DUALSPEC_PYTHON", "");  // empty counts as unset
  const std::string python = DefaultPython();
  EXPECT_TRUE(python == "/usr/bin/python3" || python == "python3") << python;
}

TEST(RunPythonScript, PassesArgumentsAsWordsAndCapturesOutput) {
  if (!PythonRuns()) GTEST_SKIP() << "no python3";
  const fs::path dir = ::dualspec::testing::ScratchDir("run");
  const fs::path script = dir / "echo.py";
  WriteText(script,
            "import sys\n"
            "print('|'.join(sys.argv[1:]))\n"
            "print('to stderr', file=sys.stderr)\n"
            "sys.exit(int(sys.argv[1]))\n");
  ScriptRun run = RunPythonScript(DefaultPython(), script, {"0", "two words", "it's"});
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_NE(run.output.find("0|two words|it's"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("to stderr"), std::string::npos) << run.output;
  run = RunPythonScript(DefaultPython(), script, {"3"});
  EXPECT_EQ(run.exit_code, kScriptNoMatplotlib);
  run = RunPythonScript("/no/such/python3", script, {"0"});
  EXPECT_EQ(run.exit_code, 127);
}

TEST(RenderHtmlReport, ReturnsThePageOrSaysWhyNot) {
  if (!PythonRuns()) GTEST_SKIP() << "no python3";
  const fs::path dir = ::dualspec::testing::ScratchDir("render");
  // A stand-in with the report scripts' interface: --data JSON --out HTML.
  const fs::path good = dir / "good.py";
  WriteText(good,
            "import argparse, json\n"
            "p = argparse.ArgumentParser(); p.add_argument('--data'); p.add_argument('--out')\n"
            "a = p.parse_args()\n"
            "d = json.load(open(a.data))\n"
            "open(a.out, 'w').write('<html>' + str(d['value']) + '</html>')\n");
  EXPECT_EQ(RenderHtmlReport("{\"value\": 42}", good, DefaultPython(), "use --report=false"),
            "<html>42</html>");

  const fs::path no_matplotlib = dir / "no_matplotlib.py";
  WriteText(no_matplotlib, "import sys\nprint('no module named matplotlib')\nsys.exit(3)\n");
  try {
    RenderHtmlReport("{}", no_matplotlib, DefaultPython(), "use --report=false");
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("no module named matplotlib"), std::string::npos) << what;
    EXPECT_NE(what.find("Install python3-matplotlib"), std::string::npos) << what;
    EXPECT_NE(what.find("use --report=false"), std::string::npos) << what;
  }

  try {
    RenderHtmlReport("{}", dir / "missing.py", DefaultPython(), "use --report=false");
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("not found"), std::string::npos) << what;
    EXPECT_NE(what.find("DUALSPEC_REPORT_SCRIPT_DIR"), std::string::npos) << what;
  }
}

}  // namespace
}  // namespace dualspec::io
