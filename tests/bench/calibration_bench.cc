// The dual-spectrum solve (initialisation, outlier rounds, covariance, maps) on synthetic
// detections of the example rig: 640x480 visible + 160x120 thermal, 9x6 board.
#include <benchmark/benchmark.h>

#include <unistd.h>
#include <filesystem>

#include "calib/detect/image_set.h"
#include "calib/dualspec/problem.h"
#include "calib/dualspec/synthetic_observations.h"
#include "calib/render/board_renderer.h"

namespace dualspec::calib {
namespace {

void BM_CalibratePairs(benchmark::State& state) {
  SyntheticSetSpec spec;
  spec.rig = ExampleVisibleThermalRig();
  spec.board = {9, 6, 0.03};
  spec.num_pairs = static_cast<int>(state.range(0));
  spec.noise_px = {0.03, 0.05};
  const SyntheticSet set = SynthesizeObservations(spec);
  CalibrationOptions options;
  options.num_threads = static_cast<int>(state.range(1));
  for (auto _ : state) {
    const CalibrationResult result = Calibrate(set.observations, spec.board, options);
    benchmark::DoNotOptimize(result.residual_variance);
  }
  state.SetLabel(std::to_string(spec.num_pairs) + " pairs, " + std::to_string(options.num_threads) +
                 " threads");
}

BENCHMARK(BM_CalibratePairs)
    ->Args({20, 1})
    ->Args({60, 1})
    ->Args({60, 2})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// What `dualspec calibrate` spends on a 60-pair set (640x480 visible, 160x120 thermal, 9x6
// board): detection of all 120 images and the solve, on `threads` threads. The set is rendered
// once, into a temporary folder, before the timing.
void BM_DetectAndCalibrate60Pairs(benchmark::State& state) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() /
                       ("dualspec_bench_calib_" + std::to_string(static_cast<long>(getpid())));
  CalibrationSetSimulation sim;
  sim.rig = DefaultSimulationRig(160);
  sim.board = {9, 6, 0.04};
  sim.sensors = {DefaultVisibleSensor(), DefaultThermalSensor()};
  sim.num_pairs = 60;
  sim.seed = 7;
  WriteSimulatedCalibrationSet(sim, dir);
  const int threads = static_cast<int>(state.range(0));
  for (auto _ : state) {
    const ImageSet set = ListImageSet(dir);
    ImageSetDetectionOptions detection;
    detection.num_threads = threads;
    detection.progress = [](const DetectionProgress&) {};
    const std::vector<BoardObservation> observations = DetectImageSet(set, detection);
    CalibrationOptions options;
    options.num_threads = threads;
    const CalibrationResult result = Calibrate(observations, set.board, options);
    benchmark::DoNotOptimize(result.residual_variance);
  }
  fs::remove_all(dir);
  state.SetLabel("60 pairs, " + std::to_string(threads) + " threads");
}

BENCHMARK(BM_DetectAndCalibrate60Pairs)
    ->Arg(1)
    ->Arg(2)
    ->Iterations(1)
    ->Repetitions(3)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace
}  // namespace dualspec::calib
