#include "core/geodesic/intrinsic_triangulation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/geodesic/cotan_laplacian.h"
#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"
#include "tests/core/geodesic/bad_triangulations.h"

namespace flexi {
namespace {

// Every halfedge glued to a distinct halfedge running the other way with the same length: the
// cover is closed, oriented and edge-manifold.
void expectConsistentGluing(const IntrinsicTriangulation& T) {
  for (int32_t h = 0; h < T.numHalfedges(); ++h) {
    const int32_t t = T.twin(h);
    ASSERT_GE(t, 0);
    ASSERT_NE(t, h);
    ASSERT_EQ(T.twin(t), h);
    ASSERT_EQ(T.vertex(t), T.vertex(IntrinsicTriangulation::next(h))) << "halfedge " << h;
    ASSERT_EQ(T.vertex(h), T.vertex(IntrinsicTriangulation::next(t))) << "halfedge " << h;
    ASSERT_EQ(T.length(h), T.length(t));
  }
}

// Smallest Delaunay margin cot θ_k + cot θ_l, relative to its terms.
double worstDelaunayMargin(const IntrinsicTriangulation& T) {
  double worst = 0.0;
  for (int32_t h = 0; h < T.numHalfedges(); ++h) {
    const double a = T.cotOpposite(h), b = T.cotOpposite(T.twin(h));
    worst = std::min(worst, (a + b) / (1.0 + std::abs(a) + std::abs(b)));
  }
  return worst;
}

int negativeWeights(const Eigen::SparseMatrix<double>& L, double tol) {
  int n = 0;
  for (int c = 0; c < L.outerSize(); ++c)
    for (Eigen::SparseMatrix<double>::InnerIterator it(L, c); it; ++it)
      if (it.row() < it.col() && it.value() > tol) ++n;  // L_ij = −w_ij
  return n;
}

TEST(IntrinsicTriangulation, NonDelaunayDiagonalOfAFlatQuadIsFlipped) {
  // A rhombus split along its long diagonal: the angles opposite it are 2·atan(2) ≈ 127° each.
  Positions V(4, 3);
  V << -2, 0, 0, 2, 0, 0, 0, 1, 0, 0, -1, 0;
  Triangles F(2, 3);
  F << 0, 1, 2, 1, 0, 3;
  auto input = CotanOperators::create(V, F);
  ASSERT_TRUE(input.hasValue());
  EXPECT_GT(input->laplacian().coeff(0, 1), 0.0) << "the input's long diagonal has a negative weight";
  auto T = IntrinsicTriangulation::create(V, F);
  ASSERT_TRUE(T.hasValue()) << T.status().toString();
  EXPECT_EQ(T->stats().flips, 2);              // one per sheet
  EXPECT_EQ(T->stats().tufted_components, 1);  // four boundary edges: the doubled square
  EXPECT_EQ(T->stats().boundary_edges, 4);
  expectConsistentGluing(*T);
  EXPECT_GE(worstDelaunayMargin(*T), -1e-9);
  // The short diagonal (2 ↔ 3) now exists with its exact length, in both sheets (two edges, four
  // halfedges); no edge 0 ↔ 1 is left.
  int short_diagonals = 0;
  for (int32_t h = 0; h < T->numHalfedges(); ++h) {
    const int32_t a = T->vertex(h), b = T->vertex(IntrinsicTriangulation::next(h));
    EXPECT_FALSE((a == 0 && b == 1) || (a == 1 && b == 0));
    if ((a == 2 && b == 3) || (a == 3 && b == 2)) {
      ++short_diagonals;
      EXPECT_NEAR(T->length(h), 2.0, 1e-14);
    }
  }
  EXPECT_EQ(short_diagonals, 4);
  const CotanOperators op = CotanOperators::create(*T);
  EXPECT_EQ(op.laplacian().coeff(0, 1), 0.0);
  EXPECT_EQ(negativeWeights(op.laplacian(), 0.0), 0);
  EXPECT_NEAR(op.totalArea(), 4.0, 1e-14) << "the two sheets of a tufted cover count half each";
}

TEST(IntrinsicTriangulation, ClosedOrientedManifoldIsOneSheet) {
  const Mesh s = makeIcosphere(1.0, 3);
  auto T = IntrinsicTriangulation::create(s.positions, s.faces);
  ASSERT_TRUE(T.hasValue());
  EXPECT_EQ(T->numFaces(), s.numFaces());
  EXPECT_EQ(T->stats().tufted_components, 0);
  EXPECT_EQ(T->stats().components, 1);
  EXPECT_EQ(T->stats().mollify_delta, 0.0);
  expectConsistentGluing(*T);
  for (int32_t f = 0; f < T->numFaces(); ++f) EXPECT_FALSE(T->isTufted(f));
}

TEST(IntrinsicTriangulation, OpenNonManifoldAndMisorientedComponentsAreTufted) {
  // Two spheres: one clean, one with a face whose orientation is reversed (three misoriented
  // edges); and a grid (boundary) with a fin (one non-manifold edge).
  const Mesh s = makeIcosphere(1.0, 2);
  const Mesh g = makeGrid(1.0, 1.0, 4, 4);
  const int ns = s.numVertices(), ng = g.numVertices();
  Positions V(2 * ns + ng + 1, 3);
  V.topRows(ns) = s.positions;
  V.middleRows(ns, ns) = s.positions.rowwise() + Eigen::RowVector3d(3, 0, 0);
  V.middleRows(2 * ns, ng) = g.positions.rowwise() + Eigen::RowVector3d(0, 3, 0);
  // The fin hangs off the diagonal shared by the grid's first two faces (an interior edge).
  int fa = -1, fb = -1;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (g.faces(0, i) == g.faces(1, j)) (fa < 0 ? fa : fb) = g.faces(0, i);
  ASSERT_GE(fb, 0);
  V.row(2 * ns + ng) = 0.5 * (g.positions.row(fa) + g.positions.row(fb)) + Eigen::RowVector3d(0, 3, 0.3);
  Triangles F(2 * s.numFaces() + g.numFaces() + 1, 3);
  F.topRows(s.numFaces()) = s.faces;
  F.middleRows(s.numFaces(), s.numFaces()) = s.faces.array() + ns;
  F.row(s.numFaces()) = Eigen::RowVector3i(F(s.numFaces(), 0), F(s.numFaces(), 2), F(s.numFaces(), 1));
  F.middleRows(2 * s.numFaces(), g.numFaces()) = g.faces.array() + 2 * ns;
  F.bottomRows(1) << fa + 2 * ns, fb + 2 * ns, 2 * ns + ng;
  auto T = IntrinsicTriangulation::create(V, F);
  ASSERT_TRUE(T.hasValue()) << T.status().toString();
  const IntrinsicTriangulationStats& st = T->stats();
  EXPECT_EQ(st.components, 3);
  EXPECT_EQ(st.tufted_components, 2);
  EXPECT_EQ(st.misoriented_edges, 3);
  EXPECT_EQ(st.nonmanifold_edges, 1);
  EXPECT_EQ(st.boundary_edges, 16 + 2);  // the grid's outline and the fin's two free edges
  EXPECT_EQ(T->numFaces(), s.numFaces() + 2 * (s.numFaces() + g.numFaces() + 1));
  expectConsistentGluing(*T);
  EXPECT_GE(worstDelaunayMargin(*T), -1e-9);
  const CotanOperators op = CotanOperators::create(*T);
  // Each sheet pair counts once: the mass is the surface's.
  auto input = CotanOperators::create(V, F);
  ASSERT_TRUE(input.hasValue());
  EXPECT_NEAR(op.totalArea(), input->totalArea(), 1e-12 * input->totalArea());
}

TEST(IntrinsicTriangulation, EveryEdgeOfABadSphereBecomesDelaunay) {
  const testing::BadTriangulation bad = testing::badlyTriangulatedSphere();
  auto input = CotanOperators::create(bad.mesh.positions, bad.mesh.faces);
  ASSERT_TRUE(input.hasValue());
  const int negative_input = negativeWeights(input->laplacian(), 1e-12);
  EXPECT_GT(negative_input, 1000) << "the fixture is meant to have many non-Delaunay edges";
  auto T = IntrinsicTriangulation::create(bad.mesh.positions, bad.mesh.faces);
  ASSERT_TRUE(T.hasValue()) << T.status().toString();
  std::printf(
      "bad sphere: %d faces, %d negative input weights, %lld flips in %.1f ms, delta %.2g, %d non-manifold edges\n",
      bad.mesh.numFaces(), negative_input, static_cast<long long>(T->stats().flips), 1e3 * T->stats().seconds,
      T->stats().mollify_delta, T->stats().nonmanifold_edges);
  EXPECT_FALSE(T->stats().flip_limit_hit);
  EXPECT_GT(T->stats().flips, 1000);
  EXPECT_GT(T->stats().mollify_delta, 0.0) << "zero-area faces need mollification";
  EXPECT_GT(T->stats().nonmanifold_edges, 0);
  EXPECT_EQ(T->stats().tufted_components, 1);
  expectConsistentGluing(*T);
  EXPECT_GE(worstDelaunayMargin(*T), -1e-9);
  for (int32_t f = 0; f < T->numFaces(); ++f) ASSERT_GT(T->area(f), 0.0) << "face " << f;
  const CotanOperators op = CotanOperators::create(*T);
  // Weights that are zero up to rounding (co-circular quads) may come out ±1e-16.
  EXPECT_EQ(negativeWeights(op.laplacian(), 1e-9 * op.laplacian().diagonal().maxCoeff()), 0);
}

TEST(IntrinsicTriangulation, FlatSurfaceKeepsStraightEdges) {
  // On a plane every intrinsic edge between interior vertices is the straight segment: the
  // flips' planar layouts must reproduce |p_i − p_j| exactly. The jitter (a fifth of a cell) keeps
  // every triangle positively oriented — a folded mesh would not be the plane intrinsically —
  // while making about half of the diagonals non-Delaunay.
  const int n = 12;
  Mesh m = makeGrid(1.0, 1.0, n, n);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.2 / n, 0.2 / n);
  auto interior = [&](int v) { return v % (n + 1) != 0 && v % (n + 1) != n && v > n && v < n * (n + 1); };
  for (int v = 0; v < m.numVertices(); ++v)
    if (interior(v)) {
      m.positions(v, 0) += u(rng);
      m.positions(v, 1) += u(rng);
    }
  auto T = IntrinsicTriangulation::create(m.positions, m.faces);
  ASSERT_TRUE(T.hasValue());
  EXPECT_GT(T->stats().flips, 10);
  int checked = 0;
  for (int32_t h = 0; h < T->numHalfedges(); ++h) {
    const int32_t a = T->vertex(h), b = T->vertex(IntrinsicTriangulation::next(h));
    const double straight = (m.positions.row(a) - m.positions.row(b)).norm();
    EXPECT_GE(T->length(h), straight * (1 - 1e-12)) << "no path is shorter than the straight segment";
    if (!interior(a) || !interior(b) || a == b) continue;
    EXPECT_NEAR(T->length(h), straight, 1e-12) << a << " " << b;
    ++checked;
  }
  EXPECT_GT(checked, 500);
  // And the Laplacian still reproduces linear functions at interior vertices.
  const CotanOperators op = CotanOperators::create(*T);
  const Eigen::VectorXd f = 3.0 * m.positions.col(0) - 2.0 * m.positions.col(1);
  const Eigen::VectorXd Lf = op.laplacian() * f;
  for (int v = 0; v < m.numVertices(); ++v)
    if (interior(v)) {
      EXPECT_NEAR(Lf[v], 0.0, 1e-11) << v;
    }
}

TEST(IntrinsicTriangulation, MollificationGivesZeroAreaFacesAnArea) {
  // A square whose diagonal carries a zero-area face through its midpoint (a closed T-junction).
  Positions V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0.5, 0.5, 0;
  Triangles F(4, 3);
  F << 0, 1, 2, 0, 4, 3, 4, 2, 3, 0, 2, 4;  // (0, 2, 4): zero area
  auto T = IntrinsicTriangulation::create(V, F);
  ASSERT_TRUE(T.hasValue()) << T.status().toString();
  IntrinsicTriangulationOptions defaults;
  auto input = CotanOperators::create(V, F);
  ASSERT_TRUE(input.hasValue());
  EXPECT_NEAR(T->stats().mollify_delta, defaults.mollify_factor * T->meanInputEdgeLength(),
              1e-3 * defaults.mollify_factor * T->meanInputEdgeLength());
  for (int32_t f = 0; f < T->numFaces(); ++f) EXPECT_GT(T->area(f), 0.0);
  const CotanOperators op = CotanOperators::create(*T);
  EXPECT_TRUE(op.isLive(4)) << "the T-junction vertex takes part in the operators";
  EXPECT_TRUE(Eigen::MatrixXd(op.laplacian()).allFinite());
  // Without mollification the same input is refused.
  IntrinsicTriangulationOptions none;
  none.mollify_factor = 0.0;
  EXPECT_EQ(IntrinsicTriangulation::create(V, F, none).status().code(), StatusCode::kFailedPrecondition);
}

TEST(IntrinsicTriangulation, RejectsBadInput) {
  const Mesh m = makeIcosphere(1.0, 1);
  EXPECT_EQ(IntrinsicTriangulation::create(Positions(0, 3), m.faces).status().code(), StatusCode::kInvalidArgument);
  Triangles bad = m.faces;
  bad(3, 1) = -1;
  EXPECT_EQ(IntrinsicTriangulation::create(m.positions, bad).status().code(), StatusCode::kInvalidArgument);
  Triangles repeated(1, 3);
  repeated << 0, 0, 1;
  EXPECT_EQ(IntrinsicTriangulation::create(m.positions, repeated).status().code(), StatusCode::kFailedPrecondition);
  Triangles one(1, 3);
  one << 0, 1, 2;
  EXPECT_EQ(IntrinsicTriangulation::create(Positions::Zero(3, 3), one).status().code(),
            StatusCode::kFailedPrecondition);
  IntrinsicTriangulationOptions o;
  o.mollify_factor = -1.0;
  EXPECT_EQ(IntrinsicTriangulation::create(m.positions, m.faces, o).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace flexi
