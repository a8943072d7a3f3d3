// The CPU backend against the formulas of core/render/renderer.h on hand-made layers whose
// result is known exactly.
#include "core/render/cpu/cpu_renderer.h"

#include <gtest/gtest.h>

#include <cmath>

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
