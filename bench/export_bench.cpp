// Export (core/export): a textured GLB, plain and with Draco, and a textured OBJ (OBJ + MTL + PNG
// written to a temporary directory) of UV spheres of 24K and 1M faces, the sizes the export tests
// check for layout (tests/core/export/glb_writer_test.cpp, textured_obj_writer_test.cpp). Counters:
// bytes written and bytes per face. The texture is a 16 x 8 PNG: the time is the mesh's.
//
//   ninja -C build export_bench && ./build/bench/export_bench

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>
#include <string>
#include <vector>

#include "core/export/glb_writer.h"
#include "core/export/textured_obj_writer.h"
#include "core/image/image_io.h"
#include "core/mesh/primitives.h"

namespace flexi {
namespace {

const EncodedImage& texture() {
  static const EncodedImage png = [] {
    Image8 im;
    im.width = 16;
    im.height = 8;
    im.rgba.assign(16 * 8 * 4, 200);
    auto bytes = encodeImage(im);
    return EncodedImage{bytes ? *bytes : std::vector<uint8_t>{}, "image/png"};
  }();
  return png;
}

// 24K faces: makeUVSphere(1, 101, 120); 1M faces: makeUVSphere(1, 501, 1000).
const Mesh& sphere(int64_t rings) {
  static const Mesh small = makeUVSphere(1.0, 101, 120), large = makeUVSphere(1.0, 501, 1000);
  return rings == 101 ? small : large;
}

void BM_WriteGlb(benchmark::State& state, bool draco) {
  const Mesh& mesh = sphere(state.range(0));
  GlbOptions options;
  options.draco = draco;
  size_t bytes = 0;
  for (auto _ : state) {
    auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, texture(), options);
    if (!glb) state.SkipWithError(glb.status().toString().c_str());
    bytes = glb ? glb->size() : 0;
    benchmark::DoNotOptimize(glb);
  }
  state.counters["faces"] = mesh.numFaces();
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["bytes/face"] = static_cast<double>(bytes) / mesh.numFaces();
}
BENCHMARK_CAPTURE(BM_WriteGlb, plain, false)->Arg(101)->Arg(501)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_WriteGlb, draco, true)->Arg(101)->Arg(501)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_WriteTexturedObj(benchmark::State& state) {
  const Mesh& mesh = sphere(state.range(0));
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("flexi_export_bench_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string obj = (dir / "mesh.obj").string();
  for (auto _ : state) {
    const Status st = writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, texture());
    if (!st) state.SkipWithError(st.toString().c_str());
  }
  const double bytes = static_cast<double>(std::filesystem::file_size(obj));
  state.counters["faces"] = mesh.numFaces();
  state.counters["bytes"] = bytes;
  state.counters["bytes/face"] = bytes / mesh.numFaces();
  std::filesystem::remove_all(dir);
}
BENCHMARK(BM_WriteTexturedObj)->Arg(101)->Arg(501)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace flexi

BENCHMARK_MAIN();
