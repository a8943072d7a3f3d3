// Heat-method geodesics: factorization, 19 distance columns (a typical constraint count), and
// the one-column update of an interactive constraint drag.
//
//   cmake -S . -B build-bench -G Ninja -DCMAKE_BUILD_TYPE=Release -DFLEXI_BUILD_BENCH=ON
//   ninja -C build-bench geodesic_bench
//   ./build-bench/bench/geodesic_bench --benchmark_filter=24K
//   ./build-bench/bench/geodesic_bench --benchmark_filter=1M   # run alone: peak RSS is per process
//
// Targets (single-threaded): at 24K faces factorization <= 100 ms, 19 columns <= 40 ms; at 1M
// faces factorization + 19 columns <= 15 s with peak memory <= 3 GB. "Factorization" is all of
// HeatDistanceSolver::create: the intrinsic Delaunay triangulation (its flips and time are the
// idt_flips / idt_ms counters), both operators and both CHOLMOD factorizations; the columns
// include the bounds (straight line, edge-graph relaxation). OpenBLAS and OpenMP are set
// to one thread before the first CHOLMOD call. Google Benchmark's "CPU" column is this process's
// CPU time, which stays meaningful when other jobs load the machine; "Time" is wall clock.

#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <vector>

#include "core/geodesic/constraint_distances.h"
#include "core/geodesic/heat_distance.h"
#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"

extern "C" {
// Present when the BLAS behind CHOLMOD is OpenBLAS / OpenMP is loaded (weak: absent otherwise).
void openblas_set_num_threads(int) __attribute__((weak));
int openblas_get_num_threads() __attribute__((weak));
void omp_set_num_threads(int) __attribute__((weak));
}

namespace flexi {
namespace {

// A UV sphere pushed into a lumpy blob, welded like a mesh read from a file. Irregular vertex
// degrees (the poles have `segments` neighbours) and curvature everywhere.
WeldedMesh blob(int rings, int segments) {
  Mesh m = makeUVSphere(1.0, rings, segments);
  for (Eigen::Index v = 0; v < m.positions.rows(); ++v) {
    const Eigen::Vector3d p = m.positions.row(v).transpose();
    const double r = 1.0 + 0.25 * std::sin(3 * p.x()) * std::sin(2 * p.y() + 1) + 0.15 * std::cos(5 * p.z());
    m.positions.row(v) = (r * p).transpose();
  }
  return weldByPosition(m);
}

const WeldedMesh& mesh24K() {
  static const WeldedMesh m = blob(110, 110);  // 23,980 faces, 11,992 vertices
  return m;
}
const WeldedMesh& mesh1M() {
  static const WeldedMesh m = blob(708, 708);  // 1,001,112 faces, 500,558 vertices
  return m;
}

std::vector<SurfacePoint> sources(const WeldedMesh& m, int n) {
  std::vector<SurfacePoint> s;
  for (int i = 0; i < n; ++i) {
    if (i % 2 == 0)
      s.push_back(SurfacePoint::atVertex(static_cast<int32_t>((7919LL * i + 13) % m.numVertices())));
    else
      s.push_back(SurfacePoint::inFace(static_cast<int32_t>((104729LL * i + 7) % m.numFaces()),
                                       Eigen::Vector3d(0.2, 0.3, 0.5)));
  }
  return s;
}

void setIntrinsicCounters(benchmark::State& state, const HeatDistanceSolver& solver) {
  const IntrinsicTriangulationStats& st = solver.operators().intrinsicStats();
  state.counters["idt_flips"] = static_cast<double>(st.flips);
  state.counters["idt_ms"] = 1e3 * st.seconds;
}

void setCounters(benchmark::State& state, const WeldedMesh& m) {
  state.counters["faces"] = m.numFaces();
  state.counters["vertices"] = m.numVertices();
  state.counters["blas_threads"] = openblas_get_num_threads ? openblas_get_num_threads() : -1;
  const char* limit = std::getenv("OMP_THREAD_LIMIT");
  state.counters["omp_thread_limit"] = limit ? std::atoi(limit) : -1;
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  state.counters["peak_rss_MB"] = static_cast<double>(ru.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

void BM_Create(benchmark::State& state, const WeldedMesh& (*mesh)()) {
  const WeldedMesh& m = mesh();
  double idt_ms = 0.0;
  for (auto _ : state) {
    auto solver = HeatDistanceSolver::create(m.positions, m.faces);
    if (!solver) {
      state.SkipWithError(solver.status().toString().c_str());
      break;
    }
    idt_ms += 1e3 * solver->operators().intrinsicStats().seconds;
    setIntrinsicCounters(state, *solver);
    benchmark::DoNotOptimize(solver);
  }
  state.counters["idt_ms"] = idt_ms / static_cast<double>(std::max<int64_t>(state.iterations(), 1));
  setCounters(state, m);
}

void BM_Distances19(benchmark::State& state, const WeldedMesh& (*mesh)()) {
  const WeldedMesh& m = mesh();
  const HeatDistanceSolver solver = *HeatDistanceSolver::create(m.positions, m.faces);
  const std::vector<SurfacePoint> src = sources(m, 19);
  for (auto _ : state) {
    Eigen::MatrixXd D = solver.distances(src);
    benchmark::DoNotOptimize(D.data());
  }
  setCounters(state, m);
}

void BM_MoveSource(benchmark::State& state, const WeldedMesh& (*mesh)()) {
  const WeldedMesh& m = mesh();
  const HeatDistanceSolver solver = *HeatDistanceSolver::create(m.positions, m.faces);
  ConstraintDistances d(solver);
  if (!d.setSources(sources(m, 19)).isOk()) state.SkipWithError("setSources failed");
  const std::vector<SurfacePoint> targets = sources(m, 40);
  int k = 0;
  for (auto _ : state) {
    const Status s = d.moveSource(k % 19, targets[20 + k % 20]);
    if (!s.isOk()) state.SkipWithError(s.toString().c_str());
    benchmark::DoNotOptimize(d.columns().data());
    ++k;
  }
  setCounters(state, m);
}

double cpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
double wallSeconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// The whole per-mesh cost at scale: factorization, then 19 columns; the two phases are also
// reported separately (create_s / columns_s wall, *_cpu_s CPU).
void BM_CreateAndDistances19(benchmark::State& state, const WeldedMesh& (*mesh)()) {
  const WeldedMesh& m = mesh();
  const std::vector<SurfacePoint> src = sources(m, 19);
  double create_wall = 0, create_cpu = 0, columns_wall = 0, columns_cpu = 0;
  for (auto _ : state) {
    const double w0 = wallSeconds(), c0 = cpuSeconds();
    auto solver = HeatDistanceSolver::create(m.positions, m.faces);
    if (!solver) {
      state.SkipWithError(solver.status().toString().c_str());
      break;
    }
    const double w1 = wallSeconds(), c1 = cpuSeconds();
    setIntrinsicCounters(state, *solver);
    Eigen::MatrixXd D = solver->distances(src);
    benchmark::DoNotOptimize(D.data());
    create_wall += w1 - w0;
    create_cpu += c1 - c0;
    columns_wall += wallSeconds() - w1;
    columns_cpu += cpuSeconds() - c1;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["create_s"] = create_wall / n;
  state.counters["create_cpu_s"] = create_cpu / n;
  state.counters["columns_s"] = columns_wall / n;
  state.counters["columns_cpu_s"] = columns_cpu / n;
  setCounters(state, m);
}

BENCHMARK_CAPTURE(BM_Create, 24K, mesh24K)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Distances19, 24K, mesh24K)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_MoveSource, 24K, mesh24K)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_CreateAndDistances19, 1M, mesh1M)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace flexi

int main(int argc, char** argv) {
  // Single-threaded targets. OpenBLAS and libgomp read their environment when they are loaded,
  // before main, and CHOLMOD's supernodal factorization asks for 4 OpenMP threads explicitly
  // (num_threads(4)), which only OMP_THREAD_LIMIT caps. So set the variables and re-execute once.
  if (!std::getenv("FLEXI_BENCH_ENV_SET")) {
    setenv("FLEXI_BENCH_ENV_SET", "1", 1);
    setenv("OPENBLAS_NUM_THREADS", "1", 1);
    setenv("OMP_NUM_THREADS", "1", 1);
    setenv("OMP_THREAD_LIMIT", "1", 1);
    execv("/proc/self/exe", argv);  // returns only on failure; then the calls below still apply
  }
  if (openblas_set_num_threads) openblas_set_num_threads(1);
  if (omp_set_num_threads) omp_set_num_threads(1);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
