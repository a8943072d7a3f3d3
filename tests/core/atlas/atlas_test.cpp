#include "core/atlas/atlas.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <random>

#include "core/atlas/chart_segmentation.h"
#include "core/io/mesh_reader.h"
#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"
#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

using test::checkLayout;
using test::LayoutReport;

Mesh withoutUVs(Mesh m) {
  m.uvs.resize(0, 2);
  m.face_uvs.resize(0, 3);
  return m;
}

Atlas generate(const Mesh& m, const AtlasOptions& options = {}) {
  Expected<Atlas> a = generateAtlas(m, options);
  EXPECT_TRUE(a.hasValue()) << a.status().toString();
  return a ? std::move(a).value() : Atlas{};
}

// The guarantees of atlas.h, texel by texel, plus the consistency of the stats with them.
void expectGuarantees(const Mesh& m, const Atlas& a, int gutter) {
  ASSERT_EQ(a.face_uvs.rows(), m.faces.rows());
  ASSERT_EQ(a.chart.size(), m.faces.rows());
  ASSERT_GE(a.face_uvs.minCoeff(), 0);
  ASSERT_LT(a.face_uvs.maxCoeff(), a.uvs.rows());
  const LayoutReport r = checkLayout(a, gutter + 1);
  EXPECT_EQ(r.cross_chart, 0);
  EXPECT_EQ(r.covered_twice, 0);
  EXPECT_GT(r.min_distance, gutter);
  EXPECT_GE(r.min_border, (gutter + 1) / 2);
  EXPECT_GE(r.uv_min, 0.0);
  EXPECT_LE(r.uv_max, 1.0);
  EXPECT_EQ(r.not_clockwise, 0);
  EXPECT_EQ(a.stats.flipped_faces, 0);
  EXPECT_TRUE(a.stats.generated);
  EXPECT_DOUBLE_EQ(a.stats.utilization, static_cast<double>(r.covered) / (double(a.width) * a.height));
  EXPECT_EQ(a.chart.maxCoeff() + 1, a.stats.charts);
  EXPECT_EQ((a.chart.array() < 0).count(), a.stats.degenerate_faces);
}

TEST(Atlas, RejectsBadSizesOptionsAndMeshes) {
  const Mesh m = makeIcosphere(1.0, 1);
  for (int size : {0, 255, 8193, -1024}) {
    AtlasOptions o;
    o.size = size;
    EXPECT_EQ(generateAtlas(m, o).status().code(), StatusCode::kInvalidArgument) << size;
    EXPECT_EQ(makeAtlas(m, o).status().code(), StatusCode::kInvalidArgument) << size;
  }
  const Mesh uv_sphere = makeUVSphere(1.0, 8, 8);
  EXPECT_EQ(atlasFromMeshUVs(uv_sphere, 256, 8193).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(atlasFromMeshUVs(m, 1024, 1024).status().code(), StatusCode::kInvalidArgument);  // no UVs
  for (int gutter : {-1, 65}) {
    AtlasOptions o;
    o.gutter = gutter;
    EXPECT_EQ(generateAtlas(m, o).status().code(), StatusCode::kInvalidArgument) << gutter;
  }
  AtlasOptions cone;
  cone.max_chart_cone_deg = 95.0;
  EXPECT_EQ(generateAtlas(m, cone).status().code(), StatusCode::kInvalidArgument);
  Mesh broken = m;
  broken.faces(3, 1) = 1000;
  EXPECT_EQ(generateAtlas(broken, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(generateAtlas(Mesh{}, {}).status().code(), StatusCode::kInvalidArgument);
}

TEST(Atlas, PlaneIsOneChartWithoutStretch) {
  const Mesh g = withoutUVs(makeGrid(2.0, 1.0, 40, 20));
  const Atlas a = generate(g);
  EXPECT_EQ(a.stats.charts, 1);
  EXPECT_NEAR(a.stats.stretch_l2, 1.0, 1e-9);
  EXPECT_NEAR(a.stats.stretch_linf, 1.0, 1e-9);
  expectGuarantees(g, a, 4);
  // A 2:1 rectangle spans the width: (1024 - 4) x (510 - 2) texels or so.
  EXPECT_GT(a.stats.utilization, 0.48);
}

TEST(Atlas, OpenCylinderIsDevelopedWithoutStretch) {
  // Welded, the side is a closed band: the cone cuts it into strips along the axis, each a
  // developable piece of a prism that LSCM unfolds isometrically. All charts share one density.
  const Mesh c = withoutUVs(makeCylinder(1.0, 3.0, 64, 24, /*capped=*/false));
  const Atlas a = generate(c);
  EXPECT_GE(a.stats.charts, 3);  // a 40° cone spans at most 80° + one segment of the 360°
  EXPECT_NEAR(a.stats.stretch_l2, 1.0, 1e-6);
  EXPECT_NEAR(a.stats.stretch_linf, 1.0, 1e-6);
  expectGuarantees(c, a, 4);
}

TEST(Atlas, IcosphereLayoutKeepsEveryGuarantee) {
  // 20,480 faces at the paper's 1024 x 1024. Charts are caps of at most ~40° angular radius;
  // LSCM stretches a cap's rim against its centre by 1 / cos²(20°) = 1.13 in area, i.e. a normalized
  // L∞ near sqrt(1.13) = 1.06 for the largest caps (lscm_test), and L2, which sees only the
  // variance of the scale, barely above 1. Measured: 19 charts, L2 1.0005, L∞ 1.035,
  // utilization 0.642 (skyline packing of round charts, 4-texel gutters). The floors leave
  // room for tie changes but fail if the cone, the common density or the packer regress.
  const Mesh m = makeIcosphere(1.0, 5);
  const Atlas a = generate(m);
  expectGuarantees(m, a, 4);
  EXPECT_GE(a.stats.charts, 9);
  EXPECT_LE(a.stats.charts, 40);
  EXPECT_LT(a.stats.stretch_l2, 1.01);
  EXPECT_LT(a.stats.stretch_linf, 1.1);
  EXPECT_GE(a.stats.utilization, 0.58);
  EXPECT_EQ(a.stats.degenerate_faces, 0);
  EXPECT_GT(a.stats.seconds, 0.0);
  EXPECT_EQ(a.width, 1024);
  EXPECT_EQ(a.height, 1024);
}

TEST(Atlas, GuaranteesHoldAcrossSizesAndGutters) {
  const Mesh m = makeIcosphere(1.0, 3);
  for (auto [size, gutter] : {std::pair{256, 0}, std::pair{256, 1}, std::pair{300, 7}, std::pair{512, 16}}) {
    AtlasOptions o;
    o.size = size;
    o.gutter = gutter;
    const Atlas a = generate(m, o);
    SCOPED_TRACE(testing::Message() << "size " << size << " gutter " << gutter);
    expectGuarantees(m, a, gutter);
    EXPECT_GT(a.stats.utilization, 0.35);
  }
}

TEST(Atlas, LargestSizeWorks) {
  // 8192 x 8192: the neighbourhood check of checkLayout would take too long here; count coverage
  // instead (no texel twice, the stats agree).
  const Mesh m = makeIcosphere(1.0, 3);
  AtlasOptions o;
  o.size = 8192;
  const Atlas a = generate(m, o);
  ASSERT_EQ(a.width, 8192);
  std::vector<uint8_t> seen(size_t{8192} * 8192, 0);
  int64_t covered = 0, twice = 0;
  for (Eigen::Index f = 0; f < m.faces.rows(); ++f) {
    Eigen::Vector2d q[3];
    for (int k = 0; k < 3; ++k) q[k] = a.uvs.row(a.face_uvs(f, k)).transpose() * 8192.0;
    rasterizeTriangle(q[0], q[1], q[2], 8192, 8192, [&](int i, int j, const Eigen::Vector3d&) {
      const size_t t = size_t(j) * 8192 + size_t(i);
      (seen[t] ? twice : covered) += 1;
      seen[t] = 1;
    });
  }
  EXPECT_EQ(twice, 0);
  EXPECT_DOUBLE_EQ(a.stats.utilization, covered / (8192.0 * 8192.0));
  EXPECT_GT(a.stats.utilization, 0.5);
  EXPECT_GE(a.uvs.minCoeff(), 0.0);
  EXPECT_LE(a.uvs.maxCoeff(), 1.0);
}

TEST(Atlas, MeshUVsPassThroughExactly) {
  const Mesh s = makeUVSphere(1.0, 16, 24);
  Expected<Atlas> a = makeAtlas(s);
  ASSERT_TRUE(a.hasValue()) << a.status().toString();
  EXPECT_FALSE(a->stats.generated);
  ASSERT_EQ(a->uvs.rows(), s.uvs.rows());
  EXPECT_TRUE((a->uvs.array() == s.uvs.array()).all());  // bit for bit
  EXPECT_TRUE((a->face_uvs.array() == s.face_uvs.array()).all());
  EXPECT_EQ(a->stats.charts, 1);  // the whole latitude/longitude rectangle is one island
  EXPECT_EQ(a->stats.flipped_faces, 0);
  EXPECT_EQ(a->stats.degenerate_faces, 0);
  EXPECT_GT(a->stats.stretch_l2, 1.0);  // a sphere on a rectangle is stretched
  // Every band covers its strip of the image except the two polar bands, whose triangles cover
  // half of theirs: 1 - 1/16.
  EXPECT_NEAR(a->stats.utilization, 1.0 - 1.0 / 16.0, 0.002);
  EXPECT_EQ(a->width, 1024);

  // A capped cylinder: the caps' UVs lie on the image's top and bottom rows (no UV area), and
  // join the side's island through their rim edges.
  const Mesh c = makeCylinder(1.0, 2.0, 12, 3, /*capped=*/true);
  Expected<Atlas> b = atlasFromMeshUVs(c, 512, 256);
  ASSERT_TRUE(b.hasValue()) << b.status().toString();
  EXPECT_EQ(b->stats.charts, 1);
  EXPECT_EQ(b->stats.degenerate_faces, 2 * 12);
  EXPECT_EQ(b->width, 512);
  EXPECT_EQ(b->height, 256);
  // The side maps u around the prism (perimeter 24 sin(π/12)) and v along its height (2) onto
  // 512 x 256 texels: the texel-to-surface map has singular values a = 24 sin(π/12) / 512 and
  // b = 2 / 256 on every side face, so the normalized L2 is sqrt((a² + b²) / (2 a b)).
  const double sa = 24.0 * std::sin(M_PI / 12.0) / 512.0, sb = 2.0 / 256.0;
  EXPECT_NEAR(b->stats.stretch_l2, std::sqrt((sa * sa + sb * sb) / (2.0 * sa * sb)), 1e-9);
  EXPECT_NEAR(b->stats.stretch_linf, std::max(sa, sb) / std::sqrt(sa * sb), 1e-9);
}

TEST(Atlas, MakeAtlasGeneratesWhenTheMeshUVsCannotBeUsed) {
  const Mesh s = makeUVSphere(1.0, 12, 16);
  AtlasOptions own;
  own.use_mesh_uvs = false;
  Expected<Atlas> a = makeAtlas(s, own);
  ASSERT_TRUE(a.hasValue());
  EXPECT_TRUE(a->stats.generated);
  Mesh tiled = s;
  tiled.uvs *= 2.0;  // a repeating texture: outside [0, 1]
  Expected<Atlas> b = makeAtlas(tiled);
  ASSERT_TRUE(b.hasValue());
  EXPECT_TRUE(b->stats.generated);
  Expected<Atlas> c = makeAtlas(makeIcosphere(1.0, 2));  // no UVs
  ASSERT_TRUE(c.hasValue());
  EXPECT_TRUE(c->stats.generated);
  // generateAtlas ignores the mesh's UVs.
  Expected<Atlas> d = generateAtlas(s);
  ASSERT_TRUE(d.hasValue());
  EXPECT_TRUE(d->stats.generated);
  expectGuarantees(s, *d, 4);
}

TEST(Atlas, ProgressIsMonotoneAndCancels) {
  const Mesh m = makeIcosphere(1.0, 3);
  std::vector<float> seen;
  AtlasOptions o;
  o.progress = [&](float f) {
    seen.push_back(f);
    return true;
  };
  ASSERT_TRUE(generateAtlas(m, o).hasValue());
  ASSERT_GE(seen.size(), 5u);
  EXPECT_EQ(seen.front(), 0.0f);
  EXPECT_EQ(seen.back(), 1.0f);
  for (size_t i = 1; i < seen.size(); ++i) EXPECT_GE(seen[i], seen[i - 1]) << i;
  // Cancelling at any report stops the computation with an error.
  for (size_t stop : {size_t{0}, size_t{1}, seen.size() / 2, seen.size() - 1}) {
    size_t calls = 0;
    o.progress = [&](float) { return calls++ < stop; };
    Expected<Atlas> a = generateAtlas(m, o);
    ASSERT_FALSE(a.hasValue()) << stop;
    EXPECT_EQ(a.status().code(), StatusCode::kFailedPrecondition);
    EXPECT_EQ(calls, stop + 1);
  }
  // makeAtlas on mesh UVs reports completion too, and can be cancelled there.
  int calls = 0;
  o.progress = [&](float f) {
    ++calls;
    return f < 1.0f;
  };
  EXPECT_EQ(makeAtlas(makeUVSphere(1.0, 8, 8), o).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(calls, 1);
}

TEST(Atlas, DegenerateFacesCollapseOntoAChart) {
  Mesh g = withoutUVs(makeGrid(1.0, 1.0, 6, 6));  // 49 vertices, 72 faces
  const int nf = g.numFaces();
  g.positions.conservativeResize(g.positions.rows() + 2, 3);
  g.positions.row(49) << 0.5, 0.5, 0.0;  // on the grid, but used only by an area-less face
  g.positions.row(50) << 9.0, 9.0, 9.0;  // used only by an area-less face
  g.faces.conservativeResize(nf + 4, 3);
  g.faces.row(nf) << 0, 0, 1;         // repeated vertex
  g.faces.row(nf + 1) << 0, 1, 2;     // collinear along the first row
  g.faces.row(nf + 2) << 50, 50, 50;  // a point away from everything
  g.faces.row(nf + 3) << 49, 24, 49;  // touches the grid at vertex 24
  const Atlas a = generate(g);
  EXPECT_EQ(a.stats.degenerate_faces, 4);
  EXPECT_EQ(a.stats.charts, 1);
  for (int f = nf; f < nf + 4; ++f) {
    EXPECT_EQ(a.chart[f], -1);
    EXPECT_EQ(a.face_uvs(f, 0), a.face_uvs(f, 1));
    EXPECT_EQ(a.face_uvs(f, 1), a.face_uvs(f, 2));
  }
  // A degenerate face touching the chart sits at one of its vertices: the UV of vertex 0, 1 or 24.
  auto uvOfVertex = [&](int v) {
    for (int f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k)
        if (g.faces(f, k) == v) return a.face_uvs(f, k);
    return -1;
  };
  EXPECT_EQ(a.face_uvs(nf, 0), uvOfVertex(0));
  EXPECT_EQ(a.face_uvs(nf + 1, 0), uvOfVertex(0));
  EXPECT_EQ(a.face_uvs(nf + 3, 0), uvOfVertex(24));
  expectGuarantees(g, a, 4);
  EXPECT_NEAR(a.stats.stretch_l2, 1.0, 1e-9);

  // A mesh without any area still gets a (trivial) atlas.
  const Mesh nothing = test::meshFrom({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 1, 2}, {1, 1, 1}});
  const Atlas b = generate(nothing);
  EXPECT_EQ(b.stats.charts, 0);
  EXPECT_EQ(b.stats.degenerate_faces, 2);
  EXPECT_EQ(b.stats.utilization, 0.0);
  ASSERT_GE(b.uvs.rows(), 1);
  EXPECT_GE(b.uvs.minCoeff(), 0.0);
}

TEST(Atlas, NonManifoldEdgesDuplicateFacesAndFlippedFaces) {
  Mesh m = makeIcosphere(1.0, 3);  // 1,280 faces
  const int nf = m.numFaces();
  const int nv = m.numVertices();
  // Fins: a new vertex off every 40th face's first edge, making that edge non-manifold.
  std::vector<Eigen::Vector3i> extra;
  std::vector<Eigen::Vector3d> pts;
  for (int f = 0; f < nf; f += 40) {
    const Eigen::Vector3d a = m.positions.row(m.faces(f, 0)).transpose(),
                          b = m.positions.row(m.faces(f, 1)).transpose();
    pts.push_back(0.5 * (a + b) * 1.3);
    extra.emplace_back(m.faces(f, 1), m.faces(f, 0), nv + static_cast<int>(pts.size()) - 1);
  }
  // Duplicates of every 25th face, and every 31st face turned over.
  for (int f = 0; f < nf; f += 25) extra.push_back(m.faces.row(f).transpose());
  for (int f = 3; f < nf; f += 31) std::swap(m.faces(f, 1), m.faces(f, 2));
  m.positions.conservativeResize(nv + static_cast<Eigen::Index>(pts.size()), 3);
  for (size_t i = 0; i < pts.size(); ++i) m.positions.row(nv + static_cast<Eigen::Index>(i)) = pts[i].transpose();
  m.faces.conservativeResize(nf + static_cast<Eigen::Index>(extra.size()), 3);
  for (size_t i = 0; i < extra.size(); ++i) m.faces.row(nf + static_cast<Eigen::Index>(i)) = extra[i].transpose();
  const Atlas a = generate(m);
  expectGuarantees(m, a, 4);
  EXPECT_EQ(a.stats.degenerate_faces, 0);
  // A duplicate never shares a chart with its original (their edges are non-manifold).
  for (int f = 0, i = 0; f < nf; f += 25, ++i) {
    const int dup = nf + static_cast<int>(pts.size()) + i;
    EXPECT_NE(a.chart[f], a.chart[dup]) << f;
  }
  EXPECT_LT(a.stats.stretch_l2, 1.05);
}

TEST(Atlas, ThousandsOfSeparateTriangles) {
  // 2,000 disjoint triangles of random shape and orientation: one chart each.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector3i> tris;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d c(10 * u(rng), 10 * u(rng), 10 * u(rng));
    for (int k = 0; k < 3; ++k) pts.push_back(c + 0.3 * Eigen::Vector3d(u(rng), u(rng), u(rng)));
    tris.emplace_back(3 * i, 3 * i + 1, 3 * i + 2);
  }
  const Mesh m = test::meshFrom(pts, tris);
  const Atlas a = generate(m);
  EXPECT_EQ(a.stats.charts, 2000);
  expectGuarantees(m, a, 4);
  EXPECT_NEAR(a.stats.stretch_l2, 1.0, 1e-9);
  EXPECT_NEAR(a.stats.stretch_linf, 1.0, 1e-9);
  EXPECT_GT(a.stats.utilization, 0.2);
}

TEST(Atlas, ChartsThatOverlapThemselvesAreSplit) {
  // A flat ramp winding 1.6 times around an axis with a small pitch: all normals within a few
  // degrees of the axis, so segmentation keeps it in one chart, but any flattening of it (LSCM or
  // projection) covers its start again. The atlas must split it until every part is embedded.
  const int n = 160;
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector3i> tris;
  for (int i = 0; i <= n; ++i) {
    const double a = 1.6 * 2.0 * M_PI * i / n, z = 0.05 * a;
    pts.emplace_back(std::cos(a), std::sin(a), z);
    pts.emplace_back(2.0 * std::cos(a), 2.0 * std::sin(a), z);
  }
  for (int i = 0; i < n; ++i) {
    tris.emplace_back(2 * i, 2 * i + 1, 2 * i + 3);
    tris.emplace_back(2 * i, 2 * i + 3, 2 * i + 2);
  }
  const Mesh ramp = test::meshFrom(pts, tris);
  const WeldedMesh w = weldByPosition(ramp);
  auto seg = segmentCharts(w.positions, w.faces, buildChartAdjacency(w.positions, w.faces));
  ASSERT_TRUE(seg.hasValue());
  ASSERT_EQ(seg->num_charts, 1);
  const Atlas a = generate(ramp);
  EXPECT_EQ(a.stats.charts, 2);  // bisected once: two halves of 0.8 turns
  expectGuarantees(ramp, a, 4);
  EXPECT_LT(a.stats.stretch_l2, 1.01);
}

TEST(Atlas, UnreferencedVerticesAreIgnored) {
  Mesh m = makeIcosphere(1.0, 2);
  const Eigen::Index nv = m.positions.rows();
  m.positions.conservativeResize(nv + 3, 3);
  m.positions.bottomRows(3) << 100, 0, 0, 0, 100, 0, 0, 0, 100;
  const Atlas a = generate(m);
  expectGuarantees(m, a, 4);
  // Same layout as without them.
  Mesh plain = makeIcosphere(1.0, 2);
  const Atlas b = generate(plain);
  EXPECT_EQ(a.stats.charts, b.stats.charts);
  EXPECT_DOUBLE_EQ(a.stats.utilization, b.stats.utilization);
}

TEST(Atlas, StanfordBunnyFromSharedData) {
  const std::string path = std::string(FLEXI_SHARED_DATA_DIR) + "/meshes/stanford_bunny/stanford-bunny.obj";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "shared mesh not found: " << path;
  Expected<Mesh> m = readMesh(path);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  AtlasOptions o;
  o.use_mesh_uvs = false;
  Expected<Atlas> a = makeAtlas(*m, o);
  ASSERT_TRUE(a.hasValue()) << a.status().toString();
  expectGuarantees(*m, *a, 4);
  // Measured: 151 charts, utilization 0.55, L2 1.001 (70K faces with holes, 1,114 components
  // counting unreferenced vertices).
  EXPECT_GT(a->stats.utilization, 0.45);
  EXPECT_LT(a->stats.stretch_l2, 1.02);
}

}  // namespace
}  // namespace flexi
