#include "core/atlas/chart_adjacency.h"

#include <gtest/gtest.h>

#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"
#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

using test::meshFrom;

int linkedHalfEdges(const ChartAdjacency& a) { return static_cast<int>((a.neighbor.array() >= 0).count()); }

TEST(ChartAdjacency, GridLinksEveryInteriorEdgeBothWays) {
  const Mesh g = makeGrid(3.0, 2.0, 3, 2);  // 12 faces
  const ChartAdjacency a = buildChartAdjacency(g.positions, g.faces);
  // Interior edges of a 3 x 2 grid of split squares: 3 horizontal, 4 vertical, 6 diagonals.
  EXPECT_EQ(linkedHalfEdges(a), 2 * 13);
  for (Eigen::Index f = 0; f < g.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t h = a.neighbor(f, k);
      if (h < 0) continue;
      EXPECT_EQ((a.neighbor.row(h).array() == f).count(), 1) << "face " << f << " edge " << k;
      // The linked face uses the same two vertices.
      const int32_t u = g.faces(f, k), v = g.faces(f, (k + 1) % 3);
      EXPECT_TRUE((g.faces.row(h).array() == u).any() && (g.faces.row(h).array() == v).any());
    }
  for (uint8_t d : a.degenerate) EXPECT_EQ(d, 0);
}

TEST(ChartAdjacency, NonManifoldEdgeIsABoundary) {
  // Three faces on edge 0-1 (a fin): that edge links nothing, even between the two coplanar ones.
  const Mesh m =
      meshFrom({{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}, {0.5, 0, 1}}, {{0, 1, 2}, {1, 0, 3}, {0, 1, 4}});
  const ChartAdjacency a = buildChartAdjacency(m.positions, m.faces);
  EXPECT_EQ(linkedHalfEdges(a), 0);
  // Without the fin the two coplanar faces are linked across edge 0-1.
  const Mesh two = meshFrom({{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}}, {{0, 1, 2}, {1, 0, 3}});
  const ChartAdjacency b = buildChartAdjacency(two.positions, two.faces);
  EXPECT_EQ(b.neighbor(0, 0), 1);
  EXPECT_EQ(b.neighbor(1, 0), 0);
  EXPECT_EQ(linkedHalfEdges(b), 2);
}

TEST(ChartAdjacency, InconsistentOrientationAndDuplicatesAreBoundaries) {
  // Faces 0 and 1 traverse edge 0->1 in the same direction (one is flipped).
  const Mesh flipped = meshFrom({{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, -1, 0}}, {{0, 1, 2}, {0, 1, 3}});
  EXPECT_EQ(linkedHalfEdges(buildChartAdjacency(flipped.positions, flipped.faces)), 0);
  // A duplicated face: every edge is used twice in the same direction.
  const Mesh dup = meshFrom({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}, {1, 2, 0}});
  EXPECT_EQ(linkedHalfEdges(buildChartAdjacency(dup.positions, dup.faces)), 0);
  // A face and its reverse form a consistently oriented closed "pillow": linked on all edges
  // (the segmentation separates them by their opposite normals).
  const Mesh pillow = meshFrom({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}, {1, 0, 2}});
  EXPECT_EQ(linkedHalfEdges(buildChartAdjacency(pillow.positions, pillow.faces)), 6);
}

TEST(ChartAdjacency, DegenerateFacesHaveNoLinks) {
  // Face 1 is collinear, face 2 repeats a vertex; face 3 is a thin but valid sliver.
  const Mesh m = meshFrom({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {2, 0, 0}, {0.5, 1e-6, 0}},
                          {{0, 1, 2}, {0, 3, 1}, {1, 1, 2}, {0, 1, 4}});
  const ChartAdjacency a = buildChartAdjacency(m.positions, m.faces);
  EXPECT_EQ(a.degenerate, (std::vector<uint8_t>{0, 1, 1, 0}));
  EXPECT_TRUE((a.neighbor.row(1).array() < 0).all());
  EXPECT_TRUE((a.neighbor.row(2).array() < 0).all());
  EXPECT_FALSE(isDegenerateFace({0, 0, 0}, {1, 0, 0}, {0.5, 1e-9, 0}));
  EXPECT_TRUE(isDegenerateFace({0, 0, 0}, {1, 0, 0}, {0.5, 1e-13, 0}));
  EXPECT_TRUE(isDegenerateFace({1, 1, 1}, {1, 1, 1}, {1, 1, 1}));
}

TEST(ChartAdjacency, WeldedCylinderSeamIsLinked) {
  const Mesh c = makeCylinder(1.0, 1.0, 8, 2, /*capped=*/false);
  const ChartAdjacency raw = buildChartAdjacency(c.positions, c.faces);
  const WeldedMesh w = weldByPosition(c);
  const ChartAdjacency welded = buildChartAdjacency(w.positions, w.faces);
  // Welding joins the seam column: 2 stacks of one vertical edge each.
  EXPECT_EQ(linkedHalfEdges(welded) - linkedHalfEdges(raw), 2 * 2);
}

}  // namespace
}  // namespace flexi
