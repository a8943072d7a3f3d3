// Synthetic photographs (core/synthetic/photo_render.h): rendering the tests' ground-truth scene
// (makePhotoScene: the tapered, bent cylinder) at its photo size with 2 x 2 samples per pixel, the
// render tests/core/synthetic/photo_render_test.cpp checks for visibility (measured about 0.3 s on
// a 2-core VM).
//
//   ninja -C build photo_render_bench && ./build/bench/photo_render_bench

#include <benchmark/benchmark.h>

#include "core/image/mip_pyramid.h"
#include "core/synthetic/photo_render.h"
#include "core/synthetic/photo_scene.h"
#include "core/synthetic/procedural_texture.h"

namespace flexi {
namespace {

void BM_RenderPhotoScene(benchmark::State& state) {
  const PhotoScene s = makePhotoScene();
  const MipPyramid texture = MipPyramid::build(makeProceduralTexture());
  for (auto _ : state) {
    auto photo = SyntheticPhoto::render(s.object, s.model.uvs, s.model.face_uvs, texture, s.camera,
                                        {s.image_width, s.image_height, 2});
    if (!photo) state.SkipWithError(photo.status().toString().c_str());
    benchmark::DoNotOptimize(photo);
  }
  state.counters["faces"] = s.object.numFaces();
  state.counters["pixels"] = static_cast<double>(s.image_width) * s.image_height;
}
BENCHMARK(BM_RenderPhotoScene)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace flexi

BENCHMARK_MAIN();
