#include "core/image/mip_pyramid.h"

#include <gtest/gtest.h>

#include "tests/core/image/image_test_util.h"

#include <cmath>
#include <random>
#include <set>
#include <thread>

namespace flexi {
namespace {

using image_test::randomLinear;

LinearImage constantLinear(int w, int h, std::array<uint16_t, 4> value) {
  LinearImage im;
  im.width = w;
  im.height = h;
  for (int i = 0; i < w * h; ++i) im.rgba.insert(im.rgba.end(), value.begin(), value.end());
  return im;
}

Eigen::Vector4f texel(const LinearImage& l, int i, int j) {
  const uint16_t* p = l.pixel(i, j);
  return Eigen::Vector4f(p[0], p[1], p[2], p[3]) / 65535.0f;
}

// OpenGL's bilinear filter on level k in double precision, written from the spec's formulas
// (clamp-to-edge texel indices, weights fract(u w - 1/2)): the reference the sampler must meet.
Eigen::Vector4d referenceBilinear(const LinearImage& l, double u, double v) {
  const double s = u * l.width - 0.5, t = v * l.height - 0.5;
  const double fs = std::floor(s), ft = std::floor(t);
  const double a = s - fs, b = t - ft;
  auto at = [&](double i, double j) -> Eigen::Vector4d {
    const int x = static_cast<int>(std::clamp(i, 0.0, l.width - 1.0));
    const int y = static_cast<int>(std::clamp(j, 0.0, l.height - 1.0));
    return texel(l, x, y).cast<double>();
  };
  return (1 - a) * (1 - b) * at(fs, ft) + a * (1 - b) * at(fs + 1, ft) + (1 - a) * b * at(fs, ft + 1) +
         a * b * at(fs + 1, ft + 1);
}

Eigen::Vector4d referenceSample(const MipPyramid& p, double x, double y, double lod) {
  const double u = x / p.width(), v = y / p.height();
  if (lod <= 0) return referenceBilinear(p.level(0), u, v);
  lod = std::min(lod, p.levels() - 1.0);
  const int k = static_cast<int>(std::floor(lod));
  const double f = lod - k;
  if (k + 1 >= p.levels()) return referenceBilinear(p.level(k), u, v);
  return (1 - f) * referenceBilinear(p.level(k), u, v) + f * referenceBilinear(p.level(k + 1), u, v);
}

TEST(MipPyramid, LevelSizesGoDownToOneByOne) {
  const MipPyramid p = MipPyramid::build(randomLinear(13, 5, 1));
  ASSERT_EQ(p.levels(), 4);
  const int expected[4][2] = {{13, 5}, {6, 2}, {3, 1}, {1, 1}};
  for (int k = 0; k < 4; ++k) {
    EXPECT_EQ(p.level(k).width, expected[k][0]) << k;
    EXPECT_EQ(p.level(k).height, expected[k][1]) << k;
    EXPECT_EQ(p.level(k).rgba.size(), static_cast<size_t>(expected[k][0] * expected[k][1] * 4));
  }
  EXPECT_EQ(MipPyramid::build(randomLinear(1, 1, 1)).levels(), 1);
  EXPECT_EQ(MipPyramid::build(randomLinear(1024, 1, 1)).levels(), 11);
  EXPECT_EQ(MipPyramid::build(randomLinear(1280, 960, 1)).levels(), 11);  // 1280 -> ... -> 2 x 1 -> 1 x 1
  EXPECT_TRUE(MipPyramid::build(LinearImage{}).empty());
  EXPECT_EQ(MipPyramid::build(LinearImage{}).sample(1, 1, 0), Eigen::Vector4f::Zero());
}

TEST(MipPyramid, EveryBuildHasANewId) {
  const LinearImage im = randomLinear(4, 4, 2);
  std::set<uint64_t> ids;
  for (int i = 0; i < 10; ++i) ids.insert(MipPyramid::build(im).id());
  // Builds from several threads at once draw from the same counter.
  std::vector<std::vector<uint64_t>> per_thread(4);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t)
    threads.emplace_back([&, t] {
      for (int i = 0; i < 100; ++i) per_thread[static_cast<size_t>(t)].push_back(MipPyramid::build(im).id());
    });
  for (std::thread& t : threads) t.join();
  for (const auto& v : per_thread) ids.insert(v.begin(), v.end());
  EXPECT_EQ(ids.size(), 410u);
  EXPECT_EQ(ids.count(0), 0u);  // 0 is a default-constructed pyramid's
}

TEST(MipPyramid, BoxFilterIncludingOddSizes) {
  // Even: 2x2 means, rounded half up. Odd: the last column averages the last three.
  LinearImage im;
  im.width = 5;
  im.height = 2;
  const uint16_t row0[5] = {0, 10, 20, 30, 41}, row1[5] = {4, 12, 22, 32, 40};
  for (int j = 0; j < 2; ++j)
    for (int i = 0; i < 5; ++i) {
      const uint16_t v = j == 0 ? row0[i] : row1[i];
      im.rgba.insert(im.rgba.end(), {v, v, v, 65535});
    }
  const MipPyramid p = MipPyramid::build(im);
  ASSERT_EQ(p.level(1).width, 2);
  ASSERT_EQ(p.level(1).height, 1);
  EXPECT_EQ(p.level(1).pixel(0, 0)[0], 7);                                      // 26 / 4 = 6.5: half up
  EXPECT_EQ(p.level(1).pixel(1, 0)[0], (20 + 30 + 41 + 22 + 32 + 40 + 3) / 6);  // 6 texels: 31
  EXPECT_EQ(p.level(1).pixel(1, 0)[3], 65535);
  // 3 x 3 -> 1 x 1: the mean of all nine.
  const LinearImage r = randomLinear(3, 3, 5);
  const MipPyramid q = MipPyramid::build(r);
  ASSERT_EQ(q.levels(), 2);
  for (int c = 0; c < 4; ++c) {
    uint32_t sum = 0;
    for (int i = 0; i < 9; ++i) sum += r.rgba[static_cast<size_t>(i) * 4 + c];
    EXPECT_EQ(q.level(1).rgba[static_cast<size_t>(c)], (sum + 4) / 9);
  }
  // A 1-wide axis stays 1 wide and only the other axis is filtered.
  const LinearImage tall = randomLinear(1, 4, 6);
  const MipPyramid t = MipPyramid::build(tall);
  ASSERT_EQ(t.level(1).width, 1);
  ASSERT_EQ(t.level(1).height, 2);
  EXPECT_EQ(t.level(1).pixel(0, 1)[2], (tall.pixel(0, 2)[2] + tall.pixel(0, 3)[2] + 1) / 2);
}

TEST(MipPyramid, EachLevelOfAnEvenImagePreservesTheMean) {
  // 256 x 128: every level is an exact 2x2 box, so each level's mean equals the one above up to
  // the rounding of each texel (at most 1/2 code, mean bias at most 1/8 code per level).
  const MipPyramid p = MipPyramid::build(randomLinear(256, 128, 3));
  ASSERT_EQ(p.levels(), 9);
  auto mean = [](const LinearImage& l, int c) {
    double s = 0;
    for (size_t i = static_cast<size_t>(c); i < l.rgba.size(); i += 4) s += l.rgba[i];
    return s / (l.width * l.height);
  };
  for (int c = 0; c < 4; ++c)
    for (int k = 1; k < p.levels(); ++k) EXPECT_NEAR(mean(p.level(k), c), mean(p.level(k - 1), c), 0.5) << k;
}

TEST(MipPyramid, TexelCentresOfLevelZeroGiveTheTexels) {
  const LinearImage im = randomLinear(9, 7, 4);
  const MipPyramid p = MipPyramid::build(im);
  for (int j = 0; j < 7; ++j)
    for (int i = 0; i < 9; ++i)
      for (const float lod : {-2.0f, 0.0f}) {
        const Eigen::Vector4f s = p.sample(i + 0.5f, j + 0.5f, lod);
        // x / w * w - 0.5 is i up to float rounding (|s| * 2^-23 < 1.1e-6 here), which moves that
        // much weight to a neighbour.
        EXPECT_LT((s - texel(im, i, j)).cwiseAbs().maxCoeff(), 2e-6f) << i << "," << j;
      }
}

TEST(MipPyramid, BilinearHalfwayAndClampToEdge) {
  const LinearImage im = randomLinear(4, 3, 7);
  const MipPyramid p = MipPyramid::build(im);
  // Halfway between two texel centres: their average.
  const Eigen::Vector4f h = p.sample(2.0f, 1.5f, 0);
  EXPECT_LT((h - 0.5f * (texel(im, 1, 1) + texel(im, 2, 1))).cwiseAbs().maxCoeff(), 1e-6f);
  // The centre of four texels: the mean of the four.
  const Eigen::Vector4f c = p.sample(1.0f, 1.0f, 0);
  const Eigen::Vector4f four = 0.25f * (texel(im, 0, 0) + texel(im, 1, 0) + texel(im, 0, 1) + texel(im, 1, 1));
  EXPECT_LT((c - four).cwiseAbs().maxCoeff(), 1e-6f);
  // A quarter of the way: 3/4 and 1/4.
  const Eigen::Vector4f q = p.sample(1.75f, 0.5f, 0);
  EXPECT_LT((q - (0.75f * texel(im, 1, 0) + 0.25f * texel(im, 2, 0))).cwiseAbs().maxCoeff(), 1e-6f);
  // Outside the image (and within half a texel of the border) the edge texels repeat.
  EXPECT_LT((p.sample(-5.0f, 0.25f, 0) - texel(im, 0, 0)).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT((p.sample(100.0f, 2.9f, 0) - texel(im, 3, 2)).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT((p.sample(-1e30f, 1e30f, 0) - texel(im, 0, 2)).cwiseAbs().maxCoeff(), 1e-6f);
  const Eigen::Vector4f edge = p.sample(-3.0f, 1.0f, 0);  // x clamped, y halfway between rows 0 and 1
  EXPECT_LT((edge - 0.5f * (texel(im, 0, 0) + texel(im, 0, 1))).cwiseAbs().maxCoeff(), 1e-6f);
  // Non-finite input stays inside the image.
  const Eigen::Vector4f nan = p.sample(std::nanf(""), 1.0f, std::nanf(""));
  EXPECT_TRUE(nan.allFinite());
}

TEST(MipPyramid, ConstantImageGivesTheConstantAtEveryLod) {
  const std::array<uint16_t, 4> value = {1000, 30000, 65535, 40000};
  const MipPyramid p = MipPyramid::build(constantLinear(37, 21, value));
  const Eigen::Vector4f expected = Eigen::Vector4f(1000, 30000, 65535, 40000) / 65535.0f;
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> pos(-10.0f, 50.0f), lod(-1.0f, 8.0f);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector4f s = p.sample(pos(rng), pos(rng), lod(rng));
    EXPECT_LT((s - expected).cwiseAbs().maxCoeff(), 1e-6f);
  }
}

TEST(MipPyramid, LodBlendsNeighbouringLevels) {
  const MipPyramid p = MipPyramid::build(randomLinear(16, 16, 10));
  const float x = 5.3f, y = 9.1f;
  const Eigen::Vector4f l1 = p.sampleLevel(1, x / 16, y / 16), l2 = p.sampleLevel(2, x / 16, y / 16);
  EXPECT_LT((p.sample(x, y, 1.5f) - 0.5f * (l1 + l2)).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT((p.sample(x, y, 1.25f) - (0.75f * l1 + 0.25f * l2)).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT((p.sample(x, y, 1.0f) - l1).cwiseAbs().maxCoeff(), 1e-7f);
  // At and beyond the last level: the 1 x 1 level (its texel, up to the weights' float sum).
  const Eigen::Vector4f top = texel(p.level(p.levels() - 1), 0, 0);
  EXPECT_LT((p.sample(x, y, 4.0f) - top).cwiseAbs().maxCoeff(), 1e-6f);
  EXPECT_LT((p.sample(x, y, 100.0f) - top).cwiseAbs().maxCoeff(), 1e-6f);
  // Between 0 and 1 the blend starts from the bilinear level 0 (lod <= 0 is magnification).
  const Eigen::Vector4f l0 = p.sampleLevel(0, x / 16, y / 16);
  EXPECT_LT((p.sample(x, y, 0.5f) - 0.5f * (l0 + l1)).cwiseAbs().maxCoeff(), 1e-6f);
}

TEST(MipPyramid, MatchesTheDoublePrecisionGlReference) {
  const MipPyramid p = MipPyramid::build(randomLinear(45, 30, 11));
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> x(-3.0f, 48.0f), y(-3.0f, 33.0f), lod(-0.5f, 6.5f);
  for (int i = 0; i < 20000; ++i) {
    const float xi = x(rng), yi = y(rng), li = lod(rng);
    const Eigen::Vector4d ref = referenceSample(p, xi, yi, li);
    // Float evaluation of the same formulas: u = x / w and s = u w - 1/2 carry a rounding of
    // about |s| * 2^-23 (< 6e-6 texels for s < 48), which shifts that much weight between
    // neighbours; where s is within it of an integer, floor picks the other pair with the same
    // value.
    EXPECT_LT((p.sample(xi, yi, li).cast<double>() - ref).cwiseAbs().maxCoeff(), 1e-5) << xi << " " << yi << " " << li;
  }
}

}  // namespace
}  // namespace flexi
