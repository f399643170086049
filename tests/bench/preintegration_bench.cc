// Cost of one preintegration step with covariance and bias Jacobians (the EKF and the smoothers
// pay it for every IMU sample). Run with --benchmark_repetitions for a median.
#include <benchmark/benchmark.h>

#include <vector>

#include "estimation/models/imu/preintegration.h"
#include "estimation/sim/imu_synthesis.h"
#include "estimation/sim/smooth_trajectory.h"

namespace dualspec {
namespace {

void BM_PreintegrationIntegrateStep(benchmark::State& state) {
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  const Eigen::Vector3d g(0.0, 0.0, -9.81);
  // Pre-generated realistic samples: the benchmark measures the step, not the synthesis.
  const std::vector<ImuSample> samples =
      SynthesizeImu(trajectory, g, 0, 10000000000LL, 200.0, nullptr, ImuBiasModel(), nullptr);
  PreintegrationParams params;
  params.gravity_T = g;
  params.noise.gyroscope_noise_density = 1.7e-4;
  params.noise.accelerometer_noise_density = 2e-3;
  PreintegratedImu pim(params, Eigen::Vector3d(1e-3, 0, 0), Eigen::Vector3d(0, 1e-2, 0));
  size_t k = 0;
  pim.Add(samples[0]);
  for (auto _ : state) {
    if (++k == samples.size()) {  // restart the window (rare: once per 2000 steps)
      state.PauseTiming();
      pim.Reset(pim.LinearizationBias().b_g, pim.LinearizationBias().b_a);
      k = 0;
      pim.Add(samples[0]);
      k = 1;
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(pim.Add(samples[k]));
    benchmark::ClobberMemory();
  }
  benchmark::DoNotOptimize(pim.Covariance());
}
BENCHMARK(BM_PreintegrationIntegrateStep)->Repetitions(9)->ReportAggregatesOnly(true);

}  // namespace
}  // namespace dualspec
