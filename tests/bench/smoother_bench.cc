// Budget of the smoothers (docs/smoother.md):
//   - one window update with a 10-state window (add a node, solve, emit + marginalise the oldest
//     with its marginal covariance): <= 2 ms;
//   - the batch smoother on a 1 h dataset (200 Hz IMU, 2 x 1 Hz VO): <= 10 s, and 60 min at most
//     7x the cost of 10 min. The batch is timed without the EKF it starts from (run beforehand)
//     and without the marginal covariances (timed separately: BM_BatchCovariance).
// Run: build-*/tests/bench/smoother_bench --benchmark_repetitions=3
//      --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "estimation/filter/ekf_runner.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "estimation/smoother/allocator_policy.h"
#include "estimation/smoother/batch_smoother.h"
#include "estimation/smoother/window_smoother.h"

namespace dualspec::smoother {
namespace {

// The allocator policy of the `dualspec` executable (its main sets it before anything else),
// so that the figures are what `dualspec estimate --mode batch` gets; before main, like there.
// DUALSPEC_KEEP_MALLOC_DEFAULTS=1 measures glibc's defaults instead.
const bool kAllocatorPolicyApplied = KeepFreedMemoryForLargeSolves();

struct Prepared {
  io::AslDataset dataset;
  filter::EkfRunResult ekf;
};

// The nominal scenario stretched to `minutes` (its VO windows scale, the motion ends at ~98 s and
// the chaser then holds 0.55 m from the target), with the EKF run the smoothers start from.
const Prepared& Dataset(int minutes) {
  static std::map<int, std::unique_ptr<Prepared>> cache;
  auto& p = cache[minutes];
  if (!p) {
    p = std::make_unique<Prepared>();
    ScenarioOptions options;
    options.duration_s = 60.0 * minutes;
    p->dataset = SimulateRendezvous(RendezvousScenario::kNominal, 1, options).dataset;
    p->dataset.ground_truth.reset();  // not needed; saves memory on the hour
    p->ekf = filter::RunEkf(p->dataset, filter::EkfRunOptions());
  }
  return *p;
}

void BM_WindowUpdate(benchmark::State& state) {
  const Prepared& p = Dataset(2);
  SmootherOptions options;
  options.window_size = 10;
  const SmootherGraph graph = BuildGraph(p.dataset, p.ekf.states.front().state.t_ns, options);
  const std::vector<NodeBlocks> initial = InitialNodesFromEkf(p.ekf, p.dataset, graph);
  std::unique_ptr<WindowSmoother> window;
  int next = 0;
  const int num_nodes = static_cast<int>(graph.node_imu.size());
  for (auto _ : state) {
    if (!window || next == num_nodes) {
      state.PauseTiming();
      window = std::make_unique<WindowSmoother>(p.dataset, graph, options);
      for (next = 0; next <= options.window_size; ++next)
        window->PushNode(next, next == 0 ? &initial[0] : nullptr);
      state.ResumeTiming();
    }
    window->PushNode(next, nullptr);
    ++next;
  }
}
BENCHMARK(BM_WindowUpdate)->Unit(benchmark::kMillisecond);

void BM_Batch(benchmark::State& state) {
  const Prepared& p = Dataset(static_cast<int>(state.range(0)));
  SmootherOptions options;
  options.compute_covariance = false;
  size_t nodes = 0;
  SmootherTiming timing;
  for (auto _ : state) {
    const SmootherResult r = RunBatchSmoother(p.dataset, p.ekf, options);
    nodes = r.nodes.size();
    timing = r.timing;
    benchmark::DoNotOptimize(r.final_cost);
  }
  state.counters["nodes"] = static_cast<double>(nodes);
  state.counters["imu_samples"] = static_cast<double>(p.dataset.imu.size());
  // Where the (last repetition's) time went, for the profile in docs/smoother.md.
  double iterations = 0, linear = 0, jacobian = 0, residual = 0, preprocess = 0;
  for (const SolverPass& pass : timing.passes) {
    iterations += pass.iterations;
    linear += pass.linear_solver_s;
    jacobian += pass.jacobian_s;
    residual += pass.residual_s;
    preprocess += pass.preprocessor_s;
  }
  state.counters["allocator_policy"] = kAllocatorPolicyApplied ? 1.0 : 0.0;
  state.counters["passes"] = static_cast<double>(timing.passes.size());
  state.counters["iterations"] = iterations;
  state.counters["build_s"] = timing.build_s;
  state.counters["preprocessor_s"] = preprocess;
  state.counters["linear_s"] = linear;
  state.counters["jacobian_s"] = jacobian;
  state.counters["residual_s"] = residual;
  state.counters["preintegration_s"] = timing.preintegration_s;
  state.counters["outliers_s"] = timing.outliers_s;
}
BENCHMARK(BM_Batch)->Arg(10)->Arg(60)->Unit(benchmark::kSecond)->Iterations(1);

void BM_BatchCovariance(benchmark::State& state) {
  const Prepared& p = Dataset(static_cast<int>(state.range(0)));
  SmootherOptions options;
  for (auto _ : state) {
    const SmootherResult r = RunBatchSmoother(p.dataset, p.ekf, options);
    state.counters["covariance_s"] = r.covariance_seconds;
  }
}
BENCHMARK(BM_BatchCovariance)->Arg(2)->Arg(10)->Unit(benchmark::kSecond)->Iterations(1);

// The former path (ceres::Covariance, SPARSE_QR), for the before/after figure.
void BM_BatchCeresCovariance(benchmark::State& state) {
  const Prepared& p = Dataset(static_cast<int>(state.range(0)));
  SmootherOptions options;
  options.covariance_algorithm = CovarianceAlgorithm::kCeresSparseQr;
  for (auto _ : state) {
    const SmootherResult r = RunBatchSmoother(p.dataset, p.ekf, options);
    state.counters["covariance_s"] = r.covariance_seconds;
  }
}
BENCHMARK(BM_BatchCeresCovariance)->Arg(2)->Arg(10)->Unit(benchmark::kSecond)->Iterations(1);

}  // namespace
}  // namespace dualspec::smoother
