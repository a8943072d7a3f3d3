#include "core/atlas/chart_mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>
#include <set>

#include "core/mesh/primitives.h"
#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

struct Fixture {
  WeldedMesh welded;
  ChartAdjacency adjacency;
  explicit Fixture(const Mesh& m)
      : welded(weldByPosition(m)), adjacency(buildChartAdjacency(welded.positions, welded.faces)) {}
};

std::vector<int32_t> allFaces(const Mesh& m) {
  std::vector<int32_t> f(static_cast<size_t>(m.numFaces()));
  std::iota(f.begin(), f.end(), 0);
  return f;
}

TEST(ChartMesh, WholeGridKeepsItsVertices) {
  const Mesh g = makeGrid(1.0, 1.0, 6, 6);
  Fixture fx(g);
  ChartMeshBuilder builder(fx.welded, fx.adjacency);
  const ChartMesh c = builder.build(allFaces(g));
  EXPECT_EQ(c.positions.rows(), 49);
  ASSERT_EQ(c.tris.rows(), g.faces.rows());
  for (Eigen::Index i = 0; i < c.tris.rows(); ++i)
    for (int k = 0; k < 3; ++k)
      EXPECT_EQ(c.positions.row(c.tris(i, k)), g.positions.row(g.faces(c.faces[i], k))) << i << "," << k;
}

TEST(ChartMesh, VerticesSplitWhereFansMeetOnlyAtAPoint) {
  // A hexagonal fan around vertex 0; the chart takes faces 0, 1 and 3, 4: two fans of two faces
  // that touch only at the centre, so the centre becomes two chart vertices.
  std::vector<Eigen::Vector3d> pts{{0, 0, 0}};
  for (int k = 0; k < 6; ++k) pts.emplace_back(std::cos(k * M_PI / 3), std::sin(k * M_PI / 3), 0.0);
  std::vector<Eigen::Vector3i> tris;
  for (int k = 0; k < 6; ++k) tris.emplace_back(0, 1 + k, 1 + (k + 1) % 6);
  const Mesh fan = test::meshFrom(pts, tris);
  Fixture fx(fan);
  ChartMeshBuilder builder(fx.welded, fx.adjacency);
  const ChartMesh pinched = builder.build({0, 1, 3, 4});
  EXPECT_EQ(pinched.positions.rows(), 2 + 3 + 3);  // centre twice, three rim vertices per fan
  EXPECT_EQ(pinched.tris(0, 0), pinched.tris(1, 0));
  EXPECT_EQ(pinched.tris(2, 0), pinched.tris(3, 0));
  EXPECT_NE(pinched.tris(0, 0), pinched.tris(2, 0));
  // The whole fan shares one centre; five faces (an open fan) too.
  EXPECT_EQ(builder.build(allFaces(fan)).positions.rows(), 7);
  EXPECT_EQ(builder.build({0, 1, 2, 3, 4}).positions.rows(), 7);
}

TEST(ChartMesh, NonManifoldEdgeSplitsVertices) {
  // Three faces on edge 0-1: within one chart they share no link, so each gets its own copies.
  const Mesh fin =
      test::meshFrom({{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}, {0.5, 0, 1}}, {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}});
  Fixture fx(fin);
  ChartMeshBuilder builder(fx.welded, fx.adjacency);
  EXPECT_EQ(builder.build(allFaces(fin)).positions.rows(), 9);
}

TEST(ChartMesh, BisectionGivesTwoConnectedHalves) {
  const Mesh strip = makeGrid(20.0, 1.0, 40, 2);  // 160 faces
  Fixture fx(strip);
  ChartMeshBuilder builder(fx.welded, fx.adjacency);
  const auto [a, b] = builder.bisect(allFaces(strip));
  EXPECT_EQ(a.size() + b.size(), 160u);
  // The seeds are the strip's two ends: the halves split it near the middle.
  EXPECT_NEAR(static_cast<double>(a.size()), 80.0, 8.0);
  std::set<int32_t> sa(a.begin(), a.end()), sb(b.begin(), b.end());
  for (int32_t f : a) EXPECT_EQ(sb.count(f), 0u);
  for (const std::set<int32_t>* half : {&sa, &sb}) {
    std::set<int32_t> reached{*half->begin()};
    std::vector<int32_t> stack{*half->begin()};
    while (!stack.empty()) {
      const int32_t f = stack.back();
      stack.pop_back();
      for (int k = 0; k < 3; ++k) {
        const int32_t g = fx.adjacency.neighbor(f, k);
        if (g >= 0 && half->count(g) && reached.insert(g).second) stack.push_back(g);
      }
    }
    EXPECT_EQ(reached.size(), half->size());
  }
  // Two faces split one each.
  const auto [c, d] = builder.bisect({5, 6});
  EXPECT_EQ(c.size(), 1u);
  EXPECT_EQ(d.size(), 1u);
}

}  // namespace
}  // namespace flexi
