#include "core/mapping/mls_similarity.h"

#include <gtest/gtest.h>

#include <Eigen/Dense>

#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"
#include "tests/core/mapping/mls_test_util.h"

namespace flexi {
namespace {

using testing::euclideanDistances;
using testing::rotation;
using testing::spreadVertices;

// One step of the paper's linear system built literally: A (2n x 4), B (2n), W = diag(w1, w1, ...),
// x = (A^T W A)^{-1} A^T W B, from transformed constraints p_{i,t} = s_t R_t p̂_i.
Eigen::Vector4d paperStep(const ConstraintPoints& P, const ImagePoints& q, const Eigen::VectorXd& w,
                          const SimilarityCamera& cam) {
  const Eigen::Index n = P.rows();
  Eigen::Vector3d ps = Eigen::Vector3d::Zero();
  Eigen::Vector2d qs = Eigen::Vector2d::Zero();
  for (Eigen::Index i = 0; i < n; ++i) ps += w[i] * P.row(i).transpose(), qs += w[i] * q.row(i).transpose();
  ps /= w.sum(), qs /= w.sum();
  Eigen::MatrixXd A(2 * n, 4);
  Eigen::VectorXd B(2 * n), Wd(2 * n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = cam.s * cam.R * (P.row(i).transpose() - ps);
    A.row(2 * i) << p.x(), 0, p.z(), -p.y();
    A.row(2 * i + 1) << p.y(), -p.z(), 0, p.x();
    B.segment<2>(2 * i) = q.row(i).transpose() - qs;
    Wd.segment<2>(2 * i).setConstant(w[i]);
  }
  const Eigen::MatrixXd AtW = A.transpose() * Wd.asDiagonal();
  return (AtW * A).ldlt().solve(AtW * B);
}

TEST(MlsSimilarity, OneIterationEqualsThePapersNormalEquations) {
  Mesh m = makeIcosphere(1.0, 2);
  const auto ids = spreadVertices(m.positions, 8);
  ConstraintPoints P(8, 3);
  for (int i = 0; i < 8; ++i) P.row(i) = m.positions.row(ids[i]);
  P.col(0) *= 1.7;
  ImagePoints q(8, 2);
  for (int i = 0; i < 8; ++i) q.row(i) << 300 + 90 * P(i, 0) + 7 * i, 200 - 80 * P(i, 1) + 3 * P(i, 2);
  Eigen::VectorXd w(8);
  for (int i = 0; i < 8; ++i) w[i] = 1.0 / (1e-3 + 0.05 * (i + 1));
  SimilarityCamera start;
  start.s = 70.0;
  start.R = rotation(0.3, {1, 2, 3});
  const Eigen::Vector4d x = paperStep(P, q, w, start);

  const WeightedMoments mo = weightedMoments(P, w.data());
  Eigen::Vector2d qs = Eigen::Vector2d::Zero();
  for (int i = 0; i < 8; ++i) qs += w[i] * q.row(i).transpose();
  qs /= w.sum();
  Eigen::Matrix<double, 2, 3> Q = Eigen::Matrix<double, 2, 3>::Zero();
  for (int i = 0; i < 8; ++i) Q += w[i] * (q.row(i).transpose() - qs) * (P.row(i).transpose() - mo.p_star).transpose();
  SimilarityOptions one;
  one.max_iterations = 1;
  one.max_step = 10.0;
  SimilarityCamera cam = start;
  refineSimilarity(mo.scatter, Q, one, &cam);
  // Expected update: s' = x0 = 1 + Δs, ω = v / s', R' = Rodrigues(ω) R.
  const double s_expected = start.s * x[0];
  const Eigen::Vector3d omega = x.tail<3>() / x[0];
  const Eigen::Matrix3d R_expected = Eigen::AngleAxisd(omega.norm(), omega.normalized()).toRotationMatrix() * start.R;
  EXPECT_NEAR(cam.s, s_expected, 1e-9 * s_expected);
  EXPECT_LT((cam.R - R_expected).norm(), 1e-9);
}

struct SphereScene {
  WeldedMesh mesh;
  VertexAdjacency adjacency;
  ConstraintPoints P;
  WeightMatrix W;
  Eigen::VectorXd F;
};

SphereScene makeScene(int n) {
  Mesh m = makeUVSphere(1.0, 24, 32);
  m.positions.col(1) *= 1.5;
  SphereScene s;
  s.mesh = weldByPosition(m);
  s.adjacency = vertexAdjacency(s.mesh.numVertices(), s.mesh.faces);
  const auto ids = spreadVertices(s.mesh.positions, n);
  s.P.resize(n, 3);
  for (int i = 0; i < n; ++i) s.P.row(i) = s.mesh.positions.row(ids[i]);
  const Eigen::MatrixXd D = euclideanDistances(s.mesh.positions, s.P, 3.6);
  s.W = mlsWeights(D, MlsWeightOptions{});
  s.F = D.rowwise().sum();
  return s;
}

TEST(MlsSimilarity, ReproducesAnExactScaledOrthographicCameraAtEveryVertex) {
  const SphereScene s = makeScene(10);
  const double scale = 180.0;
  const Eigen::Matrix3d R = rotation(0.9, {0.3, -1.0, 0.4});
  const Eigen::Matrix<double, 2, 3> M = scale * R.topRows<2>();
  const Eigen::Vector2d c(640, 360);
  ImagePoints q(s.P.rows(), 2);
  for (Eigen::Index i = 0; i < q.rows(); ++i) q.row(i) = (M * s.P.row(i).transpose() + c).transpose();
  ImagePoints T;
  std::vector<LocalCamera> cams;
  MappingStats stats;
  solveMlsSimilarity(s.mesh.positions, s.P, s.W, q, s.adjacency, s.F, SimilarityOptions{}, &T, &cams, &stats);
  for (Eigen::Index v = 0; v < T.rows(); ++v) {
    const Eigen::Vector2d expected = M * s.mesh.positions.row(v).transpose() + c;
    ASSERT_LT((T.row(v).transpose() - expected).norm(), 1e-6) << "vertex " << v;
    ASSERT_LT((cams[v].M - M).norm(), 1e-9 * scale) << "vertex " << v;
  }
  EXPECT_EQ(stats.not_converged, 0);
  EXPECT_GE(stats.iterations_mean, 1.0);
  EXPECT_LE(stats.iterations_max, 20);
}

TEST(MlsSimilarity, SatisfiesBothConstraintsOfEquation4OnInexactData) {
  // Image points that no single similarity explains (an anisotropic, sheared "photo").
  const SphereScene s = makeScene(14);
  ImagePoints q(s.P.rows(), 2);
  for (Eigen::Index i = 0; i < q.rows(); ++i)
    q.row(i) << 400 + 150 * s.P(i, 0) + 60 * s.P(i, 2) + 20 * s.P(i, 1) * s.P(i, 1),
        300 - 90 * s.P(i, 1) + 30 * s.P(i, 0) * s.P(i, 2);
  ImagePoints T;
  std::vector<LocalCamera> cams;
  MappingStats stats;
  solveMlsSimilarity(s.mesh.positions, s.P, s.W, q, s.adjacency, s.F, SimilarityOptions{}, &T, &cams, &stats);
  ASSERT_TRUE(T.allFinite());
  for (const LocalCamera& cam : cams) {
    const Eigen::Vector3d m1 = cam.M.row(0).transpose(), m2 = cam.M.row(1).transpose();
    const double s2 = m1.squaredNorm();
    ASSERT_GT(s2, 0);
    EXPECT_LT(std::abs(m1.dot(m2)) / s2, 1e-9);
    EXPECT_LT(std::abs(m1.squaredNorm() - m2.squaredNorm()) / s2, 1e-9);
  }
  EXPECT_EQ(stats.not_converged, 0);
  std::printf("similarity iterations: mean %.2f, max %d\n", stats.iterations_mean, stats.iterations_max);
}

TEST(MlsSimilarity, ConvergedVertexIsAStationaryPointOfItsEnergy) {
  // The GN fixed point must be a true minimum of Eq. (6): perturbing s or R raises the energy.
  const SphereScene s = makeScene(11);
  ImagePoints q(s.P.rows(), 2);
  for (Eigen::Index i = 0; i < q.rows(); ++i) q.row(i) << 500 + 120 * s.P(i, 0) + 40 * s.P(i, 2), 250 - 130 * s.P(i, 1);
  ImagePoints T;
  std::vector<LocalCamera> cams;
  MappingStats stats;
  solveMlsSimilarity(s.mesh.positions, s.P, s.W, q, s.adjacency, s.F, SimilarityOptions{}, &T, &cams, &stats);
  for (Eigen::Index v = 0; v < T.rows(); v += 53) {
    const Eigen::VectorXd wrow = s.W.row(v).transpose();
    const double* w = wrow.data();
    auto energy = [&](const Eigen::Matrix<double, 2, 3>& M, const Eigen::Vector2d& c) {
      double e = 0;
      for (Eigen::Index i = 0; i < q.rows(); ++i)
        e += w[i] * (M * s.P.row(i).transpose() + c - q.row(i).transpose()).squaredNorm();
      return e;
    };
    const double s0 = cams[v].M.row(0).norm();
    const Eigen::Matrix3d R0 = [&] {
      Eigen::Matrix3d R;
      R.topRows<2>() = cams[v].M / s0;
      R.row(2) = R.row(0).cross(R.row(1));
      return R;
    }();
    const double e0 = energy(cams[v].M, cams[v].c);
    for (int axis = 0; axis < 4; ++axis)
      for (double h : {1e-4, -1e-4}) {
        Eigen::Matrix<double, 2, 3> M;
        if (axis == 3) {
          M = (s0 * (1 + h)) * R0.topRows<2>();
        } else {
          M = s0 * (Eigen::AngleAxisd(h, Eigen::Vector3d::Unit(axis)).toRotationMatrix() * R0).topRows<2>();
        }
        // Best translation for this M.
        Eigen::Vector2d c = Eigen::Vector2d::Zero();
        double W = 0;
        for (Eigen::Index i = 0; i < q.rows(); ++i)
          c += w[i] * (q.row(i).transpose() - M * s.P.row(i).transpose()), W += w[i];
        EXPECT_GE(energy(M, c / W), e0 * (1 - 1e-12)) << "vertex " << v << " axis " << axis;
      }
  }
}

}  // namespace
}  // namespace flexi
