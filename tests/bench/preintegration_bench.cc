// Cost of one preintegration step with covariance and bias Jacobians (the EKF and the smoothers
// pay it for every IMU sample), and of the bare midpoint step without them
// (IntegrateMidpointStep without Jacobians; PreintegratedImu has no mode without covariance).
// Run with --benchmark_repetitions for a median.
#include <benchmark/benchmark.h>

#include <vector>

#include "estimation/models/imu/preintegration.h"
#include "estimation/sim/imu_synthesis.h"
#include "estimation/sim/smooth_trajectory.h"

namespace dualspec {
namespace {

// Pre-generated realistic samples: the benchmarks measure the step, not the synthesis.
std::vector<ImuSample> BriskSamples(const Eigen::Vector3d& g) {
  const SmoothTrajectory trajectory(SmoothTrajectoryParams::Brisk());
  return SynthesizeImu(trajectory, g, 0, 10000000000LL, 200.0, nullptr, ImuBiasModel(), nullptr);
}

void BM_PreintegrationIntegrateStep(benchmark::State& state) {
  const Eigen::Vector3d g(0.0, 0.0, -9.81);
  const std::vector<ImuSample> samples = BriskSamples(g);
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

void BM_MidpointStepWithoutJacobians(benchmark::State& state) {
  const std::vector<ImuSample> samples = BriskSamples(Eigen::Vector3d(0.0, 0.0, -9.81));
  const Eigen::Vector3d b_g(1e-3, 0, 0), b_a(0, 1e-2, 0);
  PreintegratedDelta delta;
  size_t k = 0;
  for (auto _ : state) {
    if (++k == samples.size()) {  // restart the window (rare: once per 2000 steps)
      delta = PreintegratedDelta();
      k = 1;
    }
    const ImuSample& a = samples[k - 1];
    const ImuSample& b = samples[k];
    delta = IntegrateMidpointStep(delta, a.gyro - b_g, b.gyro - b_g, a.accel - b_a, b.accel - b_a,
                                  1e-9 * static_cast<double>(b.t_ns - a.t_ns));
    benchmark::DoNotOptimize(delta);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_MidpointStepWithoutJacobians)->Repetitions(9)->ReportAggregatesOnly(true);

}  // namespace
}  // namespace dualspec
