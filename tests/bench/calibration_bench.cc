// The dual-spectrum solve (initialisation, outlier rounds, covariance, maps) on synthetic
// detections of the example rig: 640x480 visible + 160x120 thermal, 9x6 board.
#include <benchmark/benchmark.h>

#include "calib/dualspec/problem.h"
#include "calib/dualspec/synthetic_observations.h"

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

}  // namespace
}  // namespace dualspec::calib
