// Camera models: Project with and without Jacobians, Unproject, construction (which computes
// the validity limit, or finds it in the per-thread cache), and the Ceres-functor path (model
// built from Jet parameters, autodiff through Project).
// Run with --benchmark_repetitions=5 --benchmark_report_aggregates_only=true for medians.
#include <benchmark/benchmark.h>
#include <ceres/jet.h>

#include <random>
#include <vector>

#include "estimation/models/camera/camera.h"

namespace dualspec {
namespace {

// The demo's visible camera (k3 < 0: the validity limit is a fold) and TUM-VI's fisheye.
template <typename Model>
Eigen::Matrix<double, Model::kNumParams, 1> BenchParams();

template <>
Eigen::Matrix<double, 9, 1> BenchParams<PinholeRadtan<double>>() {
  return (Eigen::Matrix<double, 9, 1>() << 520.0, 518.5, 319.6, 241.3, -0.28, 0.09, 0.0004, -0.0006,
          -0.012)
      .finished();
}

template <>
Eigen::Matrix<double, 8, 1> BenchParams<PinholeEquidistant<double>>() {
  return (Eigen::Matrix<double, 8, 1>() << 190.978, 190.973, 254.932, 256.897, 0.00348238,
          0.000715034, -0.00205323, 0.000202936)
      .finished();
}

constexpr int kNumSamples = 1024;  // cycled through, so that branch prediction cannot memorise

/// Pixels spread over the image and points 0.5..10 m away along their rays.
template <typename Model>
void MakeSamples(const Model& model, std::vector<Eigen::Vector2d>* pixels,
                 std::vector<Eigen::Vector3d>* points) {
  std::mt19937 rng(3);
  const double width = 2.0 * model.params()[2];
  const double height = 2.0 * model.params()[3];
  std::uniform_real_distribution<double> u(0.0, width), v(0.0, height), distance(0.5, 10.0);
  while (static_cast<int>(pixels->size()) < kNumSamples) {
    const Eigen::Vector2d pixel(u(rng), v(rng));
    Eigen::Vector3d bearing;
    if (!model.Unproject(pixel, &bearing)) continue;
    pixels->push_back(pixel);
    points->push_back(distance(rng) * bearing);
  }
}

template <typename Model>
void BM_Project(benchmark::State& state) {
  const Model model(BenchParams<Model>());
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  MakeSamples(model, &pixels, &points);
  int i = 0;
  for (auto _ : state) {
    Eigen::Vector2d pixel;
    benchmark::DoNotOptimize(model.Project(points[i], &pixel));
    benchmark::DoNotOptimize(pixel);
    i = (i + 1) % kNumSamples;
  }
}

template <typename Model>
void BM_ProjectWithJacobians(benchmark::State& state) {
  const Model model(BenchParams<Model>());
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  MakeSamples(model, &pixels, &points);
  int i = 0;
  for (auto _ : state) {
    Eigen::Vector2d pixel;
    Eigen::Matrix<double, 2, 3> d_point;
    Eigen::Matrix<double, 2, Model::kNumParams> d_params;
    benchmark::DoNotOptimize(model.Project(points[i], &pixel, &d_point, &d_params));
    benchmark::DoNotOptimize(pixel);
    benchmark::DoNotOptimize(d_point);
    benchmark::DoNotOptimize(d_params);
    i = (i + 1) % kNumSamples;
  }
}

template <typename Model>
void BM_Unproject(benchmark::State& state) {
  const Model model(BenchParams<Model>());
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  MakeSamples(model, &pixels, &points);
  int i = 0;
  for (auto _ : state) {
    Eigen::Vector3d bearing;
    benchmark::DoNotOptimize(model.Unproject(pixels[i], &bearing));
    benchmark::DoNotOptimize(bearing);
    i = (i + 1) % kNumSamples;
  }
}

/// Construction with new distortion values each time: computes the validity limit.
template <typename Model>
void BM_Construct(benchmark::State& state) {
  std::vector<Eigen::Matrix<double, Model::kNumParams, 1>> param_sets(kNumSamples,
                                                                      BenchParams<Model>());
  for (int i = 0; i < kNumSamples; ++i) param_sets[i][4] *= 1.0 + 1e-6 * i;  // cache misses
  int i = 0;
  for (auto _ : state) {
    const Model model(param_sets[i]);
    benchmark::DoNotOptimize(model.max_valid_angle());
    i = (i + 1) % kNumSamples;
  }
}

/// Construction from the same values again (the per-thread cache hits), as in a Ceres functor.
template <typename Model>
void BM_ConstructCached(benchmark::State& state) {
  const auto params = BenchParams<Model>();
  for (auto _ : state) {
    const Model model(params);
    benchmark::DoNotOptimize(model.max_valid_angle());
  }
}

/// What a Ceres autodiff functor does per residual: build the model from Jet parameters (point
/// and intrinsics both differentiated) and project.
template <template <typename> class CameraModel>
void BM_ProjectJet(benchmark::State& state) {
  constexpr int N = CameraModel<double>::kNumParams;
  using Jet = ceres::Jet<double, 3 + N>;
  const CameraModel<double> model(BenchParams<CameraModel<double>>());
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;
  MakeSamples(model, &pixels, &points);
  Jet params[N];
  for (int j = 0; j < N; ++j) params[j] = Jet(model.params()[j], 3 + j);
  int i = 0;
  for (auto _ : state) {
    Jet p[3];
    for (int j = 0; j < 3; ++j) p[j] = Jet(points[i][j], j);
    Vec2<Jet> pixel;
    benchmark::DoNotOptimize(
        ProjectWithParams<CameraModel>(params, Eigen::Map<const Vec3<Jet>>(p), &pixel));
    benchmark::DoNotOptimize(pixel);
    i = (i + 1) % kNumSamples;
  }
}

BENCHMARK_TEMPLATE(BM_Project, PinholeRadtan<double>);
BENCHMARK_TEMPLATE(BM_ProjectWithJacobians, PinholeRadtan<double>);
BENCHMARK_TEMPLATE(BM_Unproject, PinholeRadtan<double>);
BENCHMARK_TEMPLATE(BM_Construct, PinholeRadtan<double>);
BENCHMARK_TEMPLATE(BM_ConstructCached, PinholeRadtan<double>);
BENCHMARK_TEMPLATE(BM_ProjectJet, PinholeRadtan);
BENCHMARK_TEMPLATE(BM_Project, PinholeEquidistant<double>);
BENCHMARK_TEMPLATE(BM_ProjectWithJacobians, PinholeEquidistant<double>);
BENCHMARK_TEMPLATE(BM_Unproject, PinholeEquidistant<double>);
BENCHMARK_TEMPLATE(BM_Construct, PinholeEquidistant<double>);
BENCHMARK_TEMPLATE(BM_ConstructCached, PinholeEquidistant<double>);
BENCHMARK_TEMPLATE(BM_ProjectJet, PinholeEquidistant);

}  // namespace
}  // namespace dualspec
