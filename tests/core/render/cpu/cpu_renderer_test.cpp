// The CPU backend against the formulas of core/render/renderer.h on hand-made layers whose
// result is known exactly.
#include "core/render/cpu/cpu_renderer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "core/raster/triangle_raster.h"
#include "core/visibility/dbuffer.h"
#include "core/visibility/local_culling.h"

#include "tests/core/render/render_test_util.h"

namespace flexi::render {
namespace {

using test::constantImage;
using test::gradientImage;
using test::quad;

TEST(CpuRenderer, ConstantImageFillsEveryTexelWithItsSrgbEncoding) {
  const MipPyramid image = MipPyramid::build(constantImage(32, 32, {0.25f, 0.5f, 0.75f, 1.0f}));
  Layer layer = quad(image, 16, 16, /*depth=*/1.0f);
  auto r = createCpuRenderer();
  ASSERT_TRUE(r->buildDBuffers({&layer, 1}).isOk());
  AtlasTarget target{16, 16};
  auto result = r->paint(target, {&layer, 1});
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  EXPECT_EQ(result->painted_texels, 16 * 16);
  // 16-bit storage rounds 0.25 to 16384/65535; the sRGB encode of that still rounds to the same byte.
  const uint8_t want[4] = {quantize8(linearToSrgb(0.25f)), quantize8(linearToSrgb(0.5f)),
                           quantize8(linearToSrgb(0.75f)), 255};
  for (int j = 0; j < 16; ++j)
    for (int i = 0; i < 16; ++i)
      for (int c = 0; c < 4; ++c) ASSERT_EQ(result->atlas.pixel(i, j)[c], want[c]) << i << "," << j << " c" << c;
}

TEST(CpuRenderer, IdentityMappingReproducesTheImageTexelForTexel) {
  // Atlas and image the same size, T = identity: each texel centre samples the image at a texel
  // centre, where bilinear filtering returns that texel exactly (lod 0).
  const LinearImage base = gradientImage(24, 20);
  const MipPyramid image = MipPyramid::build(base);
  Layer layer = quad(image, 24, 20, 1.0f);
  auto r = createCpuRenderer();
  ASSERT_TRUE(r->buildDBuffers({&layer, 1}).isOk());
  auto result = r->paint(AtlasTarget{24, 20}, {&layer, 1});
  ASSERT_TRUE(result.hasValue());
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 24; ++i)
      for (int c = 0; c < 3; ++c)
        ASSERT_EQ(result->atlas.pixel(i, j)[c], quantize8(linearToSrgb(base.pixel(i, j)[c] / 65535.0f)))
            << i << "," << j;
}

TEST(CpuRenderer, DBufferPaintsOnlyTheSurfaceWithTheLeastF) {
  // Two quads in different halves of the atlas that land on the same image region: the one with
  // F = 1 is visible, the one with F = 2 (behind it in the D-Buffer) is not.
  const MipPyramid image = MipPyramid::build(constantImage(32, 32, {1, 1, 1, 1}));
  Layer front = quad(image, 32, 32, 1.0f, /*atlas x0..x1=*/0, 16);
  Layer back = quad(image, 32, 32, 2.0f, 16, 32);
  Layer both = front;
  test::append(both.geometry, back.geometry);
  auto r = createCpuRenderer();
  ASSERT_TRUE(r->buildDBuffers({&both, 1}).isOk());
  auto on = r->paint(AtlasTarget{32, 32}, {&both, 1});
  ASSERT_TRUE(on.hasValue());
  EXPECT_EQ(on->painted_texels, 16 * 32);
  EXPECT_EQ(on->atlas.pixel(3, 7)[3], 255);
  EXPECT_EQ(on->atlas.pixel(20, 7)[3], 0);
  both.use_dbuffer = false;
  ASSERT_TRUE(r->buildDBuffers({&both, 1}).isOk());
  auto off = r->paint(AtlasTarget{32, 32}, {&both, 1});
  ASSERT_TRUE(off.hasValue());
  EXPECT_EQ(off->painted_texels, 32 * 32);
  // visible() follows the same rule.
  both.use_dbuffer = true;
  ASSERT_TRUE(r->buildDBuffers({&both, 1}).isOk());
  const float xy[4] = {10.0f, 10.0f, 10.0f, 10.0f}, f[2] = {1.0f, 2.0f};
  auto vis = r->visible(0, xy, f);
  ASSERT_TRUE(vis.hasValue());
  EXPECT_EQ((*vis)[0], 1);
  EXPECT_EQ((*vis)[1], 0);
}

TEST(CpuRenderer, UnpaintedTexelsGetTheBaseAndGutterTexelsAreDilated) {
  const MipPyramid image = MipPyramid::build(constantImage(16, 16, {1, 0, 0, 1}));
  Layer layer = quad(image, 16, 16, 1.0f, 0, 8);  // paints the left half only
  auto r = createCpuRenderer();
  ASSERT_TRUE(r->buildDBuffers({&layer, 1}).isOk());
  AtlasTarget target{16, 16};
  target.base_color = {0.0f, 0.0f, 1.0f, 1.0f};
  auto plain = r->paint(target, {&layer, 1});
  ASSERT_TRUE(plain.hasValue());
  EXPECT_EQ(plain->atlas.pixel(12, 3)[2], 255);  // blue base, alpha 0
  EXPECT_EQ(plain->atlas.pixel(12, 3)[3], 0);
  LinearImage base = constantImage(16, 16, {0, 1, 0, 1});
  target.base = &base;
  std::vector<int32_t> dilation(16 * 16, -1);
  dilation[3 * 16 + 15] = 3 * 16 + 2;  // texel (15, 3) takes the composite of (2, 3)
  target.dilation = &dilation;
  auto result = r->paint(target, {&layer, 1});
  ASSERT_TRUE(result.hasValue());
  EXPECT_EQ(result->atlas.pixel(12, 3)[1], 255);  // green base image
  EXPECT_EQ(result->atlas.pixel(12, 3)[0], 0);
  EXPECT_EQ(result->atlas.pixel(15, 3)[0], 255);  // dilated: red sticker, alpha 255
  EXPECT_EQ(result->atlas.pixel(15, 3)[3], 255);
  EXPECT_EQ(result->painted_texels, 8 * 16);  // counted before dilation
}

TEST(CpuRenderer, LayersBlendByTheirWeights) {
  const MipPyramid red = MipPyramid::build(constantImage(8, 8, {1, 0, 0, 1}));
  const MipPyramid blue = MipPyramid::build(constantImage(8, 8, {0, 0, 1, 1}));
  Layer layers[2] = {quad(red, 8, 8, 1.0f), quad(blue, 8, 8, 1.0f)};
  layers[0].geometry.weight.assign(layers[0].geometry.depth.size(), 3.0f);
  layers[1].geometry.weight.assign(layers[1].geometry.depth.size(), 1.0f);
  auto r = createCpuRenderer();
  ASSERT_TRUE(r->buildDBuffers(layers).isOk());
  auto result = r->paint(AtlasTarget{8, 8}, layers);
  ASSERT_TRUE(result.hasValue());
  EXPECT_EQ(result->atlas.pixel(4, 4)[0], quantize8(linearToSrgb(0.75f)));
  EXPECT_EQ(result->atlas.pixel(4, 4)[2], quantize8(linearToSrgb(0.25f)));
  EXPECT_EQ(result->atlas.pixel(4, 4)[3], 255);
}

TEST(CpuRenderer, ResultDoesNotDependOnTheThreadCount) {
  const MipPyramid image = MipPyramid::build(gradientImage(97, 61));
  Layer layer = test::randomTriangles(image, 128, 96, 400, /*seed=*/7);
  auto one = createCpuRenderer(1), two = createCpuRenderer(2);
  ASSERT_TRUE(one->buildDBuffers({&layer, 1}).isOk());
  ASSERT_TRUE(two->buildDBuffers({&layer, 1}).isOk());
  auto a = one->paint(AtlasTarget{128, 96}, {&layer, 1});
  auto b = two->paint(AtlasTarget{128, 96}, {&layer, 1});
  ASSERT_TRUE(a.hasValue() && b.hasValue());
  EXPECT_GT(a->painted_texels, 1000);
  EXPECT_EQ(a->painted_texels, b->painted_texels);
  EXPECT_EQ(a->atlas.rgba, b->atlas.rgba);
}

// renderer.h's rule evaluated texel by texel for every face, with nothing left out: what the
// renderer's face-level rejections (faces mapped entirely outside the image, faces whose corners
// all face away under local culling) must reproduce bit for bit.
Image8 paintByTheRule(const Layer& layer, int W, int H, const Eigen::Vector4f& base_color) {
  const LayerGeometry& g = layer.geometry;
  auto dbuffer = DBuffer::build({g.image_xy, g.depth, g.face_slack}, {1.0, 1.0}, layer.dbuffer_width,
                                layer.dbuffer_height);
  EXPECT_TRUE(dbuffer.hasValue());
  std::vector<float> acc(static_cast<size_t>(W) * H * 5, 0.0f);
  const float iw = float(layer.image->width()), ih = float(layer.image->height());
  for (int64_t f = 0; f < g.numFaces(); ++f) {
    const float* t = &g.image_xy[6 * f];
    const float* d = &g.depth[3 * f];
    const float* nc = &g.normal[9 * f];
    const float* uc = &g.toward[9 * f];
    auto corner = [&](int k) { return Eigen::Vector2d(g.atlas_xy[6 * f + 2 * k], g.atlas_xy[6 * f + 2 * k + 1]); };
    rasterizeTriangle(corner(0), corner(1), corner(2), W, H, [&](int i, int j, const Eigen::Vector3d& b) {
      const float b0 = float(b[0]), b1 = float(b[1]), b2 = float(b[2]);
      const float x = b0 * t[0] + b1 * t[2] + b2 * t[4];
      const float y = b0 * t[1] + b1 * t[3] + b2 * t[5];
      const float fv = b0 * d[0] + b1 * d[1] + b2 * d[2];
      float n[3], u[3];
      for (int k = 0; k < 3; ++k) {
        n[k] = b0 * nc[k] + b1 * nc[3 + k] + b2 * nc[6 + k];
        u[k] = b0 * uc[k] + b1 * uc[3 + k] + b2 * uc[6 + k];
      }
      if (!(facingCos(n, u) > layer.cull_cos)) return;
      if (!(x >= 0.0f && y >= 0.0f && x < iw && y < ih)) return;
      if (!dbuffer->visible({x, y}, fv)) return;
      const Eigen::Vector4f p = layer.image->sample(x, y, g.face_lod[f]);
      float* a = &acc[(static_cast<size_t>(j) * W + i) * 5];
      for (int c = 0; c < 4; ++c) a[c] += p[c];
      a[4] = std::max(a[4], p[3]);
    });
  }
  Image8 out;
  out.width = W;
  out.height = H;
  out.rgba.resize(static_cast<size_t>(W) * H * 4);
  for (size_t k = 0; k < static_cast<size_t>(W) * H; ++k) {
    const float* a = &acc[5 * k];
    const float A = a[4];
    const float inv = a[3] > 0.0f ? 1.0f / a[3] : 0.0f;
    for (int c = 0; c < 3; ++c)
      out.rgba[4 * k + c] = A > 0.0f ? encodeSrgb8(A * (a[c] * inv) + (1.0f - A) * base_color[c]) : encodeSrgb8(base_color[c]);
    out.rgba[4 * k + 3] = A > 0.0f ? quantize8(A) : 0;
  }
  return out;
}

TEST(CpuRenderer, FacesLeftOutWholeAreFacesWhoseEveryTexelTheRuleRejects) {
  const MipPyramid image = MipPyramid::build(gradientImage(97, 61));
  Layer layer = test::randomTriangles(image, 128, 96, 600, /*seed=*/11);
  LayerGeometry& g = layer.geometry;
  const int64_t nf = g.numFaces();
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  // A third of the faces pushed wholly off the image (beyond each side in turn); normals and
  // directions toward the camera: a third facing away at every corner, a third toward, a third
  // random (mixed corners, some texels culled).
  for (int64_t f = 0; f < nf; f += 3) {
    for (int k = 0; k < 3; ++k) {
      float& x = g.image_xy[6 * f + 2 * k];
      float& y = g.image_xy[6 * f + 2 * k + 1];
      switch (f % 4) {
        case 0: x = -1.0f - std::abs(x) * 0.1f; break;
        case 1: x += 200.0f; break;
        case 2: y = -0.5f - std::abs(y) * 0.1f; break;
        default: y += 100.0f; break;
      }
    }
  }
  g.normal.resize(9 * static_cast<size_t>(nf));
  g.toward.resize(9 * static_cast<size_t>(nf));
  int away = 0;
  for (int64_t f = 0; f < nf; ++f) {
    const float kind = float(f % 3);  // 0 away, 1 toward, 2 random
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3f u(unit(rng) * 0.3f, unit(rng) * 0.3f, 1.0f);
      Eigen::Vector3f n(unit(rng) * 0.3f, unit(rng) * 0.3f, kind == 0 ? -1.0f : kind == 1 ? 1.0f : unit(rng));
      for (int c = 0; c < 3; ++c) {
        g.toward[9 * f + 3 * k + c] = u[c];
        g.normal[9 * f + 3 * k + c] = n[c];
      }
    }
    away += kind == 0;
  }
  layer.local_cull = true;
  layer.use_dbuffer = true;
  auto r = createCpuRenderer();
  ASSERT_TRUE(r->buildDBuffers({&layer, 1}).isOk());
  AtlasTarget target{128, 96};
  auto got = r->paint(target, {&layer, 1});
  ASSERT_TRUE(got.hasValue()) << got.status().toString();
  const Image8 want = paintByTheRule(layer, 128, 96, target.base_color);
  EXPECT_GT(away, 150);
  EXPECT_GT(got->painted_texels, 400);
  int64_t want_painted = 0;
  for (size_t k = 3; k < want.rgba.size(); k += 4) want_painted += want.rgba[k] > 0;
  EXPECT_EQ(got->painted_texels, want_painted);
  EXPECT_EQ(got->atlas.rgba, want.rgba) << "the renderer's atlas differs from the rule's, texel by texel";
}

TEST(CpuRenderer, BadInputIsAnErrorNotACrash) {
  const MipPyramid image = MipPyramid::build(constantImage(8, 8, {1, 1, 1, 1}));
  auto r = createCpuRenderer();
  Layer layer = quad(image, 8, 8, 1.0f);
  layer.geometry.depth.pop_back();
  EXPECT_EQ(r->buildDBuffers({&layer, 1}).code(), StatusCode::kInvalidArgument);
  Layer no_image = quad(image, 8, 8, 1.0f);
  no_image.image = nullptr;
  EXPECT_EQ(r->buildDBuffers({&no_image, 1}).code(), StatusCode::kInvalidArgument);
  Layer ok = quad(image, 8, 8, 1.0f);
  ASSERT_TRUE(r->buildDBuffers({&ok, 1}).isOk());
  EXPECT_FALSE(r->paint(AtlasTarget{0, 8}, {&ok, 1}).hasValue());
  Layer two[2] = {ok, ok};
  EXPECT_EQ(r->paint(AtlasTarget{8, 8}, two).status().code(), StatusCode::kFailedPrecondition);
  const float xy[2] = {1, 1}, f[1] = {1};
  EXPECT_FALSE(r->visible(3, xy, f).hasValue());
  AtlasTarget target{8, 8};
  std::vector<int32_t> dilation(64, -1);
  dilation[5] = 64;  // out of range
  target.dilation = &dilation;
  EXPECT_EQ(r->paint(target, {&ok, 1}).status().code(), StatusCode::kInvalidArgument);
  dilation[5] = -2;
  EXPECT_EQ(r->paint(target, {&ok, 1}).status().code(), StatusCode::kInvalidArgument);
  dilation[5] = 6;
  dilation[6] = 7;  // a source that is itself dilated: order-dependent, refused
  EXPECT_EQ(r->paint(target, {&ok, 1}).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace flexi::render
