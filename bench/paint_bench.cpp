// Full repaint benchmark (issue: 1024² ≤ 30 ms, 512² ≤ 10 ms, 4096² ≤ 500 ms per backend): a
// ~24K-face model with one sticker — both D-Buffer passes, painting, composite, gutter
// dilation, readback of the RGBA8 atlas. The mapping is computed once in setup (it has its own
// benchmarks). Wall time, all hardware threads (TBB for the CPU backend, llvmpipe's own threads
// for EGL). Run: build/bench/paint_bench [--benchmark_filter=cpu]

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <map>
#include <memory>

#include "core/image/mip_pyramid.h"
#include "core/mapping/mapping_solver.h"
#include "core/paint/atlas_painter.h"
#include "core/render/renderer.h"
#include "core/synthetic/photo_scene.h"

namespace {

using namespace flexi;

struct Fixture {
  PhotoScene scene;
  Mapping mapping;
  MipPyramid photo;
};

const Fixture& fixture() {
  static std::unique_ptr<Fixture> f;
  if (!f) {
    f = std::make_unique<Fixture>();
    PhotoSceneOptions o;
    o.segments = 128;  // 2·128·92 + 2·128 = 23,808 faces
    o.stacks = 92;
    f->scene = makePhotoScene(o);
    auto m = computeMapping(f->scene.model, f->scene.constraints, MappingMode::kAffine);
    if (!m) std::abort();
    f->mapping = std::move(m).value();
    // A structured 1280x960 "photo" (content does not change the cost of sampling).
    LinearImage im;
    im.width = f->scene.image_width;
    im.height = f->scene.image_height;
    im.rgba.resize(static_cast<size_t>(im.width) * im.height * 4);
    for (int j = 0; j < im.height; ++j)
      for (int i = 0; i < im.width; ++i) {
        uint16_t* p = im.pixel(i, j);
        p[0] = static_cast<uint16_t>((i * 51) & 0xffff);
        p[1] = static_cast<uint16_t>((j * 68) & 0xffff);
        p[2] = static_cast<uint16_t>(((i ^ j) & 32) ? 60000 : 4000);
        p[3] = 65535;
      }
    f->photo = MipPyramid::build(std::move(im));
  }
  return *f;
}

void repaint(benchmark::State& state, render::RendererKind kind) {
  const Fixture& f = fixture();
  const int size = static_cast<int>(state.range(0));
  render::RendererOptions ro;
  ro.kind = kind;
  auto renderer = render::createRenderer(ro);
  if (!renderer) {
    state.SkipWithError(renderer.status().toString().c_str());
    return;
  }
  AtlasLayout layout{size, size, &f.scene.model.uvs, &f.scene.model.face_uvs};
  auto painter = AtlasPainter::create(f.scene.model, layout, std::nullopt);
  if (!painter) std::abort();
  const StickerLayerInput sticker{&f.photo, &f.mapping, true, {}};  // local culling on: the default
  int64_t painted = 0;
  for (int warm = 0; warm < 2; ++warm) {  // uploads, FBO allocation, first-touch page faults
    auto r = painter->paint(**renderer, {&sticker, 1});
    if (!r) {
      state.SkipWithError(r.status().toString().c_str());
      return;
    }
    painted = r->painted_texels;
  }
  for (auto _ : state) {
    auto r = painter->paint(**renderer, {&sticker, 1});
    benchmark::DoNotOptimize(r);
  }
  state.counters["faces"] = f.scene.model.numFaces();
  state.counters["painted_texels"] = static_cast<double>(painted);
  state.SetLabel((*renderer)->name());
}

void BM_RepaintCpu(benchmark::State& state) { repaint(state, render::RendererKind::kCpu); }
void BM_RepaintEgl(benchmark::State& state) { repaint(state, render::RendererKind::kEgl); }

BENCHMARK(BM_RepaintCpu)->Arg(512)->Arg(1024)->Arg(4096)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_RepaintEgl)->Arg(512)->Arg(1024)->Arg(4096)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
