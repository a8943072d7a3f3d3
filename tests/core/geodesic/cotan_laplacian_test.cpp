#include "core/geodesic/cotan_laplacian.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <numbers>
#include <random>

#include "core/mesh/primitives.h"

namespace flexi {
namespace {

double maxAbs(const Eigen::SparseMatrix<double>& A) {
  double m = 0.0;
  for (int k = 0; k < A.outerSize(); ++k)
    for (Eigen::SparseMatrix<double>::InnerIterator it(A, k); it; ++it) m = std::max(m, std::abs(it.value()));
  return m;
}

// A flat grid whose interior vertices are jittered in the plane: irregular, non-Delaunay in
// places, but still planar, so the cotan Laplacian must reproduce linear functions exactly.
Mesh jitteredGrid(int n, double amount, unsigned seed) {
  Mesh m = makeGrid(1.0, 1.0, n, n);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-amount / n, amount / n);
  for (int j = 1; j < n; ++j)
    for (int i = 1; i < n; ++i) {
      const int v = j * (n + 1) + i;
      m.positions(v, 0) += u(rng);
      m.positions(v, 1) += u(rng);
    }
  return m;
}

TEST(CotanLaplacian, ConstantsAreInTheKernel) {
  const Mesh m = makeIcosphere(1.0, 3);
  auto op = CotanOperators::create(m.positions, m.faces);
  ASSERT_TRUE(op.hasValue()) << op.status().toString();
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(m.numVertices());
  const Eigen::VectorXd r = op->laplacian() * ones;
  // Each row is a sum of ~12 terms of size ~|L|; cancellation leaves a few ulps of |L|.
  EXPECT_LT(r.cwiseAbs().maxCoeff(), 1e-13 * maxAbs(op->laplacian()));
}

TEST(CotanLaplacian, IsExactlySymmetric) {
  const Mesh m = jitteredGrid(12, 0.3, 7);
  auto L = cotanLaplacian(m.positions, m.faces);
  ASSERT_TRUE(L.hasValue());
  const Eigen::SparseMatrix<double> Lt = L->transpose();
  // Both entries of an edge receive the same contributions in the same order.
  EXPECT_EQ((*L - Lt).cwiseAbs().sum(), 0.0);
}

TEST(CotanLaplacian, IsPositiveSemiDefiniteWithOneZeroEigenvalue) {
  for (const Mesh& m : {makeIcosphere(1.0, 2), jitteredGrid(10, 0.4, 3)}) {
    auto L = cotanLaplacian(m.positions, m.faces);
    ASSERT_TRUE(L.hasValue());
    const Eigen::MatrixXd dense = Eigen::MatrixXd(*L);
    const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(dense).eigenvalues();
    // Dense eigensolver accuracy is ~n·ulp·|L|; 1e-10·λmax is far above that and far below λ1.
    EXPECT_GT(ev[0], -1e-10 * ev.maxCoeff());
    EXPECT_LT(std::abs(ev[0]), 1e-10 * ev.maxCoeff());
    EXPECT_GT(ev[1], 1e-4 * ev.maxCoeff()) << "a connected mesh has a one-dimensional kernel";
  }
}

TEST(CotanLaplacian, LinearFunctionsAreHarmonicOnFlatMeshes) {
  for (const Mesh& m : {makeGrid(2.0, 1.0, 9, 7), jitteredGrid(11, 0.35, 11)}) {
    auto op = CotanOperators::create(m.positions, m.faces);
    ASSERT_TRUE(op.hasValue());
    const Eigen::VectorXd f =
        3.0 * m.positions.col(0) - 2.0 * m.positions.col(1) + Eigen::VectorXd::Constant(m.numVertices(), 0.5);
    const Eigen::VectorXd Lf = op->laplacian() * f;
    const double x0 = m.positions.col(0).minCoeff(), x1 = m.positions.col(0).maxCoeff();
    const double y0 = m.positions.col(1).minCoeff(), y1 = m.positions.col(1).maxCoeff();
    int interior = 0;
    for (int v = 0; v < m.numVertices(); ++v) {
      const double x = m.positions(v, 0), y = m.positions(v, 1);
      if (x == x0 || x == x1 || y == y0 || y == y1) continue;  // boundary rows carry the normal flux
      ++interior;
      // Terms are |L|·|f| ~ 10; rounding leaves ~1e-14.
      EXPECT_NEAR(Lf[v], 0.0, 1e-12) << "vertex " << v;
    }
    EXPECT_GT(interior, 40);
  }
}

TEST(CotanLaplacian, MassSumsToTheSurfaceArea) {
  {
    const Mesh g = makeGrid(2.0, 3.0, 8, 5);
    auto M = lumpedMass(g.positions, g.faces);
    ASSERT_TRUE(M.hasValue());
    EXPECT_NEAR(M->sum(), 6.0, 1e-12);
  }
  {
    // The inscribed icosphere's area falls short of 4πR² by O(h²/R²): with h ≈ 0.038R
    // (5 subdivisions) the measured deficit is 0.03%; 0.2% leaves room and rejects a wrong
    // lumping factor (area/2 or area/6 would be off by 50%+).
    const double R = 2.5;
    const Mesh s = makeIcosphere(R, 5);
    auto op = CotanOperators::create(s.positions, s.faces);
    ASSERT_TRUE(op.hasValue());
    const double sphere = 4.0 * std::numbers::pi * R * R;
    EXPECT_NEAR(op->mass().sum() / sphere, 1.0, 2e-3);
    EXPECT_LT(op->mass().sum(), sphere);  // inscribed polyhedron
    EXPECT_NEAR(op->mass().sum(), op->totalArea(), 1e-9 * sphere);
  }
}

TEST(CotanLaplacian, DivergenceOfGradientIsMinusLaplacian) {
  const Mesh m = makeIcosphere(1.0, 3);
  auto op = CotanOperators::create(m.positions, m.faces);
  ASSERT_TRUE(op.hasValue());
  EXPECT_EQ(op->numClampedFaces(), 0);
  std::mt19937 rng(5);
  std::normal_distribution<double> n01;
  Eigen::VectorXd u(m.numVertices());
  for (int v = 0; v < m.numVertices(); ++v) u[v] = n01(rng);
  const Eigen::VectorXd a = op->divergence(op->gradient(u));
  const Eigen::VectorXd b = -(op->laplacian() * u);
  EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-11 * b.cwiseAbs().maxCoeff());
}

TEST(CotanLaplacian, GradientOfALinearFunctionIsItsSlope) {
  const Mesh m = jitteredGrid(6, 0.3, 2);
  auto op = CotanOperators::create(m.positions, m.faces);
  ASSERT_TRUE(op.hasValue());
  const Eigen::VectorXd f = 3.0 * m.positions.col(0) - 2.0 * m.positions.col(1);
  const FaceVectors g = op->gradient(f);
  for (int f_i = 0; f_i < m.numFaces(); ++f_i) {
    EXPECT_NEAR(g(f_i, 0), 3.0, 1e-11);
    EXPECT_NEAR(g(f_i, 1), -2.0, 1e-11);
    EXPECT_NEAR(g(f_i, 2), 0.0, 1e-11);
  }
}

TEST(CotanLaplacian, DegenerateFacesContributeNothing) {
  // A square of two triangles plus: a zero-area face (a vertex on the midpoint of the diagonal)
  // and a face with a repeated index.
  Positions V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0.5, 0.5, 0;
  Triangles clean(2, 3);
  clean << 0, 1, 2, 0, 2, 3;
  Triangles dirty(4, 3);
  dirty << 0, 1, 2, 0, 2, 3, 0, 4, 2, 1, 1, 3;
  auto a = CotanOperators::create(V, clean);
  auto b = CotanOperators::create(V, dirty);
  ASSERT_TRUE(a.hasValue());
  ASSERT_TRUE(b.hasValue());
  EXPECT_TRUE(b->isDegenerate(2));
  EXPECT_TRUE(b->isDegenerate(3));
  EXPECT_FALSE(b->isDegenerate(0));
  EXPECT_FALSE(b->isLive(4));
  EXPECT_EQ(b->faceData().size(), 2u);
  EXPECT_EQ(Eigen::MatrixXd(b->laplacian()), Eigen::MatrixXd(a->laplacian()));
  EXPECT_EQ(b->mass(), a->mass());
  EXPECT_EQ(b->mass()[4], 0.0);
  EXPECT_TRUE(Eigen::MatrixXd(b->laplacian()).allFinite());
  const FaceVectors g = b->gradient(V.col(0));
  EXPECT_TRUE(g.allFinite());
  EXPECT_EQ(g.row(2).norm(), 0.0);
}

TEST(CotanLaplacian, NeedleCotangentsAreScaledToTheBound) {
  // A 1e-7 rad sliver next to a regular triangle: its largest cotangent is ~1e7.
  Positions V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1e-7, 0, 0.5, -0.8, 0;
  Triangles F(2, 3);
  F << 0, 1, 2, 0, 3, 1;
  CotanOptions opt;
  auto op = CotanOperators::create(V, F, opt);
  ASSERT_TRUE(op.hasValue());
  EXPECT_FALSE(op->isDegenerate(0));
  EXPECT_EQ(op->numClampedFaces(), 1);
  const Eigen::MatrixXd L = Eigen::MatrixXd(op->laplacian());
  ASSERT_TRUE(L.allFinite());
  // Off-diagonal weights are ½ cot: bounded by ½·max_cotangent (+ the regular face's ½ cot).
  EXPECT_LE(L.cwiseAbs().maxCoeff(), 0.5 * opt.max_cotangent * 2 + 2.0);
  const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(L).eigenvalues();
  EXPECT_GT(ev[0], -1e-9 * ev.maxCoeff()) << "uniform scaling keeps the sliver's stiffness PSD";
  EXPECT_GT(ev[1], 0.0);
}

// The same operator properties on the intrinsic Delaunay triangulation, where the faces are those
// of the triangulation and vectors live in each face's layout frame.
TEST(CotanLaplacian, IntrinsicDelaunayOperatorsKeepTheProperties) {
  CotanOptions intrinsic;
  intrinsic.triangulation = CotanTriangulation::kIntrinsicDelaunay;
  for (const Mesh& m : {makeIcosphere(1.0, 2), jitteredGrid(10, 0.4, 3)}) {
    auto op = CotanOperators::create(m.positions, m.faces, intrinsic);
    ASSERT_TRUE(op.hasValue()) << op.status().toString();
    EXPECT_EQ(op->triangulation(), CotanTriangulation::kIntrinsicDelaunay);
    const Eigen::SparseMatrix<double>& L = op->laplacian();
    const Eigen::SparseMatrix<double> Lt = L.transpose();
    EXPECT_EQ((L - Lt).cwiseAbs().sum(), 0.0);
    const Eigen::VectorXd ones = Eigen::VectorXd::Ones(m.numVertices());
    EXPECT_LT((L * ones).cwiseAbs().maxCoeff(), 1e-13 * maxAbs(L));
    const Eigen::VectorXd ev = Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(Eigen::MatrixXd(L)).eigenvalues();
    EXPECT_GT(ev[0], -1e-10 * ev.maxCoeff());
    EXPECT_GT(ev[1], 1e-4 * ev.maxCoeff());
    // The same surface, so the same area (the jittered grid's doubled cover counts half per sheet).
    auto input = CotanOperators::create(m.positions, m.faces);
    ASSERT_TRUE(input.hasValue());
    EXPECT_NEAR(op->mass().sum(), input->totalArea(), 1e-12 * input->totalArea());
    // divergence ∘ gradient = −L on the intrinsic faces (no clamping there).
    std::mt19937 rng(9);
    std::normal_distribution<double> n01;
    Eigen::VectorXd u(m.numVertices());
    for (int v = 0; v < m.numVertices(); ++v) u[v] = n01(rng);
    const FaceVectors g = op->gradient(u);
    EXPECT_EQ(g.rows(), op->numFaces());
    EXPECT_EQ(g.col(2).cwiseAbs().maxCoeff(), 0.0) << "layout frames are planar";
    const Eigen::VectorXd a = op->divergence(g);
    const Eigen::VectorXd b = -(L * u);
    EXPECT_LT((a - b).cwiseAbs().maxCoeff(), 1e-11 * b.cwiseAbs().maxCoeff());
  }
  EXPECT_STREQ(toString(CotanTriangulation::kInput), "input");
  EXPECT_STREQ(toString(CotanTriangulation::kIntrinsicDelaunay), "intrinsic-delaunay");
}

TEST(CotanLaplacian, RejectsBadInput) {
  const Mesh m = makeIcosphere(1.0, 1);
  EXPECT_EQ(CotanOperators::create(Positions(0, 3), m.faces).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(CotanOperators::create(m.positions, Triangles(0, 3)).status().code(), StatusCode::kInvalidArgument);
  Triangles bad = m.faces;
  bad(3, 1) = m.numVertices();
  EXPECT_EQ(CotanOperators::create(m.positions, bad).status().code(), StatusCode::kInvalidArgument);
  Positions nan = m.positions;
  nan(2, 2) = std::nan("");
  EXPECT_EQ(CotanOperators::create(nan, m.faces).status().code(), StatusCode::kInvalidArgument);
  Positions flat = Positions::Zero(3, 3);
  Triangles one(1, 3);
  one << 0, 1, 2;
  EXPECT_EQ(CotanOperators::create(flat, one).status().code(), StatusCode::kFailedPrecondition);
  CotanOptions intrinsic;
  intrinsic.triangulation = CotanTriangulation::kIntrinsicDelaunay;
  EXPECT_EQ(CotanOperators::create(flat, one, intrinsic).status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(CotanOperators::create(nan, m.faces, intrinsic).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace flexi
