// The EGL and CPU backends paint the same scenes alike (issue requirement): at least 99.5% of
// texels agree on coverage, and the mean colour difference over texels both paint is below
// 1/255. Differences come only from float rounding order and rasterization ties.
#include <gtest/gtest.h>

#include <random>

#include <cmath>

#include "core/mapping/mapping_solver.h"
#include "core/paint/atlas_painter.h"
#include "core/render/cpu/cpu_renderer.h"
#include "core/synthetic/photo_scene.h"
#include "tests/core/render/render_test_util.h"
#ifdef FLEXI_WITH_EGL
#include "core/render/egl/egl_renderer.h"
#endif

namespace flexi::render {
namespace {

struct Agreement {
  double coverage = 0;    // fraction of texels where both agree on alpha > 0
  double mean_diff = 0;   // mean |difference| over RGB channels of texels both paint, in 1/255 units
  int64_t both = 0;
};

Agreement compare(const Image8& a, const Image8& b) {
  Agreement r;
  int64_t agree = 0;
  double diff = 0;
  const size_t n = static_cast<size_t>(a.width) * a.height;
  for (size_t k = 0; k < n; ++k) {
    const bool pa = a.rgba[4 * k + 3] > 0, pb = b.rgba[4 * k + 3] > 0;
    agree += pa == pb;
    if (pa && pb) {
      ++r.both;
      for (int c = 0; c < 3; ++c) diff += std::abs(int(a.rgba[4 * k + c]) - int(b.rgba[4 * k + c]));
    }
  }
  r.coverage = double(agree) / n;
  r.mean_diff = r.both ? diff / (3.0 * r.both) : 0.0;
  return r;
}

std::unique_ptr<Renderer> eglOrSkip() {
#ifdef FLEXI_WITH_EGL
  auto r = createEglRenderer();
  if (r.hasValue()) return std::move(r).value();
  std::cerr << "no EGL context: " << r.status().toString() << "\n";
#endif
  return nullptr;
}

TEST(BackendAgreement, PhotographedCylinderWithAndWithoutDBuffer) {
  auto egl = eglOrSkip();
  if (!egl) GTEST_SKIP() << "no EGL context can be made here (or the build has no EGL backend)";
  PhotoSceneOptions o;
  const PhotoScene scene = makePhotoScene(o);
  auto mapping = computeMapping(scene.model, scene.constraints, MappingMode::kAffine);
  ASSERT_TRUE(mapping.hasValue());
  const MipPyramid photo = MipPyramid::build(test::gradientImage(scene.image_width, scene.image_height));
  AtlasLayout layout{512, 512, &scene.model.uvs, &scene.model.face_uvs};
  auto cpu = createCpuRenderer();
  for (int variant = 0; variant < 3; ++variant) {
    // D-Buffer on, off, and on with local culling (issue 5).
    const bool dbuffer = variant != 1;
    StickerLayerInput s{&photo, &*mapping, dbuffer, {}};
    s.local.enabled = variant == 2;
    auto a = paintAtlas(*cpu, scene.model, layout, {&s, 1});
    auto b = paintAtlas(*egl, scene.model, layout, {&s, 1});
    ASSERT_TRUE(a.hasValue()) << a.status().toString();
    ASSERT_TRUE(b.hasValue()) << b.status().toString();
    const Agreement g = compare(a->atlas, b->atlas);
    std::cout << "dbuffer " << dbuffer << " local " << s.local.enabled << ": coverage agreement " << g.coverage << ", mean colour difference "
              << g.mean_diff << "/255 over " << g.both << " texels (" << egl->name() << ")\n";
    EXPECT_GT(a->painted_texels, 20000);
    EXPECT_GE(g.coverage, 0.995);
    EXPECT_LT(g.mean_diff, 1.0);
  }
}

TEST(BackendAgreement, RandomOverlappingTrianglesTwoWeightedLayers) {
  auto egl = eglOrSkip();
  if (!egl) GTEST_SKIP() << "no EGL context can be made here (or the build has no EGL backend)";
  const MipPyramid p0 = MipPyramid::build(test::gradientImage(300, 200));
  const MipPyramid p1 = MipPyramid::build(test::constantImage(64, 64, {0.2f, 0.7f, 0.4f, 1.0f}));
  Layer layers[2] = {test::randomTriangles(p0, 256, 256, 600, 11), test::randomTriangles(p1, 256, 256, 600, 12)};
  for (Layer& l : layers)
    for (size_t k = 0; k < l.geometry.depth.size(); ++k) l.geometry.weight.push_back(0.1f + float(k % 7));
  LinearImage base = test::gradientImage(256, 256);
  AtlasTarget target{256, 256, &base};
  auto cpu = createCpuRenderer();
  ASSERT_TRUE(cpu->buildDBuffers(layers).isOk());
  ASSERT_TRUE(egl->buildDBuffers(layers).isOk());
  auto a = cpu->paint(target, layers);
  auto b = egl->paint(target, layers);
  ASSERT_TRUE(a.hasValue() && b.hasValue());
  Agreement g = compare(a->atlas, b->atlas);
  std::cout << "random layers: coverage agreement " << g.coverage << ", mean colour difference " << g.mean_diff
            << "/255 over " << g.both << " texels\n";
  EXPECT_GE(g.coverage, 0.995);
  EXPECT_LT(g.mean_diff, 1.0);
  // The per-point query agrees too.
  std::vector<float> xy, f;
  for (int k = 0; k < 5000; ++k) {
    xy.push_back(float((k * 37) % 300) + 0.25f);
    xy.push_back(float((k * 53) % 200) + 0.75f);
    f.push_back(float(k % 50) * 0.1f);
  }
  auto va = cpu->visible(0, xy, f), vb = egl->visible(0, xy, f);
  ASSERT_TRUE(va.hasValue() && vb.hasValue());
  int differ = 0;
  for (size_t k = 0; k < f.size(); ++k) differ += (*va)[k] != (*vb)[k];
  EXPECT_LE(differ, 25) << "of 5000 points";

  // Local culling and view-angle weights (issue 5): random normals and camera directions per
  // corner, so that the facing cosine varies across faces and crosses the threshold inside many.
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  for (int k = 0; k < 2; ++k) {
    Layer& l = layers[k];
    l.local_cull = true;
    l.view_weight = true;
    l.cull_cos = k == 0 ? 0.1f : -0.2f;
    l.geometry.normal.resize(9 * static_cast<size_t>(l.geometry.numFaces()));
    l.geometry.toward.resize(l.geometry.normal.size());
    for (float& x : l.geometry.normal) x = unit(rng);
    for (float& x : l.geometry.toward) x = unit(rng) + 0.5f;
  }
  ASSERT_TRUE(cpu->buildDBuffers(layers).isOk());
  ASSERT_TRUE(egl->buildDBuffers(layers).isOk());
  auto c = cpu->paint(target, layers);
  auto d = egl->paint(target, layers);
  ASSERT_TRUE(c.hasValue() && d.hasValue()) << (c ? d.status() : c.status()).toString();
  EXPECT_LT(c->painted_texels, a->painted_texels * 0.9);  // the culling removed texels
  EXPECT_GT(c->painted_texels, a->painted_texels * 0.2);
  g = compare(c->atlas, d->atlas);
  std::cout << "random layers, culled and view-weighted: coverage agreement " << g.coverage
            << ", mean colour difference " << g.mean_diff << "/255 over " << g.both << " texels\n";
  EXPECT_GE(g.coverage, 0.995);
  EXPECT_LT(g.mean_diff, 1.0);
}

}  // namespace
}  // namespace flexi::render
