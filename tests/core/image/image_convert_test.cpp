#include "core/image/image_convert.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "tests/core/image/image_test_util.h"

namespace flexi {
namespace {

double srgbToLinearDouble(double s) { return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4); }

LinearImage linearImage(int w, int h, const std::vector<uint16_t>& rgba) {
  LinearImage im;
  im.width = w;
  im.height = h;
  im.rgba = rgba;
  return im;
}

using image_test::randomLinear;

TEST(ImageConvert, ToLinearDecodesSrgbAndPremultiplies) {
  Image8 im;
  im.width = 4;
  im.height = 1;
  im.rgba = {128, 0,   255, 255,  // opaque
             128, 128, 128, 128,  // half transparent
             200, 100, 50,  0,    // transparent
             1,   10,  254, 255};
  const LinearImage l = toLinear(im);
  ASSERT_EQ(l.width, 4);
  EXPECT_NEAR(l.pixel(0, 0)[0] / 65535.0, 0.21586, 1e-5);  // sRGB 128
  EXPECT_EQ(l.pixel(0, 0)[1], 0);
  EXPECT_EQ(l.pixel(0, 0)[2], 65535);
  EXPECT_EQ(l.pixel(0, 0)[3], 65535);
  EXPECT_NEAR(l.pixel(1, 0)[0] / 65535.0, 0.21586 * 128 / 255, 1e-5);
  EXPECT_EQ(l.pixel(1, 0)[3], 128 * 257);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(l.pixel(2, 0)[c], 0);
  for (int c = 0; c < 3; ++c) {
    const double expected = srgbToLinearDouble(im.pixel(3, 0)[c] / 255.0) * 65535.0;
    EXPECT_LE(std::abs(l.pixel(3, 0)[c] - expected), 0.5 + 1e-3) << c;  // rounded to nearest
  }
}

TEST(ImageConvert, ToImage8InvertsToLinearForOpaquePixels) {
  Image8 all;
  all.width = 256;
  all.height = 1;
  for (int v = 0; v < 256; ++v)
    all.rgba.insert(all.rgba.end(),
                    {static_cast<uint8_t>(v), static_cast<uint8_t>(255 - v), static_cast<uint8_t>(v / 2), 255});
  EXPECT_EQ(toImage8(toLinear(all)).rgba, all.rgba);
  // With alpha >= 128 the premultiplied 16-bit colour still resolves every 8-bit code to within 1.
  const Image8 r = image_test::randomImage8(64, 64, 3);
  const Image8 back = toImage8(toLinear(r));
  for (size_t p = 0; p < r.rgba.size(); p += 4) {
    ASSERT_EQ(back.rgba[p + 3], r.rgba[p + 3]);
    if (r.rgba[p + 3] < 128) continue;
    for (int c = 0; c < 3; ++c) ASSERT_LE(std::abs(back.rgba[p + c] - r.rgba[p + c]), 1) << p;
  }
}

TEST(ImageConvert, ToImage8EqualsTheFormulaEverywhere) {
  // The opaque table and encodeSrgb8 must give quantize8(linearToSrgb(C / A)) exactly: every opaque 16-bit
  // value, then a million random (C, A).
  auto formula = [](uint16_t c, uint16_t a) {
    return quantize8(linearToSrgb(std::min(1.0f, static_cast<float>(c) / static_cast<float>(a))));
  };
  LinearImage opaque;
  opaque.width = 65536;
  opaque.height = 1;
  for (int v = 0; v < 65536; ++v) opaque.rgba.insert(opaque.rgba.end(), {static_cast<uint16_t>(v), 0, 65535, 65535});
  const Image8 o = toImage8(opaque);
  for (int v = 0; v < 65536; ++v)
    ASSERT_EQ(o.rgba[static_cast<size_t>(v) * 4], formula(static_cast<uint16_t>(v), 65535)) << v;

  LinearImage r = randomLinear(1000, 1000, 17);
  for (size_t i = 0; i < r.rgba.size(); i += 4)
    for (int c = 0; c < 3; ++c) r.rgba[i + c] = std::min(r.rgba[i + c], r.rgba[i + 3]);  // valid premultiplied
  const Image8 e = toImage8(r);
  for (size_t i = 0; i < r.rgba.size(); i += 4) {
    if (r.rgba[i + 3] == 0) {
      for (int c = 0; c < 4; ++c) ASSERT_EQ(e.rgba[i + c], 0);
      continue;
    }
    for (int c = 0; c < 3; ++c) ASSERT_EQ(e.rgba[i + c], formula(r.rgba[i + c], r.rgba[i + 3])) << i;
    ASSERT_EQ(e.rgba[i + 3], quantize8(r.rgba[i + 3] / 65535.0f));
  }
  // Colour above alpha (not valid premultiplied) clamps to white.
  const Image8 over = toImage8(linearImage(1, 1, {60000, 100, 0, 30000}));
  EXPECT_EQ(over.rgba[0], 255);
  EXPECT_EQ(over.rgba[3], quantize8(30000 / 65535.0f));
}

TEST(ImageConvert, ResizeIdentityAndConstant) {
  const LinearImage r = randomLinear(13, 7, 1);
  EXPECT_EQ(resizeLinear(r, 13, 7).rgba, r.rgba);
  LinearImage c;
  c.width = 37;
  c.height = 23;
  for (int i = 0; i < 37 * 23; ++i) c.rgba.insert(c.rgba.end(), {1234, 40000, 65535, 65535});
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{10, 5}, {100, 80}, {37, 5}, {3, 60}, {1, 1}}) {
    const LinearImage s = resizeLinear(c, w, h);
    ASSERT_EQ(s.width, w);
    ASSERT_EQ(s.height, h);
    for (size_t i = 0; i < s.rgba.size(); i += 4) {
      ASSERT_EQ(s.rgba[i], 1234) << w << "x" << h;
      ASSERT_EQ(s.rgba[i + 1], 40000);
      ASSERT_EQ(s.rgba[i + 2], 65535);
    }
  }
}

TEST(ImageConvert, ShrinkingAveragesAreas) {
  // Halving: each output pixel is the 2x2 mean.
  const LinearImage r = randomLinear(8, 6, 2);
  const LinearImage h = resizeLinear(r, 4, 3);
  for (int j = 0; j < 3; ++j)
    for (int i = 0; i < 4; ++i)
      for (int c = 0; c < 4; ++c) {
        const double mean = (r.pixel(2 * i, 2 * j)[c] + r.pixel(2 * i + 1, 2 * j)[c] + r.pixel(2 * i, 2 * j + 1)[c] +
                             r.pixel(2 * i + 1, 2 * j + 1)[c]) /
                            4.0;
        ASSERT_LE(std::abs(h.pixel(i, j)[c] - mean), 0.5 + 0.01);
      }
  // 5 -> 2 along x: [0, 2.5) and [2.5, 5), the middle pixel split in half.
  const LinearImage row = linearImage(5, 1, {0, 0, 0, 0, 1000, 0, 0, 0, 2000, 0, 0, 0, 3000, 0, 0, 0, 4000, 0, 0, 0});
  const LinearImage s = resizeLinear(row, 2, 1);
  EXPECT_EQ(s.pixel(0, 0)[0], 800);   // (0 + 1000 + 0.5 * 2000) / 2.5
  EXPECT_EQ(s.pixel(1, 0)[0], 3200);  // (0.5 * 2000 + 3000 + 4000) / 2.5
  // Area averaging keeps the mean of any image at any factor (up to per-pixel rounding).
  const LinearImage big = randomLinear(301, 199, 3);
  const LinearImage small = resizeLinear(big, 43, 37);
  for (int c = 0; c < 4; ++c) {
    double a = 0, b = 0;
    for (size_t i = static_cast<size_t>(c); i < big.rgba.size(); i += 4) a += big.rgba[i];
    for (size_t i = static_cast<size_t>(c); i < small.rgba.size(); i += 4) b += small.rgba[i];
    EXPECT_NEAR(a / (301 * 199), b / (43 * 37), 0.5);
  }
}

TEST(ImageConvert, EnlargingIsBilinearWithPixelCentres) {
  // 2 -> 4: sample positions -0.25, 0.25, 0.75, 1.25 -> v0, 3/4 v0 + 1/4 v1, 1/4 v0 + 3/4 v1, v1.
  const LinearImage row = linearImage(2, 1, {1000, 0, 0, 65535, 5000, 0, 0, 65535});
  const LinearImage e = resizeLinear(row, 4, 1);
  EXPECT_EQ(e.pixel(0, 0)[0], 1000);
  EXPECT_EQ(e.pixel(1, 0)[0], 2000);
  EXPECT_EQ(e.pixel(2, 0)[0], 4000);
  EXPECT_EQ(e.pixel(3, 0)[0], 5000);
  // Separable: shrink x while enlarging y.
  const LinearImage r = randomLinear(6, 2, 4);
  const LinearImage m = resizeLinear(r, 3, 4);
  for (int c = 0; c < 4; ++c) {
    const double top = (r.pixel(0, 0)[c] + r.pixel(1, 0)[c]) / 2.0,
                 bottom = (r.pixel(0, 1)[c] + r.pixel(1, 1)[c]) / 2.0;
    EXPECT_NEAR(m.pixel(0, 0)[c], top, 0.5 + 0.01);                         // y sample -0.25: row 0
    EXPECT_NEAR(m.pixel(0, 1)[c], 0.75 * top + 0.25 * bottom, 0.5 + 0.01);  // y sample 0.25
    EXPECT_NEAR(m.pixel(0, 3)[c], bottom, 0.5 + 0.01);
  }
}

TEST(ApplyMask, GreyMaskScalesAllPremultipliedChannels) {
  LinearImage photo;
  photo.width = 3;
  photo.height = 1;
  photo.rgba = {40000, 20000, 10000, 65535, 40000, 20000, 10000, 65535, 30000, 30000, 30000, 50000};
  LinearImage mask;  // opaque: white, black, sRGB mid grey
  mask.width = 3;
  mask.height = 1;
  const uint16_t grey = static_cast<uint16_t>(std::lround(srgbToLinear(0.5f) * 65535.0f));
  mask.rgba = {65535, 65535, 65535, 65535, 0, 0, 0, 65535, grey, grey, grey, 65535};
  ASSERT_TRUE(applyMask(photo, mask).isOk());
  EXPECT_EQ(photo.rgba[0], 40000);
  EXPECT_EQ(photo.rgba[3], 65535);
  for (int c = 4; c < 8; ++c) EXPECT_EQ(photo.rgba[c], 0);
  EXPECT_NEAR(photo.rgba[8], 15000, 2);  // half of a premultiplied value
  EXPECT_NEAR(photo.rgba[11], 25000, 2);
}

TEST(ApplyMask, ACutOutMaskUsesItsAlphaAndSizesMustMatch) {
  LinearImage photo;
  photo.width = 2;
  photo.height = 1;
  photo.rgba = {1000, 2000, 3000, 65535, 1000, 2000, 3000, 65535};
  LinearImage mask;  // black everywhere, alpha 0 and 1/4: alpha decides, not the colour
  mask.width = 2;
  mask.height = 1;
  mask.rgba = {0, 0, 0, 0, 0, 0, 0, 16384};
  ASSERT_TRUE(applyMask(photo, mask).isOk());
  EXPECT_EQ(photo.rgba[0], 0);
  EXPECT_EQ(photo.rgba[3], 0);
  EXPECT_NEAR(photo.rgba[5], 500, 1);
  EXPECT_NEAR(photo.rgba[7], 16384, 1);
  LinearImage other;
  other.width = 3;
  other.height = 1;
  other.rgba.assign(12, 65535);
  Status st = applyMask(photo, other);
  ASSERT_FALSE(st.isOk());
  EXPECT_NE(st.message().find("3x1"), std::string::npos) << st.message();
  EXPECT_FALSE(applyMask(photo, LinearImage{}).isOk());
}

}  // namespace
}  // namespace flexi
