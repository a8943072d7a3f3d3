// The EGL backend against the formulas of core/render/renderer.h on hand-made scenes whose result
// is known: pass 1 (least F, ties, slack), pass 2 (sampling, visibility, weights), composite,
// dilation, exact sRGB encoding, errors, and use from several threads.
#include <gtest/gtest.h>

#ifdef FLEXI_WITH_EGL

#include <cmath>
#include <thread>
#include <vector>

#include "core/render/egl/egl_context.h"
#include "core/render/egl/egl_renderer.h"
#include "core/render/egl/gl_util.h"
#include "tests/core/render/render_test_util.h"

namespace flexi::render {
namespace {

using test::constantImage;
using test::gradientImage;

// No context at all (unimplemented) skips; any other failure to create the renderer (GLSL that
// does not compile, GL errors) is a test failure.
#define SKIP_OR_FAIL_WITHOUT(status)                                                                  \
  do {                                                                                                \
    const Status& s_ = (status);                                                                      \
    if (s_.code() == StatusCode::kUnimplemented) GTEST_SKIP() << "no EGL context: " << s_.toString(); \
    FAIL() << s_.toString();                                                                          \
  } while (0)

// One renderer for the suite (context creation and shader compilation cost ~0.1 s on llvmpipe).
class EglRendererTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto r = createEglRenderer();
    if (r.hasValue())
      renderer_ = std::move(r).value().release();
    else
      why_ = r.status();
  }
  static void TearDownTestSuite() {
    delete renderer_;
    renderer_ = nullptr;
  }
  void SetUp() override {
    if (renderer_ == nullptr) SKIP_OR_FAIL_WITHOUT(why_);
  }
  Renderer& r() { return *renderer_; }

  static Renderer* renderer_;
  static Status why_;
};
Renderer* EglRendererTest::renderer_ = nullptr;
Status EglRendererTest::why_;

// A face with per-corner atlas and image positions and depths.
void addFace(LayerGeometry& g, std::initializer_list<Eigen::Vector2f> atlas,
             std::initializer_list<Eigen::Vector2f> image, std::initializer_list<float> depth, float slack = 0.0f,
             float lod = 0.0f) {
  for (const Eigen::Vector2f& a : atlas) g.atlas_xy.insert(g.atlas_xy.end(), {a.x(), a.y()});
  for (const Eigen::Vector2f& t : image) g.image_xy.insert(g.image_xy.end(), {t.x(), t.y()});
  g.depth.insert(g.depth.end(), depth);
  g.face_slack.push_back(slack);
  g.face_lod.push_back(lod);
}

// Two faces mapping atlas rectangle a0..a1 onto image rectangle t0..t1 with constant F.
void addQuad(LayerGeometry& g, Eigen::Vector2f a0, Eigen::Vector2f a1, Eigen::Vector2f t0, Eigen::Vector2f t1, float f,
             float slack = 0.0f, float lod = 0.0f) {
  const Eigen::Vector2f A[4] = {a0, {a1.x(), a0.y()}, a1, {a0.x(), a1.y()}};
  const Eigen::Vector2f T[4] = {t0, {t1.x(), t0.y()}, t1, {t0.x(), t1.y()}};
  addFace(g, {A[0], A[1], A[2]}, {T[0], T[1], T[2]}, {f, f, f}, slack, lod);
  addFace(g, {A[0], A[2], A[3]}, {T[0], T[2], T[3]}, {f, f, f}, slack, lod);
}

Layer layerOf(const MipPyramid& image, bool use_dbuffer = true) {
  Layer layer;
  layer.image = &image;
  layer.dbuffer_width = image.width();
  layer.dbuffer_height = image.height();
  layer.use_dbuffer = use_dbuffer;
  return layer;
}

uint8_t srgb8(float linear) { return quantize8(linearToSrgb(linear)); }

// The 16-bit storage value of a straight colour channel, as renderer.h's composite reads it.
float unit16(uint16_t v) { return v * (1.0f / 65535.0f); }

Expected<PaintResult> paintOne(Renderer& r, const AtlasTarget& target, const Layer& layer) {
  FLEXI_RETURN_IF_ERROR(r.buildDBuffers({&layer, 1}));
  return r.paint(target, {&layer, 1});
}

TEST_F(EglRendererTest, NameSaysEglAndTheGlRenderer) {
  const std::string name = r().name();
  EXPECT_EQ(name.rfind("egl (", 0), 0u) << name;
  EXPECT_EQ(name.back(), ')') << name;
  EXPECT_GT(name.size(), 7u);
}

TEST(EglRendererCreate, EachPlatformGivesAContextOrSaysWhy) {
  for (EglPlatform p : {EglPlatform::kAuto, EglPlatform::kSurfaceless, EglPlatform::kDevice}) {
    auto r = createEglRenderer({.platform = p});
    if (!r.hasValue()) {
      EXPECT_EQ(r.status().code(), StatusCode::kUnimplemented) << r.status().toString();
      EXPECT_FALSE(r.status().message().empty());
      std::cerr << "platform " << int(p) << ": " << r.status().toString() << "\n";
      continue;
    }
    // A second renderer on the same display is independent: destroying one leaves the other usable.
    auto other = createEglRenderer({.platform = p});
    ASSERT_TRUE(other.hasValue()) << other.status().toString();
    r->reset();
    const MipPyramid image = MipPyramid::build(constantImage(4, 4, {1, 1, 1, 1}));
    Layer layer = layerOf(image);
    addQuad(layer.geometry, {0, 0}, {4, 4}, {0, 0}, {4, 4}, 1.0f);
    auto painted = paintOne(**other, AtlasTarget{4, 4}, layer);
    ASSERT_TRUE(painted.hasValue()) << painted.status().toString();
    EXPECT_EQ(painted->painted_texels, 16);
  }
  auto any = createEglRenderer();
  if (!any.hasValue()) SKIP_OR_FAIL_WITHOUT(any.status());
}

// allow_software = false gives a GPU renderer or says that only software rasterizers are there.
TEST(EglRendererCreate, SoftwareCanBeRefused) {
  auto any = createEglRenderer();
  if (!any.hasValue()) SKIP_OR_FAIL_WITHOUT(any.status());
  for (EglPlatform p : {EglPlatform::kAuto, EglPlatform::kDevice, EglPlatform::kSurfaceless}) {
    auto gpu = createEglRenderer({.platform = p, .allow_software = false});
    if (gpu.hasValue()) {
      EXPECT_EQ((*gpu)->name().find("llvmpipe"), std::string::npos) << (*gpu)->name();
    } else {
      EXPECT_EQ(gpu.status().code(), StatusCode::kUnimplemented) << gpu.status().toString();
    }
    if ((*any)->name().find("llvmpipe") != std::string::npos && p == EglPlatform::kSurfaceless) {
      ASSERT_FALSE(gpu.hasValue()) << "surfaceless Mesa here is llvmpipe";
      EXPECT_NE(gpu.status().message().find("software"), std::string::npos) << gpu.status().message();
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Pass 1 and visible()

// Image and D-Buffer 16 x 16. Face 0 covers the whole image with F = 4; face 1, drawn after it,
// covers the left half with F = 1: the lower F wins where both are, whatever the order.
TEST_F(EglRendererTest, LeastFWinsAndVisibleSaysSo) {
  const MipPyramid image = MipPyramid::build(constantImage(16, 16, {1, 1, 1, 1}));
  for (bool front_first : {false, true}) {
    Layer layer = layerOf(image);
    auto back = [&] { addQuad(layer.geometry, {0, 0}, {16, 16}, {0, 0}, {16, 16}, 4.0f); };
    auto front = [&] { addQuad(layer.geometry, {0, 0}, {8, 16}, {0, 0}, {8, 16}, 1.0f); };
    if (front_first) {
      front();
      back();
    } else {
      back();
      front();
    }
    ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
    // Left half: F = 1 visible, F = 4 hidden; right half: F = 4 visible, larger hidden.
    const std::vector<float> xy = {3.5f, 5.5f, 3.5f, 5.5f, 12.5f, 5.5f, 12.5f, 5.5f, 12.5f, 5.5f};
    const std::vector<float> f = {1.0f, 4.0f, 4.0f, 4.1f, 1.0f};
    auto v = r().visible(0, xy, f);
    ASSERT_TRUE(v.hasValue()) << v.status().toString();
    EXPECT_EQ(*v, (std::vector<uint8_t>{1, 0, 1, 0, 1})) << "front first " << front_first;
  }
}

// The winner's slack widens the test, and the largest over the 3x3 pixels around c counts.
TEST_F(EglRendererTest, SlackOfTheWinnerAndItsNeighboursWidensTheTest) {
  const MipPyramid image = MipPyramid::build(constantImage(16, 16, {1, 1, 1, 1}));
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {16, 16}, {0, 0}, {16, 16}, 10.0f, /*slack=*/0.25f);
  // A small face over pixel (8, 8) only (its centre 8.5, 8.5), F = 5, slack 3.
  addFace(layer.geometry, {{0, 0}, {1, 0}, {0, 1}}, {{8.1f, 8.1f}, {9.2f, 8.1f}, {8.1f, 9.2f}}, {5, 5, 5}, 3.0f);
  ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
  const std::vector<float> xy = {
      8.5f,  8.5f,  // on the small face: B = 5, slack 3
      8.5f,  8.5f,  //
      9.5f,  8.5f,  // neighbour: B = 10, slack max(0.25, 3)
      9.5f,  8.5f,  //
      11.5f, 8.5f,  // two pixels away: slack 0.25
      11.5f, 8.5f,  //
  };
  const std::vector<float> f = {7.9f, 8.1f, 12.9f, 13.1f, 10.2f, 10.3f};
  auto v = r().visible(0, xy, f);
  ASSERT_TRUE(v.hasValue()) << v.status().toString();
  EXPECT_EQ(*v, (std::vector<uint8_t>{1, 0, 1, 0, 1, 0}));
}

// Equal F: the lower face index wins, seen through its slack.
TEST_F(EglRendererTest, TiesGoToTheLowerFaceIndex) {
  const MipPyramid image = MipPyramid::build(constantImage(8, 8, {1, 1, 1, 1}));
  for (bool wide_first : {false, true}) {
    Layer layer = layerOf(image);
    const float first_slack = wide_first ? 2.0f : 0.5f, second_slack = wide_first ? 0.5f : 2.0f;
    addQuad(layer.geometry, {0, 0}, {8, 8}, {0, 0}, {8, 8}, 3.0f, first_slack);
    addQuad(layer.geometry, {0, 0}, {8, 8}, {0, 0}, {8, 8}, 3.0f, second_slack);
    ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
    auto v = r().visible(0, std::vector<float>{4.5f, 4.5f}, std::vector<float>{4.0f});
    ASSERT_TRUE(v.hasValue());
    EXPECT_EQ((*v)[0], wide_first ? 1 : 0) << "first face's slack " << first_slack;
  }
}

TEST_F(EglRendererTest, VisibleOutsideTheImageOrOnEmptyPixelsIsFalse) {
  const MipPyramid image = MipPyramid::build(constantImage(16, 8, {1, 1, 1, 1}));
  Layer layer = layerOf(image);
  layer.dbuffer_width = 32;  // D-Buffer twice the image resolution
  layer.dbuffer_height = 16;
  addQuad(layer.geometry, {0, 0}, {1, 1}, {0, 0}, {8, 8}, 1.0f);  // left half of the image
  // A face with a non-finite corner never wins, even where nothing else is.
  addFace(layer.geometry, {{0, 0}, {1, 0}, {0, 1}}, {{8, 0}, {16, 0}, {16, 8}}, {1, NAN, 1});
  ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
  const std::vector<float> xy = {4, 4, -0.5f, 4, 16.0f, 4, 4, 8.0f, 15, 1, 7.99f, 7.99f};
  auto v = r().visible(0, xy, std::vector<float>(6, 1.0f));
  ASSERT_TRUE(v.hasValue());
  EXPECT_EQ(*v, (std::vector<uint8_t>{1, 0, 0, 0, 0, 1}));
  // Without the D-Buffer only the image bounds count.
  layer.use_dbuffer = false;
  ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
  v = r().visible(0, xy, std::vector<float>(6, 99.0f));
  ASSERT_TRUE(v.hasValue());
  EXPECT_EQ(*v, (std::vector<uint8_t>{1, 0, 0, 0, 1, 1}));
}

// Each buildDBuffers starts afresh: what an earlier frame drew elsewhere in the D-Buffer is gone.
TEST_F(EglRendererTest, DBufferForgetsEarlierFrames) {
  const MipPyramid image = MipPyramid::build(constantImage(64, 32, {1, 1, 1, 1}));
  const std::vector<float> xy = {8.5f, 8.5f, 56.5f, 8.5f};
  for (int round = 0; round < 3; ++round) {
    const bool left = round != 1;
    Layer layer = layerOf(image);
    addQuad(layer.geometry, {0, 0}, {1, 1}, {left ? 0.0f : 48.0f, 0}, {left ? 16.0f : 64.0f, 16}, 1.0f, 0.5f);
    ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
    auto v = r().visible(0, xy, std::vector<float>{1.0f, 1.0f});
    ASSERT_TRUE(v.hasValue());
    EXPECT_EQ(*v, (std::vector<uint8_t>{left, !left})) << "round " << round;
  }
}

// The pass-1 scratch is shared by the layers and sized for the largest: a smaller layer must not
// see the larger one's slack past its own edge.
TEST_F(EglRendererTest, LayersOfDifferentDBufferSizesStayApart) {
  const MipPyramid big = MipPyramid::build(constantImage(64, 64, {1, 1, 1, 1}));
  const MipPyramid small = MipPyramid::build(constantImage(16, 8, {1, 1, 1, 1}));
  Layer a = layerOf(big), b = layerOf(small);
  addQuad(a.geometry, {0, 0}, {1, 1}, {0, 0}, {64, 64}, 1.0f, /*slack=*/100.0f);
  addQuad(b.geometry, {0, 0}, {1, 1}, {0, 0}, {16, 8}, 1.0f, /*slack=*/0.0f);
  const Layer layers[2] = {a, b};
  ASSERT_TRUE(r().buildDBuffers(layers).isOk());
  const std::vector<float> xy = {15.5f, 4.5f, 0.5f, 7.5f};
  auto v = r().visible(1, xy, std::vector<float>{50.0f, 50.0f});
  ASSERT_TRUE(v.hasValue());
  EXPECT_EQ(*v, (std::vector<uint8_t>{0, 0}));
  v = r().visible(0, xy, std::vector<float>{50.0f, 50.0f});
  ASSERT_TRUE(v.hasValue());
  EXPECT_EQ(*v, (std::vector<uint8_t>{1, 1}));
}

TEST_F(EglRendererTest, VisibleAnswersManyPointsInOrder) {
  // More points than one work group and not a multiple of 4: every answer lands at its index.
  const MipPyramid image = MipPyramid::build(constantImage(64, 64, {1, 1, 1, 1}));
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {1, 1}, {0, 0}, {64, 64}, 2.0f);
  ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
  std::vector<float> xy, f;
  for (int k = 0; k < 1001; ++k) {
    xy.insert(xy.end(), {float(k % 64) + 0.5f, float((k / 64) % 64) + 0.5f});
    f.push_back(k % 3 == 0 ? 2.0f : 2.5f);
  }
  auto v = r().visible(0, xy, f);
  ASSERT_TRUE(v.hasValue());
  ASSERT_EQ(v->size(), f.size());
  for (size_t k = 0; k < f.size(); ++k) ASSERT_EQ((*v)[k], k % 3 == 0 ? 1 : 0) << k;
}

// ---------------------------------------------------------------------------------------------
// Pass 2 and composite

TEST_F(EglRendererTest, ConstantImageGivesTheExactSrgbEncodingEverywhere) {
  const Eigen::Vector4f colour(0.2f, 0.6f, 0.9f, 1.0f);
  const LinearImage base = constantImage(32, 32, colour);
  const MipPyramid image = MipPyramid::build(base);
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {24, 20}, {0, 0}, {32, 32}, 1.0f, 0.0f, /*lod=*/0.7f);
  auto result = paintOne(r(), AtlasTarget{24, 20}, layer);
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  EXPECT_EQ(result->painted_texels, 24 * 20);
  const uint16_t* p = base.pixel(0, 0);
  const uint8_t want[4] = {srgb8(unit16(p[0])), srgb8(unit16(p[1])), srgb8(unit16(p[2])), 255};
  for (int j = 0; j < 20; ++j)
    for (int i = 0; i < 24; ++i)
      for (int c = 0; c < 4; ++c) ASSERT_EQ(result->atlas.pixel(i, j)[c], want[c]) << i << "," << j << " c" << c;
}

// Every 16-bit value through the base image (no sticker: out = base exactly): the shader's
// encoding equals quantize8(linearToSrgb(v / 65535)) bit for bit, whatever the GPU's pow.
TEST_F(EglRendererTest, SrgbEncodingIsExactForEvery16BitValue) {
  LinearImage base;
  base.width = 256;
  base.height = 256;
  base.rgba.resize(256 * 256 * 4);
  for (int k = 0; k < 65536; ++k) {
    uint16_t* px = base.rgba.data() + 4 * k;
    px[0] = static_cast<uint16_t>(k);
    px[1] = static_cast<uint16_t>(65535 - k);
    px[2] = static_cast<uint16_t>((k * 40503) & 0xffff);
    px[3] = 65535;
  }
  ASSERT_TRUE(r().buildDBuffers({}).isOk());
  AtlasTarget target{256, 256};
  target.base = &base;
  auto result = r().paint(target, {});
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  EXPECT_EQ(result->painted_texels, 0);
  for (int k = 0; k < 65536; ++k)
    for (int c = 0; c < 3; ++c)
      ASSERT_EQ(result->atlas.rgba[4 * k + c], srgb8(unit16(base.rgba[4 * k + c]))) << "value " << base.rgba[4 * k + c];
  for (int k = 0; k < 65536; ++k) ASSERT_EQ(result->atlas.rgba[4 * k + 3], 0);
}

TEST_F(EglRendererTest, IdentityMappingReproducesTheImage) {
  // Atlas = image size, T = identity: texel centres sample at texel centres (lod 0), where
  // bilinear filtering returns the texel up to the interpolation's rounding.
  const LinearImage base = gradientImage(40, 24);
  const MipPyramid image = MipPyramid::build(base);
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {40, 24}, {0, 0}, {40, 24}, 1.0f);
  auto result = paintOne(r(), AtlasTarget{40, 24}, layer);
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  int exact = 0;
  for (int j = 0; j < 24; ++j)
    for (int i = 0; i < 40; ++i)
      for (int c = 0; c < 3; ++c) {
        const int want = srgb8(unit16(base.pixel(i, j)[c])), got = result->atlas.pixel(i, j)[c];
        ASSERT_LE(std::abs(got - want), 1) << i << "," << j;
        exact += got == want;
      }
  EXPECT_GE(exact, 40 * 24 * 3 * 99 / 100);
}

// textureLod on the uploaded pyramid follows MipPyramid::sample (fractional and clamped lods).
// Also on odd sizes, whose levels GL and MipPyramid both round down (45x37 → 22x18 → 11x9 ...).
TEST_F(EglRendererTest, SamplingFollowsTheMipPyramidAtFaceLod) {
  for (const auto& [w, h] : {std::pair{64, 48}, std::pair{45, 37}}) {
    const MipPyramid image = MipPyramid::build(gradientImage(w, h));
    for (float lod : {-1.0f, 0.0f, 0.5f, 1.0f, 2.3f, 9.0f}) {
      Layer layer = layerOf(image, false);
      addQuad(layer.geometry, {0, 0}, {16, 12}, {0, 0}, {float(w), float(h)}, 1.0f, 0.0f, lod);
      auto result = paintOne(r(), AtlasTarget{16, 12}, layer);
      ASSERT_TRUE(result.hasValue()) << result.status().toString();
      double diff = 0;
      for (int j = 0; j < 12; ++j)
        for (int i = 0; i < 16; ++i) {
          const Eigen::Vector4f p = image.sample((i + 0.5f) * w / 16, (j + 0.5f) * h / 12, lod);
          for (int c = 0; c < 3; ++c) {
            const int d = std::abs(int(result->atlas.pixel(i, j)[c]) - int(srgb8(p[c])));
            ASSERT_LE(d, 1) << w << "x" << h << " lod " << lod << " texel " << i << "," << j;
            diff += d;
          }
        }
      EXPECT_LT(diff / (16 * 12 * 3), 0.1) << w << "x" << h << " lod " << lod;
    }
  }
}

// Two atlas halves map onto the same image region, the left with F = 1, the right with F = 2:
// with the D-Buffer only the left is painted, without it both.
TEST_F(EglRendererTest, DBufferOnPaintsOnlyTheFrontSurfaceOffPaintsBoth) {
  const LinearImage photo = constantImage(32, 32, {0.8f, 0.1f, 0.3f, 1.0f});
  const MipPyramid image = MipPyramid::build(photo);
  for (bool use_dbuffer : {true, false}) {
    Layer layer = layerOf(image, use_dbuffer);
    addQuad(layer.geometry, {0, 0}, {16, 32}, {0, 0}, {32, 32}, 1.0f);
    addQuad(layer.geometry, {16, 0}, {32, 32}, {0, 0}, {32, 32}, 2.0f);
    AtlasTarget target{32, 32};
    target.base_color = {0.0f, 0.0f, 1.0f, 1.0f};
    auto result = paintOne(r(), target, layer);
    ASSERT_TRUE(result.hasValue()) << result.status().toString();
    EXPECT_EQ(result->painted_texels, use_dbuffer ? 16 * 32 : 32 * 32);
    for (int j = 0; j < 32; ++j)
      for (int i = 0; i < 32; ++i) {
        const bool painted = i < 16 || !use_dbuffer;
        const uint8_t* px = result->atlas.pixel(i, j);
        ASSERT_EQ(px[3], painted ? 255 : 0) << i << "," << j;
        ASSERT_EQ(px[2], painted ? srgb8(unit16(photo.rgba[2])) : 255) << i << "," << j;
      }
  }
}

TEST_F(EglRendererTest, CompositeOverBaseColourAndBaseImage) {
  // A half-transparent sticker (straight colour (1, 0, 0), alpha 0.5) over the left half of the atlas.
  const LinearImage photo = constantImage(8, 8, {1.0f, 0.0f, 0.0f, 0.5f});
  const MipPyramid image = MipPyramid::build(photo);
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {4, 8}, {0, 0}, {8, 8}, 1.0f);
  const float A = unit16(photo.rgba[3]);
  const float S = unit16(photo.rgba[0]) * (1.0f / A);  // C / W with W = A
  LinearImage base = gradientImage(8, 8);
  for (bool with_image : {false, true}) {
    AtlasTarget target{8, 8};
    target.base_color = {0.1f, 0.4f, 0.7f, 1.0f};
    if (with_image) target.base = &base;
    auto result = paintOne(r(), target, layer);
    ASSERT_TRUE(result.hasValue()) << result.status().toString();
    EXPECT_EQ(result->painted_texels, 4 * 8);
    for (int j = 0; j < 8; ++j)
      for (int i = 0; i < 8; ++i) {
        float b[3];
        for (int c = 0; c < 3; ++c) b[c] = with_image ? unit16(base.pixel(i, j)[c]) : target.base_color[c];
        const bool painted = i < 4;
        const uint8_t* px = result->atlas.pixel(i, j);
        const uint8_t want[4] = {srgb8(painted ? A * S + (1 - A) * b[0] : b[0]), srgb8(painted ? (1 - A) * b[1] : b[1]),
                                 srgb8(painted ? (1 - A) * b[2] : b[2]), painted ? quantize8(A) : uint8_t{0}};
        for (int c = 0; c < 4; ++c)
          ASSERT_NEAR(px[c], want[c], 1) << (with_image ? "image " : "colour ") << i << "," << j << " c" << c;
      }
  }
}

TEST_F(EglRendererTest, DilationCopiesTheCompositeOfTheSourceTexel) {
  // The left half painted from a gradient; each right-half texel takes its mirror image's.
  const MipPyramid image = MipPyramid::build(gradientImage(16, 16));
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {8, 16}, {0, 0}, {16, 16}, 1.0f);
  AtlasTarget target{16, 16};
  auto plain = paintOne(r(), target, layer);
  ASSERT_TRUE(plain.hasValue());
  std::vector<int32_t> dilation(16 * 16, -1);
  for (int j = 0; j < 16; ++j)
    for (int i = 8; i < 16; ++i) dilation[j * 16 + i] = j * 16 + (15 - i);
  dilation[0] = 0;  // a texel naming itself keeps its own
  target.dilation = &dilation;
  auto dilated = paintOne(r(), target, layer);
  ASSERT_TRUE(dilated.hasValue()) << dilated.status().toString();
  EXPECT_EQ(dilated->painted_texels, 8 * 16);  // counted before dilation
  for (int j = 0; j < 16; ++j)
    for (int i = 0; i < 16; ++i)
      for (int c = 0; c < 4; ++c)
        ASSERT_EQ(dilated->atlas.pixel(i, j)[c], plain->atlas.pixel(i < 8 ? i : 15 - i, j)[c]) << i << "," << j;
}

// The base image and the dilation map are cached between frames; changing them, even in place at
// the same addresses, is seen by the next paint.
TEST_F(EglRendererTest, ChangedBaseAndDilationAreSeen) {
  const MipPyramid image = MipPyramid::build(constantImage(8, 8, {1, 0, 0, 1}));
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {4, 8}, {0, 0}, {8, 8}, 1.0f);  // paints the left half red
  LinearImage base = constantImage(8, 8, {0, 0.5f, 0, 1});
  std::vector<int32_t> dilation(64, -1);
  AtlasTarget target{8, 8};
  target.base = &base;
  target.dilation = &dilation;
  ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
  auto green = [&](const PaintResult& p) { return p.atlas.pixel(6, 3)[1]; };
  auto first = r().paint(target, {&layer, 1});
  ASSERT_TRUE(first.hasValue());
  EXPECT_EQ(green(*first), srgb8(unit16(base.rgba[1])));
  // In place: same object, same buffer, other content.
  std::fill(base.rgba.begin(), base.rgba.end(), uint16_t{65535});
  auto second = r().paint(target, {&layer, 1});
  ASSERT_TRUE(second.hasValue());
  EXPECT_EQ(green(*second), 255);
  // Rebuilt at the same address.
  base = constantImage(8, 8, {0, 0.25f, 0, 1});
  auto third = r().paint(target, {&layer, 1});
  ASSERT_TRUE(third.hasValue());
  EXPECT_EQ(green(*third), srgb8(unit16(base.rgba[1])));
  // The dilation map edited in place: the right half now copies the red left half.
  for (int j = 0; j < 8; ++j)
    for (int i = 4; i < 8; ++i) dilation[j * 8 + i] = j * 8 + 0;
  auto fourth = r().paint(target, {&layer, 1});
  ASSERT_TRUE(fourth.hasValue());
  EXPECT_EQ(fourth->atlas.pixel(6, 3)[0], 255);
  EXPECT_EQ(green(*fourth), 0);
  // An invalid entry written in place is still refused.
  dilation[63] = 1000;
  EXPECT_EQ(r().paint(target, {&layer, 1}).status().code(), StatusCode::kInvalidArgument);
}

// painted_texels counts A > 0 itself: a sticker too transparent to reach one alpha step still
// paints, and dilated copies do not count.
TEST_F(EglRendererTest, PaintedTexelsCountAAboveZeroBeforeQuantizationAndDilation) {
  LinearImage faint;
  faint.width = faint.height = 4;
  faint.rgba.assign(4 * 4 * 4, 0);
  for (size_t k = 3; k < faint.rgba.size(); k += 4) faint.rgba[k] = 1;  // alpha 1/65535
  const MipPyramid image = MipPyramid::build(faint);
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {3, 5}, {0, 0}, {4, 4}, 1.0f);
  std::vector<int32_t> dilation(25, -1);
  dilation[4] = 0;  // texel (4, 0) copies (0, 0)
  AtlasTarget target{5, 5};
  target.dilation = &dilation;
  auto result = paintOne(r(), target, layer);
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  EXPECT_EQ(result->painted_texels, 15);
  for (int k = 0; k < 25; ++k) ASSERT_EQ(result->atlas.rgba[4 * k + 3], 0) << k;
}

TEST_F(EglRendererTest, TwoLayersBlendByWeightAndTakeTheLargerAlpha) {
  const LinearImage red = constantImage(8, 8, {1.0f, 0.0f, 0.0f, 1.0f});
  const LinearImage green = constantImage(8, 8, {0.0f, 1.0f, 0.0f, 0.5f});
  const MipPyramid a = MipPyramid::build(red), b = MipPyramid::build(green);
  Layer la = layerOf(a), lb = layerOf(b);
  addQuad(la.geometry, {0, 0}, {8, 8}, {0, 0}, {8, 8}, 1.0f);
  addQuad(lb.geometry, {0, 0}, {8, 8}, {0, 0}, {8, 8}, 1.0f);
  la.geometry.weight.assign(la.geometry.depth.size(), 3.0f);
  lb.geometry.weight.assign(lb.geometry.depth.size(), 1.0f);
  const Layer layers[2] = {la, lb};
  ASSERT_TRUE(r().buildDBuffers(layers).isOk());
  auto result = r().paint(AtlasTarget{8, 8}, layers);
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  // C = 3 (1, 0, 0) + 1 (0, g, 0) with g the premultiplied green; W = 3 + ga; A = max(1, ga) = 1.
  const float ga = unit16(green.rgba[3]), g = unit16(green.rgba[1]);
  const float W = 3.0f + ga;
  EXPECT_EQ(result->painted_texels, 64);
  for (int k = 0; k < 64; ++k) {
    const uint8_t* px = &result->atlas.rgba[4 * k];
    ASSERT_NEAR(px[0], srgb8(3.0f / W), 1);
    ASSERT_NEAR(px[1], srgb8(g / W), 1);
    ASSERT_EQ(px[2], 0);
    ASSERT_EQ(px[3], 255);
  }
}

TEST_F(EglRendererTest, InterpolatedWeightsBlendAcrossTheFace) {
  // Layer weights vary 1 → 0 across x for red and 0 → 1 for blue: the blend follows the weights.
  const MipPyramid red = MipPyramid::build(constantImage(4, 4, {1, 0, 0, 1}));
  const MipPyramid blue = MipPyramid::build(constantImage(4, 4, {0, 0, 1, 1}));
  Layer lr = layerOf(red), lb = layerOf(blue);
  addQuad(lr.geometry, {0, 0}, {64, 1}, {0, 0}, {4, 4}, 1.0f);
  addQuad(lb.geometry, {0, 0}, {64, 1}, {0, 0}, {4, 4}, 1.0f);
  // Corners of the two faces: (x0, x1, x1), (x0, x1, x0).
  lr.geometry.weight = {1, 1e-6f, 1e-6f, 1, 1e-6f, 1};
  lb.geometry.weight = {1e-6f, 1, 1, 1e-6f, 1, 1e-6f};
  const Layer layers[2] = {lr, lb};
  ASSERT_TRUE(r().buildDBuffers(layers).isOk());
  auto result = r().paint(AtlasTarget{64, 1}, layers);
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  for (int i = 0; i < 64; ++i) {
    const float u = (i + 0.5f) / 64;  // weight of blue
    const uint8_t* px = result->atlas.pixel(i, 0);
    EXPECT_NEAR(px[0], srgb8(1 - u), 2) << i;
    EXPECT_NEAR(px[2], srgb8(u), 2) << i;
  }
}

TEST_F(EglRendererTest, EmptyLayersAndNoLayersPaintTheBaseColour) {
  const MipPyramid image = MipPyramid::build(constantImage(4, 4, {1, 1, 1, 1}));
  Layer empty = layerOf(image);
  AtlasTarget target{5, 3};
  target.base_color = {0.25f, 0.5f, 1.0f, 1.0f};
  for (int layers : {0, 1}) {
    ASSERT_TRUE(r().buildDBuffers({&empty, size_t(layers)}).isOk());
    auto result = r().paint(target, {&empty, size_t(layers)});
    ASSERT_TRUE(result.hasValue()) << result.status().toString();
    EXPECT_EQ(result->painted_texels, 0);
    for (int k = 0; k < 15; ++k) {
      const uint8_t* px = &result->atlas.rgba[4 * k];
      EXPECT_EQ(px[0], srgb8(0.25f));
      EXPECT_EQ(px[1], srgb8(0.5f));
      EXPECT_EQ(px[2], 255);
      EXPECT_EQ(px[3], 0);
    }
  }
}

TEST_F(EglRendererTest, RepaintsAfterSizeChangesAndNewImages) {
  // Cached targets and textures follow size changes and new pyramids (new ids).
  for (int round = 0; round < 3; ++round) {
    const float v = 0.2f + 0.3f * round;
    const MipPyramid image = MipPyramid::build(constantImage(8 + round, 8, {v, v, v, 1.0f}));
    Layer layer = layerOf(image);
    layer.dbuffer_width = 5 + 7 * round;
    addQuad(layer.geometry, {0, 0}, {float(10 - 3 * round), 6}, {0, 0}, {float(8 + round), 8}, 1.0f);
    auto result = paintOne(r(), AtlasTarget{10 - 3 * round, 6 + round}, layer);
    ASSERT_TRUE(result.hasValue()) << result.status().toString();
    EXPECT_EQ(result->painted_texels, (10 - 3 * round) * 6);
    EXPECT_EQ(result->atlas.pixel(0, 0)[0], srgb8(unit16(static_cast<uint16_t>(std::lround(v * 65535)))));
  }
}

// ---------------------------------------------------------------------------------------------
// Errors

TEST_F(EglRendererTest, BadInputGivesErrorsAndTheRendererStaysUsable) {
  const MipPyramid image = MipPyramid::build(constantImage(8, 8, {1, 1, 1, 1}));
  Layer good = layerOf(image);
  addQuad(good.geometry, {0, 0}, {8, 8}, {0, 0}, {8, 8}, 1.0f);

  auto expectCode = [](const Status& s, StatusCode code, const char* what) {
    EXPECT_EQ(s.code(), code) << what << ": " << s.toString();
    EXPECT_FALSE(s.message().empty()) << what;
  };
  Layer bad = good;
  bad.image = nullptr;
  expectCode(r().buildDBuffers({&bad, 1}), StatusCode::kInvalidArgument, "null image");
  // buildDBuffers failed, so paint has nothing to work on.
  expectCode(r().paint(AtlasTarget{8, 8}, {&good, 1}).status(), StatusCode::kFailedPrecondition, "paint before build");
  const MipPyramid empty_image;
  bad = good;
  bad.image = &empty_image;
  expectCode(r().buildDBuffers({&bad, 1}), StatusCode::kInvalidArgument, "empty image");
  bad = good;
  bad.geometry.depth.pop_back();
  expectCode(r().buildDBuffers({&bad, 1}), StatusCode::kInvalidArgument, "short depth stream");
  bad = good;
  bad.geometry.weight = {1, 1};
  expectCode(r().buildDBuffers({&bad, 1}), StatusCode::kInvalidArgument, "short weight stream");
  bad = good;
  bad.dbuffer_width = 0;
  expectCode(r().buildDBuffers({&bad, 1}), StatusCode::kInvalidArgument, "zero D-Buffer");
  bad.dbuffer_width = 1 << 20;
  expectCode(r().buildDBuffers({&bad, 1}), StatusCode::kInvalidArgument, "D-Buffer above the GL limit");

  ASSERT_TRUE(r().buildDBuffers({&good, 1}).isOk());
  expectCode(r().paint(AtlasTarget{0, 8}, {&good, 1}).status(), StatusCode::kInvalidArgument, "zero atlas");
  expectCode(r().paint(AtlasTarget{1 << 20, 8}, {&good, 1}).status(), StatusCode::kInvalidArgument, "huge atlas");
  LinearImage small_base = constantImage(4, 4, {1, 1, 1, 1});
  AtlasTarget t{8, 8};
  t.base = &small_base;
  expectCode(r().paint(t, {&good, 1}).status(), StatusCode::kInvalidArgument, "base of another size");
  std::vector<int32_t> dilation(64, -1);
  t = AtlasTarget{8, 8};
  t.dilation = &dilation;
  dilation[5] = 64;
  expectCode(r().paint(t, {&good, 1}).status(), StatusCode::kInvalidArgument, "dilation index past the end");
  dilation[5] = -2;
  expectCode(r().paint(t, {&good, 1}).status(), StatusCode::kInvalidArgument, "negative dilation index");
  dilation.resize(10);
  expectCode(r().paint(t, {&good, 1}).status(), StatusCode::kInvalidArgument, "short dilation map");
  expectCode(r().paint(AtlasTarget{8, 8}, {}).status(), StatusCode::kFailedPrecondition, "other layer count");
  Layer other = good;
  addQuad(other.geometry, {0, 0}, {1, 1}, {0, 0}, {1, 1}, 1.0f);
  expectCode(r().paint(AtlasTarget{8, 8}, {&other, 1}).status(), StatusCode::kFailedPrecondition, "other geometry");
  expectCode(r().visible(1, std::vector<float>{1, 1}, std::vector<float>{1}).status(), StatusCode::kInvalidArgument,
             "no such layer");
  expectCode(r().visible(0, std::vector<float>{1, 1, 1}, std::vector<float>{1}).status(), StatusCode::kInvalidArgument,
             "odd image_xy");

  // Still works.
  auto result = r().paint(AtlasTarget{8, 8}, {&good, 1});
  ASSERT_TRUE(result.hasValue()) << result.status().toString();
  EXPECT_EQ(result->painted_texels, 64);
}

// A GL error becomes a Status carrying the error name and the driver's KHR_debug message.
TEST(EglGlErrorLog, GlErrorsBecomeStatusWithDebugMessages) {
  auto context = egl::EglContext::create(EglPlatform::kAuto, /*debug=*/false);
  if (!context.hasValue()) SKIP_OR_FAIL_WITHOUT(context.status());
  egl::EglContext::ScopedCurrent current(**context);
  ASSERT_TRUE(current.status().isOk()) << current.status().toString();
  egl::GlErrorLog log;
  log.install();
  EXPECT_TRUE(log.check("nothing yet").isOk());
  glBindTexture(GL_TEXTURE_2D, 0x7fffffff);  // not a texture name: GL_INVALID_OPERATION in core
  const Status s = log.check("binding");
  EXPECT_EQ(s.code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(s.message().find("binding: GL_INVALID_OPERATION"), std::string::npos) << s.message();
  EXPECT_GT(s.message().size(), std::string("binding: GL_INVALID_OPERATION").size()) << "no debug message";
  EXPECT_TRUE(log.check("after").isOk());  // reported once
  glDebugMessageCallback(nullptr, nullptr);
}

// ---------------------------------------------------------------------------------------------
// Threads

TEST_F(EglRendererTest, UsableFromAnotherThreadBetweenCalls) {
  const MipPyramid image = MipPyramid::build(constantImage(8, 8, {1, 1, 1, 1}));
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {8, 8}, {0, 0}, {8, 8}, 1.0f);
  ASSERT_TRUE(r().buildDBuffers({&layer, 1}).isOk());
  Expected<PaintResult> on_thread = unimplemented("not run");
  std::thread([&] { on_thread = r().paint(AtlasTarget{8, 8}, {&layer, 1}); }).join();
  ASSERT_TRUE(on_thread.hasValue()) << on_thread.status().toString();
  EXPECT_EQ(on_thread->painted_texels, 64);
  auto here = r().paint(AtlasTarget{8, 8}, {&layer, 1});
  ASSERT_TRUE(here.hasValue()) << here.status().toString();
  EXPECT_EQ(here->atlas.rgba, on_thread->atlas.rgba);
}

TEST(EglRendererThreads, TwoRenderersRunConcurrently) {
  auto probe = createEglRenderer();
  if (!probe.hasValue()) SKIP_OR_FAIL_WITHOUT(probe.status());
  const MipPyramid image = MipPyramid::build(gradientImage(32, 32));
  Layer layer = layerOf(image);
  addQuad(layer.geometry, {0, 0}, {32, 32}, {0, 0}, {32, 32}, 1.0f);
  auto once = paintOne(**probe, AtlasTarget{32, 32}, layer);
  ASSERT_TRUE(once.hasValue());
  std::vector<uint8_t> results[2];
  bool ok[2] = {false, false};
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t)
    threads.emplace_back([&, t] {
      auto r = createEglRenderer();
      if (!r.hasValue()) return;
      for (int k = 0; k < 5; ++k) {
        auto p = paintOne(**r, AtlasTarget{32, 32}, layer);
        if (!p.hasValue()) return;
        results[t] = p->atlas.rgba;
      }
      ok[t] = true;
    });
  for (std::thread& t : threads) t.join();
  for (int t = 0; t < 2; ++t) {
    ASSERT_TRUE(ok[t]) << "thread " << t;
    EXPECT_EQ(results[t], once->atlas.rgba) << "thread " << t;
  }
}

}  // namespace
}  // namespace flexi::render

#else

TEST(EglRenderer, NotBuilt) { GTEST_SKIP() << "this build has no EGL render backend"; }

#endif  // FLEXI_WITH_EGL
