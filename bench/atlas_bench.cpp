// Texture atlas generation (segmentation, LSCM, packing) at the paper's 1024 x 1024.
//
//   cmake -S . -B build-bench -G Ninja -DCMAKE_BUILD_TYPE=Release -DFLEXI_BUILD_BENCH=ON
//   ninja -C build-bench atlas_bench
//   ./build-bench/bench/atlas_bench --benchmark_filter=24K
//   ./build-bench/bench/atlas_bench --benchmark_filter=1M    # one iteration, run alone
//
// Targets: 24K faces <= 1 s, 1M faces <= 60 s (wall clock). The counters report the layout's
// quality next to its cost: charts, utilization, stretch (L2, L∞), flipped faces (always 0).
// "CPU" is the whole process's CPU time (charts are parametrized on the TBB pool), which stays
// meaningful when other jobs load the machine; "Time" is wall clock. The shared meshes (Stanford
// bunny, human figure) are skipped when /work/shared/data is absent.
//
// Measured on the shared 2-core development VM (load average ~4 from other jobs), Release:
//   mesh                 faces   wall     CPU      charts  utilization  L2      L∞
//   blob                 24.0K   181 ms   173 ms   16      0.642        1.0015  1.159
//   icosphere            20.5K   164 ms   156 ms   19      0.642        1.0005  1.035
//   capped cylinder      24.4K   172 ms   167 ms   7       0.686        1.0000  1.000
//   Stanford bunny       69.5K   472 ms   432 ms   151     0.552        1.0011  2.130
//   man.off              35.0K   420 ms   405 ms   760     0.472        1.0021  1.900
//   blob                 1.00M   11.8 s   12.0 s   16      0.659        1.0011  1.147   (peak RSS 545 MB)

#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "core/atlas/atlas.h"
#include "core/atlas/lscm.h"
#include "core/io/mesh_reader.h"
#include "core/mesh/primitives.h"

#ifndef FLEXI_SHARED_DATA_DIR
#define FLEXI_SHARED_DATA_DIR "/work/shared/data"
#endif

namespace flexi {
namespace {

// A UV sphere pushed into a lumpy blob: curvature everywhere, irregular vertex degrees. Its own
// UVs are dropped so the atlas is generated.
Mesh blob(int rings, int segments) {
  Mesh m = makeUVSphere(1.0, rings, segments);
  for (Eigen::Index v = 0; v < m.positions.rows(); ++v) {
    const Eigen::Vector3d p = m.positions.row(v).transpose();
    const double r = 1.0 + 0.25 * std::sin(3 * p.x()) * std::sin(2 * p.y() + 1) + 0.15 * std::cos(5 * p.z());
    m.positions.row(v) = (r * p).transpose();
  }
  m.uvs.resize(0, 2);
  m.face_uvs.resize(0, 3);
  return m;
}

const Mesh& blob24K() {
  static const Mesh m = blob(110, 110);  // 23,980 faces
  return m;
}
const Mesh& blob1M() {
  static const Mesh m = blob(708, 708);  // 1,001,112 faces
  return m;
}
const Mesh& icosphere20K() {
  static const Mesh m = makeIcosphere(1.0, 5);  // 20,480 faces
  return m;
}
const Mesh& cylinder24K() {
  static const Mesh m = [] {
    Mesh c = makeCylinder(1.0, 3.0, 200, 60, /*capped=*/true);  // 24,400 faces
    c.uvs.resize(0, 2);
    c.face_uvs.resize(0, 3);
    return c;
  }();
  return m;
}

const Mesh* sharedMesh(const std::string& relative) {
  static std::map<std::string, Mesh> cache;
  auto it = cache.find(relative);
  if (it == cache.end()) {
    Expected<Mesh> m = readMesh(std::string(FLEXI_SHARED_DATA_DIR) + "/meshes/" + relative);
    if (!m) return nullptr;
    it = cache.emplace(relative, std::move(m).value()).first;
  }
  return &it->second;
}

void run(benchmark::State& state, const Mesh& mesh) {
  AtlasOptions options;
  options.size = static_cast<int>(state.range(0));
  AtlasStats stats;
  for (auto _ : state) {
    Expected<Atlas> atlas = generateAtlas(mesh, options);
    if (!atlas) {
      state.SkipWithError(atlas.status().toString().c_str());
      return;
    }
    stats = atlas->stats;
    benchmark::DoNotOptimize(atlas->uvs.data());
  }
  state.counters["faces"] = mesh.numFaces();
  state.counters["charts"] = stats.charts;
  state.counters["utilization"] = stats.utilization;
  state.counters["stretch_l2"] = stats.stretch_l2;
  state.counters["stretch_linf"] = stats.stretch_linf;
  state.counters["flipped"] = stats.flipped_faces;
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  state.counters["peak_rss_MB"] = static_cast<double>(ru.ru_maxrss) / 1024.0;
}

void BM_Atlas(benchmark::State& state, const Mesh& (*mesh)()) { run(state, mesh()); }

void BM_AtlasShared(benchmark::State& state, const char* relative) {
  const Mesh* mesh = sharedMesh(relative);
  if (mesh == nullptr) {
    state.SkipWithError((std::string(relative) + " not found under " FLEXI_SHARED_DATA_DIR).c_str());
    return;
  }
  run(state, *mesh);
}

// LSCM alone on one chart: a spherical cap of 40 degrees (the default cone) cut from an icosphere.
void BM_LscmCap(benchmark::State& state) {
  const Mesh sphere = makeIcosphere(1.0, static_cast<int>(state.range(0)));
  const double cos_cap = std::cos(40.0 * 3.14159265358979 / 180.0);
  Mesh cap;
  std::vector<int32_t> remap(sphere.positions.rows(), -1);
  std::vector<Eigen::Vector3i> tris;
  std::vector<Eigen::Vector3d> pts;
  for (Eigen::Index f = 0; f < sphere.faces.rows(); ++f) {
    const Eigen::Vector3d c = (sphere.positions.row(sphere.faces(f, 0)) + sphere.positions.row(sphere.faces(f, 1)) +
                               sphere.positions.row(sphere.faces(f, 2)))
                                  .transpose()
                                  .normalized();
    if (c.z() < cos_cap) continue;
    Eigen::Vector3i t;
    for (int k = 0; k < 3; ++k) {
      int32_t& r = remap[sphere.faces(f, k)];
      if (r < 0) {
        r = static_cast<int32_t>(pts.size());
        pts.push_back(sphere.positions.row(sphere.faces(f, k)).transpose());
      }
      t[k] = r;
    }
    tris.push_back(t);
  }
  cap.positions.resize(static_cast<Eigen::Index>(pts.size()), 3);
  for (size_t i = 0; i < pts.size(); ++i) cap.positions.row(i) = pts[i].transpose();
  cap.faces.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) cap.faces.row(i) = tris[i].transpose();
  for (auto _ : state) {
    Expected<TexCoords> uv = lscm(cap.positions, cap.faces);
    if (!uv) {
      state.SkipWithError(uv.status().toString().c_str());
      return;
    }
    benchmark::DoNotOptimize(uv->data());
  }
  state.counters["faces"] = cap.numFaces();
}

BENCHMARK(BM_LscmCap)->Arg(6)->Arg(8)->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Atlas, blob24K, blob24K)->Arg(1024)->MeasureProcessCPUTime()->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Atlas, icosphere20K, icosphere20K)
    ->Arg(1024)
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Atlas, cylinder24K, cylinder24K)
    ->Arg(1024)
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_AtlasShared, bunny70K, "stanford_bunny/stanford-bunny.obj")
    ->Arg(1024)
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_AtlasShared, man, "human_figure/man.off")
    ->Arg(1024)
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Atlas, blob1M, blob1M)
    ->Arg(1024)
    ->MeasureProcessCPUTime()
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace
}  // namespace flexi

BENCHMARK_MAIN();
