// The EGL backend alone (no AtlasPainter): a procedural ~24K-face cylinder photographed from the
// side (T = perspective projection into a procedural 1280x960 photo, F = distance to the camera,
// so the back half lands behind the front in the D-Buffer), unrolled into one atlas chart with a
// gutter dilated from it. Targets for a full repaint (both passes, painting, composite, dilation,
// readback) on llvmpipe: 512² ≤ 10 ms, 1024² ≤ 30 ms, 4096² ≤ 500 ms. "Time" is wall time, "CPU"
// the whole process's CPU time (llvmpipe's threads included), which says more on a busy machine.
// Run: build/bench/egl_render_bench [--benchmark_filter=Repaint]; FLEXI_EGL_PLATFORM=surfaceless
// or device picks the EGL display (default: auto).

#include <benchmark/benchmark.h>

#ifdef FLEXI_WITH_EGL

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include "core/image/mip_pyramid.h"
#include "core/render/egl/egl_renderer.h"
#include "core/visibility/dbuffer.h"

namespace {

using namespace flexi;
using render::Layer;

constexpr int kImageW = 1280, kImageH = 960;
constexpr int kSegments = 128, kStacks = 92;  // 2 · 128 · 92 = 23,552 faces

MipPyramid makePhoto() {
  LinearImage im;
  im.width = kImageW;
  im.height = kImageH;
  im.rgba.resize(static_cast<size_t>(kImageW) * kImageH * 4);
  for (int j = 0; j < kImageH; ++j)
    for (int i = 0; i < kImageW; ++i) {
      uint16_t* p = im.pixel(i, j);
      p[0] = static_cast<uint16_t>((i * 51) & 0xffff);
      p[1] = static_cast<uint16_t>((j * 68) & 0xffff);
      p[2] = static_cast<uint16_t>(((i ^ j) & 32) ? 60000 : 4000);
      p[3] = 65535;
    }
  return MipPyramid::build(std::move(im));
}

// The cylinder's layer streams for an atlas of side `size` (the chart leaves a 4-texel gutter).
Layer makeLayer(const MipPyramid& photo, int size) {
  Layer layer;
  layer.image = &photo;
  layer.dbuffer_width = kImageW;
  layer.dbuffer_height = kImageH;
  const float margin = 4.0f, span = static_cast<float>(size) - 2 * margin;
  const double distance = 4.0, focal = 1344.0;  // the cylinder (radius 1, height 2) fills ~70% of the height
  auto vertex = [&](int s, int k, Eigen::Vector2f& a, Eigen::Vector2f& t, float& f) {
    const double angle = 2.0 * M_PI * s / kSegments, y = 1.0 - 2.0 * k / kStacks;
    const Eigen::Vector3d p(std::cos(angle), y, std::sin(angle));
    const double z = p.z() + distance;
    a = {margin + span * s / kSegments, margin + span * k / kStacks};
    t = {static_cast<float>(kImageW / 2 + focal * p.x() / z), static_cast<float>(kImageH / 2 - focal * p.y() / z)};
    f = static_cast<float>((p - Eigen::Vector3d(0, 0, -distance)).norm());
  };
  render::LayerGeometry& g = layer.geometry;
  for (int k = 0; k < kStacks; ++k)
    for (int s = 0; s < kSegments; ++s) {
      Eigen::Vector2f a[4], t[4];
      float f[4];
      vertex(s, k, a[0], t[0], f[0]);
      vertex(s + 1, k, a[1], t[1], f[1]);
      vertex(s + 1, k + 1, a[2], t[2], f[2]);
      vertex(s, k + 1, a[3], t[3], f[3]);
      for (const std::array<int, 3>& tri : {std::array{0, 1, 2}, std::array{0, 2, 3}}) {
        for (int c : tri) {
          g.atlas_xy.insert(g.atlas_xy.end(), {a[c].x(), a[c].y()});
          g.image_xy.insert(g.image_xy.end(), {t[c].x(), t[c].y()});
          g.depth.push_back(f[c]);
        }
        // OpenGL's isotropic level of detail of the atlas → image map, and the D-Buffer slack.
        Eigen::Matrix2f A, T;
        A << a[tri[1]] - a[tri[0]], a[tri[2]] - a[tri[0]];
        T << t[tri[1]] - t[tri[0]], t[tri[2]] - t[tri[0]];
        const Eigen::Matrix2f J = T * A.inverse();
        g.face_lod.push_back(std::log2(std::max(J.col(0).norm(), J.col(1).norm())));
        g.face_slack.push_back(faceSlack(t[tri[0]].cast<double>(), t[tri[1]].cast<double>(), t[tri[2]].cast<double>(),
                                         f[tri[0]], f[tri[1]], f[tri[2]]));
      }
    }
  return layer;
}

// Gutter texels take the nearest chart texel.
std::vector<int32_t> makeDilation(int size) {
  std::vector<int32_t> d(static_cast<size_t>(size) * size, -1);
  const int lo = 4, hi = size - 5;
  for (int j = 0; j < size; ++j)
    for (int i = 0; i < size; ++i)
      if (i < lo || i > hi || j < lo || j > hi)
        d[static_cast<size_t>(j) * size + i] = std::clamp(j, lo, hi) * size + std::clamp(i, lo, hi);
  return d;
}

struct Scene {
  MipPyramid photo = makePhoto();
};
const Scene& scene() {
  static const Scene s;
  return s;
}

std::unique_ptr<render::Renderer> rendererOrSkip(benchmark::State& state) {
  render::EglRendererOptions options;
  if (const char* p = std::getenv("FLEXI_EGL_PLATFORM")) {
    if (std::strcmp(p, "surfaceless") == 0) options.platform = render::EglPlatform::kSurfaceless;
    if (std::strcmp(p, "device") == 0) options.platform = render::EglPlatform::kDevice;
  }
  auto r = render::createEglRenderer(options);
  if (!r) {
    state.SkipWithError(r.status().toString().c_str());
    return nullptr;
  }
  state.SetLabel((*r)->name());
  return std::move(r).value();
}

// Both passes, painting, composite, dilation, readback; range(1) = 1 composites over a base image
// (uploaded every frame) instead of the base colour.
void BM_EglRepaint(benchmark::State& state) {
  const int size = static_cast<int>(state.range(0));
  const Layer layer = makeLayer(scene().photo, size);
  const std::vector<int32_t> dilation = makeDilation(size);
  render::AtlasTarget target{size, size};
  target.dilation = &dilation;
  LinearImage base;
  if (state.range(1) != 0) {
    base.width = base.height = size;
    base.rgba.assign(static_cast<size_t>(size) * size * 4, 40000);
    target.base = &base;
  }
  auto r = rendererOrSkip(state);
  if (!r) return;
  int64_t painted = 0;
  for (int warm = 0; warm < 2; ++warm) {  // texture upload, FBO allocation, shader variants
    if (!r->buildDBuffers({&layer, 1})) return state.SkipWithError("buildDBuffers failed");
    auto p = r->paint(target, {&layer, 1});
    if (!p) return state.SkipWithError(p.status().toString().c_str());
    painted = p->painted_texels;
  }
  for (auto _ : state) {
    Status s = r->buildDBuffers({&layer, 1});
    auto p = r->paint(target, {&layer, 1});
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(p);
  }
  state.counters["faces"] = static_cast<double>(layer.geometry.numFaces());
  state.counters["painted_texels"] = static_cast<double>(painted);
}

// Pass 1 and the threshold pass; a one-point visibility query waits for them to finish.
void BM_EglDBuffers(benchmark::State& state) {
  const Layer layer = makeLayer(scene().photo, 1024);
  auto r = rendererOrSkip(state);
  if (!r) return;
  for (auto _ : state) {
    Status s = r->buildDBuffers({&layer, 1});
    // A one-point query waits for the D-Buffer to be finished.
    auto v = r->visible(0, std::vector<float>{1.0f, 1.0f}, std::vector<float>{1.0f});
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(v);
  }
}

// visible() for every cylinder vertex (the feathering query).
void BM_EglVisible(benchmark::State& state) {
  const Layer layer = makeLayer(scene().photo, 1024);
  auto r = rendererOrSkip(state);
  if (!r || !r->buildDBuffers({&layer, 1})) return;
  const std::vector<float>& xy = layer.geometry.image_xy;
  const std::vector<float>& f = layer.geometry.depth;
  for (auto _ : state) {
    auto v = r->visible(0, xy, f);
    benchmark::DoNotOptimize(v);
  }
  state.counters["points"] = static_cast<double>(f.size());
}

BENCHMARK(BM_EglRepaint)
    ->ArgsProduct({{512, 1024, 2048, 4096}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MeasureProcessCPUTime();
BENCHMARK(BM_EglDBuffers)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();
BENCHMARK(BM_EglVisible)->Unit(benchmark::kMillisecond)->UseRealTime()->MeasureProcessCPUTime();

}  // namespace

BENCHMARK_MAIN();

#else

#include <cstdio>

int main() {
  std::puts("this build has no EGL render backend");
  return 0;
}

#endif  // FLEXI_WITH_EGL
