// dualspec compare: the EKF, the window and the batch smoother on one dataset, their metrics side
// by side and an HTML report (docs/smoother.md).
#include <gflags/gflags.h>

#include <cstdio>
#include <filesystem>
#include <iostream>
#include <stdexcept>
#include <string>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "estimation/filter/ekf_runner.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/io/atomic_file.h"
#include "estimation/io/output_set.h"
#include "estimation/io/report_script.h"
#include "estimation/smoother/compare.h"

DEFINE_bool(compare_report, true, "compare: write report.html (needs python3-matplotlib)");
DECLARE_string(python);  // defined with calibrate (one definition per binary)

namespace dualspec::app {
namespace {

namespace fs = std::filesystem;

int Usage(const std::string& problem) { return UsageError("compare", problem); }

std::string ReportPython() { return FLAGS_python.empty() ? io::DefaultPython() : FLAGS_python; }

int Run() {
  filter::EkfRunOptions ekf_options;  // the standard variant
  if (const std::string problem = EkfOptionsFromFlags(&ekf_options); !problem.empty())
    return Usage(problem);
  if (FLAGS_dataset.empty()) return Usage("--dataset is required (an ASL dataset folder)");
  if (FLAGS_out.empty()) return Usage("--out is required (the folder to write the results to)");
  const fs::path out = FLAGS_out;
  if (const std::string problem = OutFolderProblem(out.string()); !problem.empty())
    return Usage(problem);
  fs::path script;
  if (FLAGS_compare_report) {
    script = io::FindReportScript("compare_report.py");
    const std::string problem =
        io::ReportToolsProblem(script, ReportPython(), "run with --compare_report=false");
    if (!problem.empty()) {
      std::cerr << "dualspec compare: error: " << problem << ". Nothing was written.\n";
      return kExitFailure;
    }
  }

  std::vector<std::string> read_warnings;
  io::AslDataset dataset =
      io::ReadAslDatasetForEstimation(FLAGS_dataset, &read_warnings);  // InputError: exit 2
  for (const std::string& w : read_warnings)
    std::cerr << "dualspec compare: warning: " << w << "\n";
  smoother::ComparisonResult result;
  try {
    result = smoother::RunComparison(dataset, ekf_options, smoother::SmootherOptions());
  } catch (const filter::EkfInputError& e) {
    std::cerr << "dualspec compare: error: " << FLAGS_dataset << ": " << e.what()
              << ". Nothing was written.\n";
    return kExitBadInput;
  }
  // Everything formatted (and the report rendered) before the first file is written.
  const std::string csv = smoother::FormatComparisonCsv(result);
  const std::string md = smoother::FormatComparisonMarkdown(result);
  std::string report;
  if (FLAGS_compare_report) {
    try {
      report = io::RenderHtmlReport(smoother::ComparisonReportJson(result, dataset), script,
                                    ReportPython(), "run with --compare_report=false");
    } catch (const std::runtime_error& e) {
      std::cerr << "dualspec compare: error: " << e.what() << "\nNothing was written.\n";
      return kExitFailure;
    }
  }
  // All or nothing (a mode whose run cannot be written leaves OUT as it was).
  std::vector<io::OwnedFiles> owned;  // a mode's optional files an earlier run may have left
  for (const smoother::ModeComparison& m : result.modes) {
    owned.push_back({m.mode, "sigma\\.csv", "sigma_theta"});
    owned.push_back({m.mode, "metrics\\.yaml", "dualspec estimate"});
  }
  owned.push_back({"", "report\\.html", "<title>dualspec compare"});  // --compare_report=false
  io::OutputSet outputs(out, owned);
  for (const smoother::ModeComparison& m : result.modes)
    filter::WriteEkfOutputs(outputs.dir() / m.mode, m.run, m.metrics ? &*m.metrics : nullptr);
  io::WriteFileAtomically(outputs.dir() / "metrics.csv", csv);
  io::WriteFileAtomically(outputs.dir() / "metrics.md", md);
  if (FLAGS_compare_report) io::WriteFileAtomically(outputs.dir() / "report.html", report);
  outputs.Commit();

  std::printf("%s: ekf, window and batch on %s\n%s", out.string().c_str(), FLAGS_dataset.c_str(),
              md.c_str());
  std::printf(
      "  wrote {ekf,window,batch}/{trajectory.tum,sigma.csv,updates.csv%s}, metrics.csv, "
      "metrics.md%s\n",
      result.modes.front().metrics ? ",metrics.yaml" : "",
      FLAGS_compare_report ? ", report.html" : "");
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    compare, "compare", "run ekf, window and batch on a dataset and compare them",
    "dualspec compare --dataset DS --out OUT [--init vo|groundtruth] [--gate_probability P] "
    "[--static_init auto|off] [--compare_report=false]\n\n"
    "Runs the EKF, the sliding-window and the batch smoother over DS and writes each mode's "
    "outputs to OUT/<mode>/ (as `dualspec estimate`), the metrics table OUT/metrics.csv and "
    "OUT/metrics.md (ATE, RPE over 1 s and 10 s, NEES, runtime; metrics need ground truth) and "
    "OUT/report.html (positions against ground truth with the VO rows marked, errors with 3-sigma "
    "bands; needs python3-matplotlib). The EKF's flags are estimate's; the smoothers start from "
    "its run. See docs/smoother.md.",
    {"dataset", "out", "init", "gate_probability", "static_init", "compare_report", "python"}, Run);

}  // namespace dualspec::app
