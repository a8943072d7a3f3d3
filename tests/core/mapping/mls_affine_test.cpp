#include "core/mapping/mls_affine.h"

#include <gtest/gtest.h>

#include "core/mesh/primitives.h"
#include "tests/core/mapping/mls_test_util.h"

namespace flexi {
namespace {

using testing::euclideanDistances;
using testing::spreadVertices;

struct Scene {
  Positions V;
  ConstraintPoints P;
  WeightMatrix W;
};

Scene makeScene(int n) {
  Mesh m = makeIcosphere(1.0, 3);
  // Stretch it so the scatter is anisotropic.
  m.positions.col(0) *= 2.0;
  m.positions.col(2) *= 0.7;
  Scene s;
  s.V = m.positions;
  const auto ids = spreadVertices(s.V, n);
  s.P.resize(n, 3);
  for (int i = 0; i < n; ++i) s.P.row(i) = s.V.row(ids[i]);
  s.W = mlsWeights(euclideanDistances(s.V, s.P, 4.0), MlsWeightOptions{});
  return s;
}

TEST(MlsAffine, ReproducesAnExactAffineCameraAtEveryVertex) {
  const Scene s = makeScene(12);
  Eigen::Matrix<double, 2, 3> M;
  M << 210.0, -35.0, 80.0, 14.0, 190.0, -120.0;
  const Eigen::Vector2d c(512.0, 384.0);
  ImagePoints q(s.P.rows(), 2);
  for (Eigen::Index i = 0; i < s.P.rows(); ++i) q.row(i) = (M * s.P.row(i).transpose() + c).transpose();
  MlsAffineSolver solver(s.V, s.P, s.W);
  ImagePoints T;
  std::vector<LocalCamera> cams;
  solver.map(q, &T, &cams);
  for (Eigen::Index v = 0; v < s.V.rows(); ++v) {
    const Eigen::Vector2d expected = M * s.V.row(v).transpose() + c;
    ASSERT_LT((T.row(v).transpose() - expected).norm(), 1e-6) << "vertex " << v;
    ASSERT_LT((cams[v].M - M).norm(), 1e-9 * M.norm()) << "vertex " << v;
    ASSERT_LT((cams[v].c - c).norm(), 1e-6) << "vertex " << v;
  }
}

TEST(MlsAffine, CachedDragUpdateEqualsFullRecompute) {
  const Scene s = makeScene(19);
  ImagePoints q(s.P.rows(), 2);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(0.0, 1000.0);
  for (Eigen::Index i = 0; i < q.rows(); ++i) q.row(i) << U(rng), U(rng);
  MlsAffineSolver solver(s.V, s.P, s.W);
  ImagePoints T;
  std::vector<LocalCamera> cams;
  solver.map(q, &T, &cams);
  // Drag constraint 5 in three steps, constraint 11 once.
  for (const auto& [i, dq] : std::vector<std::pair<int, Eigen::Vector2d>>{
           {5, {3.0, -2.0}}, {5, {40.5, 17.25}}, {11, {-100.0, 64.0}}, {5, {-0.125, 0.5}}}) {
    q.row(i) += dq.transpose();
    solver.applyImageDelta(i, dq, &T, &cams);
  }
  ImagePoints T_full;
  std::vector<LocalCamera> cams_full;
  solver.map(q, &T_full, &cams_full);
  EXPECT_LT((T - T_full).cwiseAbs().maxCoeff(), 1e-9);
  double worst_m = 0, worst_c = 0;
  for (size_t v = 0; v < cams.size(); ++v) {
    worst_m = std::max(worst_m, (cams[v].M - cams_full[v].M).cwiseAbs().maxCoeff());
    worst_c = std::max(worst_c, (cams[v].c - cams_full[v].c).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst_m, 1e-9);
  EXPECT_LT(worst_c, 1e-9);
}

TEST(MlsAffine, MatchesThePapersNormalEquationsPerVertex) {
  // The cached coefficients must give exactly M = (Σ w q̂ p̂^T)(Σ w p̂ p̂^T)^{-1}, c = q* - M p*.
  const Scene s = makeScene(9);
  ImagePoints q(s.P.rows(), 2);
  for (Eigen::Index i = 0; i < q.rows(); ++i)
    q.row(i) << 100.0 * std::sin(i * 1.3) + 300, 80.0 * std::cos(i * 0.7) + 200;
  MlsAffineSolver solver(s.V, s.P, s.W);
  ImagePoints T;
  std::vector<LocalCamera> cams;
  solver.map(q, &T, &cams);
  for (Eigen::Index v = 0; v < s.V.rows(); v += 37) {
    Eigen::Vector3d ps = Eigen::Vector3d::Zero();
    Eigen::Vector2d qs = Eigen::Vector2d::Zero();
    double W = 0;
    for (Eigen::Index i = 0; i < q.rows(); ++i) {
      W += s.W(v, i);
      ps += s.W(v, i) * s.P.row(i).transpose();
      qs += s.W(v, i) * q.row(i).transpose();
    }
    ps /= W, qs /= W;
    Eigen::Matrix<double, 2, 3> A = Eigen::Matrix<double, 2, 3>::Zero();
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
    for (Eigen::Index i = 0; i < q.rows(); ++i) {
      const Eigen::Vector3d ph = s.P.row(i).transpose() - ps;
      A += s.W(v, i) * (q.row(i).transpose() - qs) * ph.transpose();
      B += s.W(v, i) * ph * ph.transpose();
    }
    const Eigen::Matrix<double, 2, 3> M = A * B.inverse();
    EXPECT_LT((cams[v].M - M).norm(), 1e-9 * M.norm());
    EXPECT_LT((T.row(v).transpose() - (M * (s.V.row(v).transpose() - ps) + qs)).norm(), 1e-8);
  }
}

TEST(MlsAffine, CoplanarConstraintsStayFiniteAndExactInPlane) {
  // All constraints on the plane z = 0.3: the out-of-plane column of M is undetermined; the
  // regularization sets it to zero and keeps the in-plane camera exact.
  Mesh m = makeGrid(2.0, 1.0, 20, 10);
  Positions V = m.positions;
  V.col(2).setConstant(0.3);
  Positions Vtest = V;
  Vtest.col(2).setConstant(0.5);  // vertices off the plane
  ConstraintPoints P(5, 3);
  P << 0, 0, 0.3, 2, 0, 0.3, 2, 1, 0.3, 0, 1, 0.3, 1, 0.5, 0.3;
  Eigen::Matrix<double, 2, 3> M;
  M << 100, 20, 0, -10, 150, 0;
  const Eigen::Vector2d c(40, 60);
  ImagePoints q(5, 2);
  for (int i = 0; i < 5; ++i) q.row(i) = (M * P.row(i).transpose() + c).transpose();
  const WeightMatrix W = mlsWeights(euclideanDistances(Vtest, P, 2.3), MlsWeightOptions{});
  MlsAffineSolver solver(Vtest, P, W);
  ImagePoints T;
  std::vector<LocalCamera> cams;
  solver.map(q, &T, &cams);
  ASSERT_TRUE(T.allFinite());
  for (Eigen::Index v = 0; v < Vtest.rows(); ++v) {
    EXPECT_LT(std::abs(cams[v].M(0, 2)) + std::abs(cams[v].M(1, 2)), 1e-6);
    EXPECT_LT((cams[v].M.leftCols<2>() - M.leftCols<2>()).norm(), 1e-6);
  }
}

TEST(MlsWeights, UnreachableConstraintsGetZeroAndLonelyVerticesUniform) {
  Eigen::MatrixXd D(3, 2);
  const double inf = std::numeric_limits<double>::infinity();
  D << 0.0, 0.5, inf, 0.25, inf, inf;
  int lost = -1;
  const WeightMatrix W = mlsWeights(D, MlsWeightOptions{}, &lost);
  EXPECT_DOUBLE_EQ(W(0, 0), 1e3);
  EXPECT_DOUBLE_EQ(W(0, 1), 1.0 / (1e-3 + 0.25));
  EXPECT_EQ(W(1, 0), 0.0);
  EXPECT_EQ(W(2, 0), 1.0);
  EXPECT_EQ(W(2, 1), 1.0);
  EXPECT_EQ(lost, 1);
}

}  // namespace
}  // namespace flexi

namespace flexi {
namespace {

TEST(MlsAffine, DirectSolveEqualsTheCoefficientCache) {
  Mesh m = makeIcosphere(1.0, 3);
  m.positions.col(1) *= 1.4;
  const auto ids = testing::spreadVertices(m.positions, 15);
  ConstraintPoints P(15, 3);
  ImagePoints q(15, 2);
  for (int i = 0; i < 15; ++i) {
    P.row(i) = m.positions.row(ids[i]);
    q.row(i) << 500 + 200 * std::sin(1.7 * i), 400 + 150 * std::cos(0.9 * i);
  }
  const WeightMatrix W = mlsWeights(testing::euclideanDistances(m.positions, P, 3.0), MlsWeightOptions{});
  ImagePoints T_direct, T_cached;
  std::vector<LocalCamera> c_direct, c_cached;
  MomentTable scratch;
  solveMlsAffine(m.positions, P, W, q, &scratch, &T_direct, &c_direct);
  MlsAffineSolver(m.positions, P, W).map(q, &T_cached, &c_cached);
  EXPECT_LT((T_direct - T_cached).cwiseAbs().maxCoeff(), 1e-9);
  for (size_t v = 0; v < c_direct.size(); ++v) ASSERT_LT((c_direct[v].M - c_cached[v].M).cwiseAbs().maxCoeff(), 1e-9);
}

}  // namespace
}  // namespace flexi
