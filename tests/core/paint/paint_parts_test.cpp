// The paint module's parts: layer streams (level of detail, slack, dropped faces), the gutter
// dilation map and the feathering weights.
#include <gtest/gtest.h>

#include <cmath>

#include "core/image/image.h"
#include "core/mesh/primitives.h"
#include "core/paint/feathering.h"
#include "core/paint/gutter_dilation.h"
#include "core/paint/layer_geometry.h"

namespace flexi {
namespace {

// One triangle with UVs covering the lower-left half of the atlas.
struct OneTriangle {
  Triangles faces{{0, 1, 2}};
  TexCoords uvs{{0.0, 0.0}, {1.0, 0.0}, {0.0, 1.0}};
  Triangles face_uvs{{0, 1, 2}};
  Mapping mapping;
};

TEST(LayerGeometry, LevelOfDetailIsTheLog2OfTheFootprint) {
  OneTriangle t;
  // Atlas 64x64; T scales atlas texels by 4 in x and 2 in y: rho = max(4, 2) → lod 2.
  t.mapping.image = ImagePoints{{0.0, 0.0}, {256.0, 0.0}, {0.0, 128.0}};
  t.mapping.distance_sum = Eigen::Vector3d(0.0, 1.0, 2.0);
  render::LayerGeometry g;
  std::vector<int32_t> kept;
  AtlasLayout layout{64, 64, &t.uvs, &t.face_uvs};
  ASSERT_TRUE(buildLayerGeometry(t.faces, layout, t.mapping, 512, 512, 256, 256, g, kept).isOk());
  ASSERT_EQ(g.numFaces(), 1);
  EXPECT_NEAR(g.face_lod[0], 2.0f, 1e-6);
  EXPECT_FLOAT_EQ(g.atlas_xy[2], 64.0f);
  EXPECT_FLOAT_EQ(g.image_xy[5], 128.0f);
  // F = x/256 + y/64 in image pixels; the D-Buffer is half resolution, so per buffer pixel
  // ∇F = (1/128, 1/32) and the slack is |∇F| · √2/2.
  EXPECT_NEAR(g.face_slack[0], std::hypot(1.0 / 128, 1.0 / 32) * std::sqrt(0.5), 1e-7);
  // Minification below 1 gives a negative lod (magnification: level 0, bilinear).
  t.mapping.image *= 1.0 / 16;
  ASSERT_TRUE(buildLayerGeometry(t.faces, layout, t.mapping, 512, 512, 256, 256, g, kept).isOk());
  EXPECT_NEAR(g.face_lod[0], -2.0f, 1e-6);
}

TEST(LayerGeometry, FacesNoConstraintReachesAreLeftOut) {
  OneTriangle t;
  t.faces = Triangles{{0, 1, 2}, {0, 2, 1}};
  t.face_uvs = Triangles{{0, 1, 2}, {0, 2, 1}};
  t.mapping.image = ImagePoints{{0.0, 0.0}, {10.0, 0.0}, {0.0, 10.0}};
  t.mapping.distance_sum = Eigen::Vector3d(0.0, 1.0, std::numeric_limits<double>::infinity());
  render::LayerGeometry g;
  std::vector<int32_t> kept;
  AtlasLayout layout{8, 8, &t.uvs, &t.face_uvs};
  ASSERT_TRUE(buildLayerGeometry(t.faces, layout, t.mapping, 16, 16, 16, 16, g, kept).isOk());
  EXPECT_EQ(g.numFaces(), 0);
  t.mapping.distance_sum[2] = 2.0;
  ASSERT_TRUE(buildLayerGeometry(t.faces, layout, t.mapping, 16, 16, 16, 16, g, kept).isOk());
  EXPECT_EQ(g.numFaces(), 2);
  EXPECT_EQ(kept, (std::vector<int32_t>{0, 1}));
  t.face_uvs(1, 2) = 7;
  EXPECT_FALSE(buildLayerGeometry(t.faces, layout, t.mapping, 16, 16, 16, 16, g, kept).isOk());
}

TEST(LayerGeometry, DroppedFacesKeepTheOthersInOrderAcrossParallelChunks) {
  // 6000 separate triangles (the streams are built in parallel chunks of 2048 faces); every
  // seventh has a vertex no constraint reaches. The kept faces must keep their order and their
  // own corners.
  const int n = 6000;
  Triangles faces(n, 3), face_uvs(n, 3);
  TexCoords uvs(3 * n, 2);
  Mapping m;
  m.image.resize(3 * n, 2);
  m.distance_sum.resize(3 * n);
  for (int f = 0; f < n; ++f) {
    for (int k = 0; k < 3; ++k) {
      const int v = 3 * f + k;
      faces(f, k) = face_uvs(f, k) = v;
      uvs.row(v) << (f % 100 + (k == 1)) / 101.0, (f / 100 + (k == 2)) / 61.0;
      m.image.row(v) << 10.0 * (f % 100) + 5.0 * (k == 1), 10.0 * (f / 100) + 5.0 * (k == 2);
      m.distance_sum[v] = f + 0.25 * k;
    }
    if (f % 7 == 3) m.distance_sum[3 * f + 2] = std::numeric_limits<double>::infinity();
  }
  render::LayerGeometry g;
  std::vector<int32_t> kept;
  AtlasLayout layout{256, 256, &uvs, &face_uvs};
  ASSERT_TRUE(buildLayerGeometry(faces, layout, m, 1024, 1024, 1024, 1024, g, kept).isOk());
  std::vector<int32_t> expected;
  for (int f = 0; f < n; ++f)
    if (f % 7 != 3) expected.push_back(f);
  ASSERT_EQ(kept, expected);
  ASSERT_EQ(g.numFaces(), static_cast<int64_t>(expected.size()));
  ASSERT_EQ(g.depth.size(), 3 * expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    const int f = expected[i];
    for (int k = 0; k < 3; ++k) {
      ASSERT_FLOAT_EQ(g.depth[3 * i + k], float(f + 0.25 * k)) << "face " << f;
      ASSERT_FLOAT_EQ(g.image_xy[6 * i + 2 * k], float(m.image(3 * f + k, 0)));
      ASSERT_FLOAT_EQ(g.atlas_xy[6 * i + 2 * k + 1], float(uvs(3 * f + k, 1) * 256));
    }
  }
  // An index out of range anywhere is an error naming the lowest such face.
  faces(4500, 1) = 3 * n;
  faces(5000, 0) = -1;
  Status st = buildLayerGeometry(faces, layout, m, 1024, 1024, 1024, 1024, g, kept);
  ASSERT_FALSE(st.isOk());
  EXPECT_NE(st.message().find("face 4500"), std::string::npos) << st.message();
}

TEST(LayerGeometry, DBufferSizeCapsTheLongerSide) {
  int w = 0, h = 0;
  dbufferSize(4000, 3000, 2048, w, h);
  EXPECT_EQ(w, 2048);
  EXPECT_EQ(h, 1536);
  dbufferSize(1280, 960, 2048, w, h);
  EXPECT_EQ(w, 1280);
  dbufferSize(4000, 3000, 0, w, h);
  EXPECT_EQ(w, 4000);
}

TEST(GutterDilation, EveryTexelTakesANearestCoveredTexel) {
  OneTriangle t;
  AtlasLayout layout{16, 16, &t.uvs, &t.face_uvs};
  const std::vector<uint8_t> covered = atlasCoverage(layout);
  int count = 0;
  for (int j = 0; j < 16; ++j)
    for (int i = 0; i < 16; ++i) {
      const bool inside = (i + 0.5) + (j + 0.5) < 16.0;  // centre below the diagonal u + v = 1
      EXPECT_EQ(covered[j * 16 + i], inside ? 1 : 0) << i << "," << j;
      count += inside;
    }
  EXPECT_EQ(count, 120);
  const std::vector<int32_t> map = dilationMap(covered, 16, 16);
  for (int k = 0; k < 256; ++k) {
    ASSERT_GE(map[k], 0);
    if (covered[k]) {
      EXPECT_EQ(map[k], k);
      continue;
    }
    EXPECT_TRUE(covered[map[k]]);
    // Chessboard distance to the source equals the distance to the nearest covered texel.
    const int i = k % 16, j = k / 16, si = map[k] % 16, sj = map[k] / 16;
    int best = 1 << 30;
    for (int q = 0; q < 256; ++q)
      if (covered[q]) best = std::min(best, std::max(std::abs(q % 16 - i), std::abs(q / 16 - j)));
    EXPECT_EQ(std::max(std::abs(si - i), std::abs(sj - j)), best) << i << "," << j;
  }
  EXPECT_EQ(dilationMap(std::vector<uint8_t>(16, 0), 4, 4), std::vector<int32_t>(16, -1));
}

TEST(Feathering, WeightRampsFromTheCoverageBoundary) {
  const Mesh grid = makeGrid(1.0, 1.0, 40, 40);
  std::vector<uint8_t> covered(grid.numVertices());
  for (int32_t v = 0; v < grid.numVertices(); ++v) covered[v] = grid.positions(v, 0) < 0.5 + 1e-9;
  FeatherSolver solver(grid);
  FeatherOptions options;
  options.radius = 0.2 / std::sqrt(2.0);  // 0.2 mesh units on the unit square (diagonal √2)
  const std::vector<float> w = solver.weights(covered, options);
  for (int32_t v = 0; v < grid.numVertices(); ++v) {
    const double x = grid.positions(v, 0);
    if (x > 0.5 + 1e-9) {
      EXPECT_NEAR(w[v], options.floor, 1e-9);
    } else {
      // Edge-path distance to the boundary column x = 0.525 is exact along grid rows.
      const double d = std::min(1.0, (0.525 - x) / 0.2);
      EXPECT_NEAR(w[v], options.floor + (1 - options.floor) * d * d * (3 - 2 * d), 1e-5) << x;
    }
  }
  const std::vector<float> all = solver.weights(std::vector<uint8_t>(grid.numVertices(), 1), options);
  for (float x : all) EXPECT_EQ(x, 1.0f);
}

}  // namespace
}  // namespace flexi

namespace flexi {
namespace {

TEST(SrgbEncode, TableEncoderEqualsTheFormulaBitForBit) {
  // Every float in [0, 1] would be 2^30 values; check a dense sweep plus every threshold's
  // neighbours, where an off-by-one would show.
  for (int k = 0; k <= 2000000; ++k) {
    const float l = float(k) / 2000000.0f;
    ASSERT_EQ(encodeSrgb8(l), quantize8(linearToSrgb(l))) << l;
  }
  for (int b = 1; b <= 255; ++b) {
    const float t = detail::srgbEncodeTable().threshold[b];
    for (float l : {std::nextafter(t, 0.0f), t, std::nextafter(t, 1.0f)}) ASSERT_EQ(encodeSrgb8(l), quantize8(linearToSrgb(l)));
  }
  EXPECT_EQ(encodeSrgb8(-1.0f), 0);
  EXPECT_EQ(encodeSrgb8(std::nanf("")), 0);
  EXPECT_EQ(encodeSrgb8(7.0f), 255);
}

}  // namespace
}  // namespace flexi
