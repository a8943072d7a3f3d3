// Mapping benchmarks on the paper's Fig. 10 size (~24K faces, 19 constraints) and on ~1M faces.
// Single-threaded. Run: build/bench/mapping_bench [--benchmark_filter=24K]

#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cmath>
#include <cstdlib>
#include <memory>

#include "core/mapping/mapping_solver.h"
#include "core/synthetic/photo_scene.h"

// OpenBLAS (behind CHOLMOD) reads OPENBLAS_NUM_THREADS when it is loaded, before main; its idle
// worker threads spin and steal the second core. Pin it to one thread through its API instead.
extern "C" void openblas_set_num_threads(int) __attribute__((weak));

namespace {

using namespace flexi;

// segments x stacks cylinder side plus caps: 2·seg·stacks + 2·seg faces.
PhotoSceneOptions sceneOptions(bool large) {
  PhotoSceneOptions o;
  o.segments = large ? 1024 : 128;
  o.stacks = large ? 488 : 92;
  o.num_constraints = 19;
  return o;
}

struct Fixture {
  PhotoScene scene;
  std::unique_ptr<MappingSolver> solver;
};

Fixture& fixture(bool large) {
  static std::unique_ptr<Fixture> cache[2];
  auto& f = cache[large ? 1 : 0];
  if (!f) {
    if (openblas_set_num_threads) openblas_set_num_threads(1);
    f = std::make_unique<Fixture>();
    f->scene = makePhotoScene(sceneOptions(large));
    auto s = MappingSolver::create(f->scene.model);
    if (!s) std::abort();
    f->solver = std::make_unique<MappingSolver>(std::move(s).value());
    if (!f->solver->setConstraints(f->scene.constraints)) std::abort();
    // Warm up: first-touch page faults of the large buffers belong to setup, not to a re-map.
    for (MappingMode mode : {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine})
      if (!f->solver->solve(mode)) std::abort();
  }
  return *f;
}

void setCounters(benchmark::State& state, const Fixture& f) {
  state.counters["faces"] = f.scene.model.numFaces();
  state.counters["vertices"] = f.scene.model.numVertices();
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  state.counters["peak_rss_MB"] = ru.ru_maxrss / 1024.0;
}

// Full affine mapping from cached distances: weights, moments, coefficient cache, mat-vec.
void affineMapping(benchmark::State& state, bool large) {
  Fixture& f = fixture(large);
  for (auto _ : state) {
    if (!f.solver->setWeightOptions(f.solver->options().weights)) std::abort();  // drop weights and coefficients
    auto m = f.solver->solve(MappingMode::kAffine);
    benchmark::DoNotOptimize(m);
  }
  setCounters(state, f);
}

// One constraint dragged in the image: the cached mat-vec update plus the per-vertex output.
void affineDrag(benchmark::State& state, bool large) {
  Fixture& f = fixture(large);
  if (!f.solver->solve(MappingMode::kAffine)) std::abort();
  // The first image-side change after a mesh-side one builds the coefficient cache; time the
  // steady state of a drag.
  Eigen::Vector2d q = f.scene.constraints[7].image;
  if (!f.solver->moveImagePoint(7, q + Eigen::Vector2d(1, 1)) || !f.solver->solve(MappingMode::kAffine)) std::abort();
  double t = 0;
  for (auto _ : state) {
    t += 0.01;
    if (!f.solver->moveImagePoint(7, q + Eigen::Vector2d(20 * std::sin(t), 20 * std::cos(t)))) std::abort();
    auto m = f.solver->solve(MappingMode::kAffine);
    benchmark::DoNotOptimize(m);
  }
  setCounters(state, f);
}

void similarityMapping(benchmark::State& state, bool large) {
  Fixture& f = fixture(large);
  double iters = 0;
  for (auto _ : state) {
    auto m = f.solver->solve(MappingMode::kSimilarity);
    iters = (*m)->stats.iterations_mean;
    benchmark::DoNotOptimize(m);
  }
  setCounters(state, f);
  state.counters["iterations_mean"] = iters;
}

void globalAffine(benchmark::State& state, bool large) {
  Fixture& f = fixture(large);
  for (auto _ : state) benchmark::DoNotOptimize(f.solver->solve(MappingMode::kGlobalAffine));
  setCounters(state, f);
}

void globalPerspective(benchmark::State& state, bool large) {
  Fixture& f = fixture(large);
  for (auto _ : state) benchmark::DoNotOptimize(f.solver->solve(MappingMode::kGlobalPerspective));
  setCounters(state, f);
}

BENCHMARK_CAPTURE(affineMapping, 24K, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(affineDrag, 24K, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(similarityMapping, 24K, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(globalAffine, 24K, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(globalPerspective, 24K, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(affineMapping, 1M, true)->Unit(benchmark::kMillisecond)->Iterations(5);
BENCHMARK_CAPTURE(affineDrag, 1M, true)->Unit(benchmark::kMillisecond)->Iterations(20);
BENCHMARK_CAPTURE(similarityMapping, 1M, true)->Unit(benchmark::kMillisecond)->Iterations(3);

}  // namespace

BENCHMARK_MAIN();
