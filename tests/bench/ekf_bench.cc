// Real-time budget of the error-state EKF (docs/ekf.md): <= 1 us per IMU sample, <= 5 us per VO
// update; and a 110 s dataset end to end. Run with --benchmark_repetitions for medians; the
// repetitions below report aggregates only.
#include <benchmark/benchmark.h>

#include <vector>

#include "estimation/filter/ekf_runner.h"
#include "estimation/filter/error_state_ekf.h"
#include "estimation/sim/rendezvous_scenarios.h"
#include "tests/filter/ekf_test_util.h"

namespace dualspec::filter {
namespace {

const io::AslDataset& SmallDataset() {
  static const io::AslDataset ds = [] {
    testing::SyntheticConfig c;
    c.duration_s = 20.0;
    return testing::MakeSyntheticData(c).dataset;
  }();
  return ds;
}

NavState StartState(const io::AslDataset& ds) {
  const io::GroundTruthState& g = ds.ground_truth->front();
  NavState x;
  x.t_ns = g.t_ns;
  x.R_T_I = g.T_T_I.R();
  x.p_T_I = g.T_T_I.translation();
  x.v_T_I = g.v_T_I;
  return x;
}

// Nominal state at every sample (preintegration step + Predict); the covariance is brought
// forward once per max_covariance_interval_s (1 s), amortised here as it is in a run without VO.
void BM_EkfPropagatePerImuSample(benchmark::State& state) {
  const io::AslDataset& ds = SmallDataset();
  ErrorStateEkf ekf(ds.sensors.Preintegration(), ds.sensors.cams);
  const Matrix15d P0 = Matrix15d::Identity() * 1e-4;
  ekf.Initialize(StartState(ds), P0);
  size_t k = 0;
  for (auto _ : state) {
    if (k == ds.imu.size()) {  // once per 4000 samples
      state.PauseTiming();
      ekf.Initialize(StartState(ds), P0);
      k = 0;
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(ekf.Propagate(ds.imu[k++]));
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_EkfPropagatePerImuSample)->Repetitions(9)->ReportAggregatesOnly(true);

// A filter 1 s after its last update (200 samples integrated), and a VO row at that instant.
struct UpdateFixture {
  ErrorStateEkf ekf;
  io::VoMeasurement row;
};
UpdateFixture MakeUpdateFixture() {
  const io::AslDataset& ds = SmallDataset();
  UpdateFixture f{ErrorStateEkf(ds.sensors.Preintegration(), ds.sensors.cams), ds.vo[0][1]};
  f.ekf.Initialize(StartState(ds), Matrix15d::Identity() * 1e-4);
  for (const ImuSample& s : ds.imu) {
    f.ekf.Propagate(s);
    if (s.t_ns == f.row.t_ns) break;
  }
  return f;
}

// One update as it happens in a run: covariance brought forward over the 1 s interval (the
// 15x15 transition from the preintegration), gate, Joseph form, injection. Timed on a copy of
// the fixture (the copy of ~5 kB is included).
void BM_EkfVoUpdateAfterOneSecond(benchmark::State& state) {
  const UpdateFixture f = MakeUpdateFixture();
  for (auto _ : state) {
    ErrorStateEkf ekf = f.ekf;
    benchmark::DoNotOptimize(ekf.UpdateOne(f.row));
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_EkfVoUpdateAfterOneSecond)->Repetitions(9)->ReportAggregatesOnly(true);

// The update alone (no interval to close): repeated rows at the same instant.
void BM_EkfVoUpdateOnly(benchmark::State& state) {
  UpdateFixture f = MakeUpdateFixture();
  f.ekf.UpdateOne(f.row);
  for (auto _ : state) {
    benchmark::DoNotOptimize(f.ekf.UpdateOne(f.row));
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_EkfVoUpdateOnly)->Repetitions(9)->ReportAggregatesOnly(true);

// The copy alone, to subtract from BM_EkfVoUpdateAfterOneSecond.
void BM_EkfCopy(benchmark::State& state) {
  const UpdateFixture f = MakeUpdateFixture();
  for (auto _ : state) {
    ErrorStateEkf ekf = f.ekf;
    benchmark::DoNotOptimize(&ekf);
    benchmark::ClobberMemory();
  }
}
BENCHMARK(BM_EkfCopy)->Repetitions(9)->ReportAggregatesOnly(true);

// Covariance at an arbitrary sample (what the runner pays per sample for sigma.csv; not part of
// the real-time path).
void BM_EkfCovarianceQuery(benchmark::State& state) {
  const UpdateFixture f = MakeUpdateFixture();
  for (auto _ : state) benchmark::DoNotOptimize(f.ekf.CurrentCovariance());
}
BENCHMARK(BM_EkfCovarianceQuery)->Repetitions(9)->ReportAggregatesOnly(true);

// The simulator's nominal 110 s approach (22001 IMU samples, ~210 VO rows) through RunEkf, with
// the per-sample records (state + sigma) and covariance records it keeps.
void BM_EkfDataset110s(benchmark::State& state) {
  static const SimulatedRendezvous sim = SimulateRendezvous(RendezvousScenario::kNominal, 1);
  EkfRunOptions options;
  options.variant = state.range(0) == 0 ? FilterVariant::kStandard : FilterVariant::kThesis;
  for (auto _ : state) {
    const EkfRunResult run = RunEkf(sim.dataset, options);
    benchmark::DoNotOptimize(run.states.data());
  }
  state.SetItemsProcessed(state.iterations() * sim.dataset.imu.size());
  state.SetLabel(options.variant == FilterVariant::kStandard ? "standard" : "thesis");
}
BENCHMARK(BM_EkfDataset110s)
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true);

}  // namespace
}  // namespace dualspec::filter
