// dualspec simulate: writes a simulated rendezvous dataset (ASL layout with ground truth and
// sensors.yaml, docs/simulator.md) and prints what it holds.
#include <gflags/gflags.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "apps/command.h"
#include "apps/common_flags.h"
#include "estimation/io/asl_dataset.h"
#include "estimation/io/numbers.h"
#include "estimation/io/output_set.h"
#include "estimation/sim/rendezvous_scenarios.h"

DEFINE_string(scenario, "nominal", "simulated scenario: nominal|washout|dark|power_cycling|static");
DEFINE_double(duration, 0.0, "seconds of data; 0 = the scenario's default (110 s, static 3600 s)");
DEFINE_string(gravity, "0,0,-9.81",
              "gravity in the target frame T, m/s^2, as gx,gy,gz (0,0,0 for free fall)");

namespace dualspec::app {
namespace {

namespace fs = std::filesystem;

// "gx,gy,gz" with strict numbers; false when malformed.
bool ParseVector3(const std::string& text, Eigen::Vector3d* v) {
  std::vector<std::string> parts(1);
  for (char c : text) {
    if (c == ',')
      parts.emplace_back();
    else
      parts.back() += c;
  }
  if (parts.size() != 3) return false;
  for (int i = 0; i < 3; ++i) {
    if (io::ParseDouble(parts[i], &(*v)[i]) != io::ParseStatus::kOk) return false;
  }
  return true;
}

int Usage(const std::string& problem) { return UsageError("simulate", problem); }

void PrintSummary(const SimulatedRendezvous& sim, const fs::path& out) {
  const ScenarioSetup& setup = sim.setup;
  std::printf("%s: scenario %s, seed %llu, %.3f s from t0 = %s s\n", out.string().c_str(),
              ScenarioName(setup.scenario).c_str(), static_cast<unsigned long long>(sim.seed),
              setup.duration_s, io::FormatNanosecondsAsSeconds(setup.trajectory.t0_ns).c_str());
  for (const io::StreamSummary& s : io::SummarizeAslDataset(sim.dataset))
    std::printf("  %s\n", io::FormatStreamSummary(s).c_str());
  for (int c = 0; c < io::kDatasetCameras; ++c) {
    const VoStream& vo = sim.vo[c];
    std::printf(
        "  vo%d (%s): %zu of %zu frames delivered, %zu dropped, %zu unavailable, "
        "%zu outliers, start offset %.3f s\n",
        c, setup.camera_names[c].c_str(), vo.measurements.size(), vo.frames.size(),
        vo.Count(VoFrameStatus::kDropped), vo.Count(VoFrameStatus::kUnavailable), vo.OutlierCount(),
        setup.vo[c].start_offset_s);
  }
  std::printf("  truth: %s (ground truth with biases), %s (per-frame status and outlier flags)\n",
              (out / "state_groundtruth_estimate0" / "data.csv").string().c_str(),
              (out / "sim_truth").string().c_str());
}

int Run() {
  // Every flag is checked before anything touches the disk.
  if (FLAGS_out.empty()) return Usage("--out is required (the dataset folder to write)");
  const std::optional<RendezvousScenario> scenario = ParseScenario(FLAGS_scenario);
  if (!scenario)
    return Usage("unknown --scenario '" + FLAGS_scenario + "' (one of " + ScenarioNameList() + ")");
  // Under a second a dataset has no VO row for the filter to start from.
  if (const std::string problem =
          FlagOutsideRange("duration", FLAGS_duration, 1.0, 1e9, "s (0: the scenario's default)",
                           /*zero_allowed=*/true);
      !problem.empty())
    return Usage(problem);
  ScenarioOptions options;
  options.duration_s = FLAGS_duration;
  if (!ParseVector3(FLAGS_gravity, &options.gravity_T))
    return Usage("--gravity must be three numbers gx,gy,gz (got '" + FLAGS_gravity + "')");
  if (options.gravity_T.norm() > io::kMaxGravity)
    return Usage("--gravity must be a gravity (|g| <= 100 m/s^2), got '" + FLAGS_gravity + "'");
  const ScenarioSetup setup = MakeScenarioSetup(*scenario, options);
  const std::string why = setup.Validate();
  if (!why.empty()) return Usage(why);
  const fs::path out = FLAGS_out;
  if (const std::string problem = OutFolderProblem(out.string()); !problem.empty())
    return Usage(problem);
  // A user's own dataset (a flight log) is never overwritten by simulated streams.
  const std::string not_simulated = SimulatedSetOutProblem(out.string(), "sim_truth");
  if (!not_simulated.empty()) return Usage(not_simulated);

  const SimulatedRendezvous sim = SimulateRendezvous(setup, FLAGS_seed);
  {
    // All or nothing: an interrupted or failed write (a signal, a full disk) leaves an earlier
    // dataset in OUT as it was, not new streams beside its old ground truth.
    io::OutputSet outputs(out, {{"sim_truth", "vo[0-9]+\\.csv|scenario\\.yaml", ""}});
    fs::create_directories(outputs.dir() / "sim_truth");
    io::WriteAslDataset(outputs.dir(), sim.dataset);
    WriteSimulationTruth(outputs.dir(), sim);
    outputs.Commit();
  }
  PrintSummary(sim, out);
  return kExitOk;
}

}  // namespace

DUALSPEC_REGISTER_COMMAND(
    simulate, "simulate", "write a simulated rendezvous dataset (IMU, visible and thermal VO)",
    "dualspec simulate --scenario nominal|washout|dark|power_cycling|static [--seed N] "
    "[--duration S] [--gravity gx,gy,gz] --out DS\n\n"
    "Simulates the TRON-like approach of docs/simulator.md (4 m to 0.55 m, up to 0.75 m/s) with a "
    "200 Hz MEMS IMU and 1 Hz visible (vo0) and thermal (vo1) VO, and writes DS in the ASL "
    "layout: imu0, vo0, vo1, state_groundtruth_estimate0 (pose, velocity and true biases at the "
    "IMU rate), sensors.yaml, and sim_truth/ (per-frame outlier flags and the scenario's "
    "settings). Deterministic per --seed. `static` rests for an hour, for `dualspec imu-noise`.",
    {"scenario", "seed", "duration", "gravity", "out"}, Run);

}  // namespace dualspec::app
