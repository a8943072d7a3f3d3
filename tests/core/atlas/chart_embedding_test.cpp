#include "core/atlas/chart_embedding.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "core/mesh/primitives.h"

namespace flexi {
namespace {

TexCoords planarUV(const Mesh& g) { return g.positions.leftCols<2>(); }

TEST(ChartEmbedding, GridIsAnEmbedding) {
  const Mesh g = makeGrid(2.0, 1.0, 30, 15);
  const ChartEmbeddingCheck c = checkChartEmbedding(planarUV(g), g.faces);
  EXPECT_EQ(c.flipped_faces, 0);
  EXPECT_FALSE(c.boundary_crossing);
  EXPECT_TRUE(c.isEmbedding());
}

TEST(ChartEmbedding, FoldedFacesAreCounted) {
  const Mesh g = makeGrid(2.0, 2.0, 2, 2);  // vertex 4 is the centre (1, 1)
  TexCoords uv = planarUV(g);
  ASSERT_EQ(uv.row(4), Eigen::RowVector2d(1.0, 1.0));
  uv.row(4) << 2.5, 1.0;  // dragged past the right side: the faces on its right fold over
  const ChartEmbeddingCheck c = checkChartEmbedding(uv, g.faces);
  EXPECT_GT(c.flipped_faces, 0);
  EXPECT_LT(c.flipped_faces, 8);
  EXPECT_FALSE(c.isEmbedding());
  // Mirroring the whole chart flips every face.
  TexCoords mirrored = planarUV(g);
  mirrored.col(0) *= -1.0;
  EXPECT_EQ(checkChartEmbedding(mirrored, g.faces).flipped_faces, g.numFaces());
}

// A strip of `n` quads around the origin from angle 0 to `turn` radians, radii 1 and 2.
Mesh annulusStrip(int n, double turn) {
  Mesh m;
  m.positions.resize(2 * (n + 1), 3);
  for (int i = 0; i <= n; ++i) {
    const double a = turn * i / n;
    m.positions.row(2 * i) << std::cos(a), std::sin(a), 0.0;
    m.positions.row(2 * i + 1) << 2 * std::cos(a), 2 * std::sin(a), 0.0;
  }
  m.faces.resize(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    m.faces.row(2 * i) << 2 * i, 2 * i + 1, 2 * i + 3;
    m.faces.row(2 * i + 1) << 2 * i, 2 * i + 3, 2 * i + 2;
  }
  return m;
}

TEST(ChartEmbedding, SelfOverlapShowsOnTheBoundary) {
  // Less than a full turn: an embedding. More than a full turn: no face is folded, but the strip
  // covers its start twice and its end edges cross the first ones.
  const Mesh open = annulusStrip(40, 1.9 * std::numbers::pi);
  const ChartEmbeddingCheck a = checkChartEmbedding(planarUV(open), open.faces);
  EXPECT_EQ(a.flipped_faces, 0);
  EXPECT_FALSE(a.boundary_crossing);
  const Mesh wrapped = annulusStrip(40, 2.2 * std::numbers::pi);
  const ChartEmbeddingCheck b = checkChartEmbedding(planarUV(wrapped), wrapped.faces);
  EXPECT_EQ(b.flipped_faces, 0);
  EXPECT_TRUE(b.boundary_crossing);
}

TEST(ChartEmbedding, HolesMustRunClockwise) {
  // A closed ring (the strip's last radial edge is its first): an annulus, outer loop
  // counter-clockwise, the hole clockwise.
  Mesh ring = annulusStrip(40, 2.0 * std::numbers::pi);
  for (Eigen::Index f = 0; f < ring.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (ring.faces(f, k) >= 80) ring.faces(f, k) -= 80;
  const ChartEmbeddingCheck a = checkChartEmbedding(planarUV(ring), ring.faces);
  EXPECT_TRUE(a.isEmbedding());
  EXPECT_EQ(a.outer_loops, 1);
  // A small triangle lying inside a large one: no fold, no crossing, but two counter-clockwise
  // loops, and the small one's region is covered twice.
  TexCoords nested(6, 2);
  nested << 0, 0, 4, 0, 0, 4, 1, 1, 2, 1, 1, 2;
  Triangles two(2, 3);
  two << 0, 1, 2, 3, 4, 5;
  const ChartEmbeddingCheck b = checkChartEmbedding(nested, two);
  EXPECT_EQ(b.flipped_faces, 0);
  EXPECT_FALSE(b.boundary_crossing);
  EXPECT_EQ(b.outer_loops, 2);
  EXPECT_FALSE(b.isEmbedding());
  // Side by side they are two outer loops too (not one chart's embedding).
  nested.bottomRows(3).col(0).array() += 10.0;
  EXPECT_EQ(checkChartEmbedding(nested, two).outer_loops, 2);
}

TEST(ChartEmbedding, ClosedChartsAreNeverEmbeddings) {
  // A tetrahedron's faces flattened anyhow: no boundary at all.
  TexCoords uv(4, 2);
  uv << 0, 0, 1, 0, 0, 1, 0.3, 0.3;
  Triangles tet(4, 3);
  tet << 0, 1, 2, 0, 3, 1, 1, 3, 2, 2, 3, 0;
  const ChartEmbeddingCheck c = checkChartEmbedding(uv, tet);
  EXPECT_EQ(c.outer_loops, 0);
  EXPECT_FALSE(c.isEmbedding());
}

TEST(ChartEmbedding, TouchingBoundaryVerticesCount) {
  // Exactly one full turn: the last radial edge lies on the first one (distinct vertices).
  const Mesh closed = annulusStrip(40, 2.0 * std::numbers::pi);
  TexCoords uv = planarUV(closed);
  uv.row(80) = uv.row(0);
  uv.row(81) = uv.row(1);
  const ChartEmbeddingCheck c = checkChartEmbedding(uv, closed.faces);
  EXPECT_EQ(c.flipped_faces, 0);
  EXPECT_TRUE(c.boundary_crossing);
}

}  // namespace
}  // namespace flexi
