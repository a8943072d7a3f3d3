#include "core/atlas/lscm.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <random>

#include "core/atlas/stretch.h"
#include "core/mesh/primitives.h"
#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

double twiceArea(const TexCoords& uv, const Triangles& f, Eigen::Index i) {
  const Eigen::Vector2d a = uv.row(f(i, 0)).transpose(), b = uv.row(f(i, 1)).transpose(),
                        c = uv.row(f(i, 2)).transpose();
  return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
}

StretchMetrics stretchOf(const Mesh& m, const TexCoords& uv) {
  return textureStretch(m.positions, m.faces, uv, m.faces);
}

// A 2 x 1 grid with its interior vertices jittered in the plane (irregular triangles), then
// rotated and moved to an arbitrary plane in space.
Mesh tiltedIrregularPlane() {
  Mesh g = makeGrid(2.0, 1.0, 24, 12);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.02, 0.02);
  for (Eigen::Index v = 0; v < g.positions.rows(); ++v) {
    const double x = g.positions(v, 0), y = g.positions(v, 1);
    if (x > 0 && x < 2 && y > 0 && y < 1) {
      g.positions(v, 0) += jitter(rng);
      g.positions(v, 1) += jitter(rng);
    }
  }
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  for (Eigen::Index v = 0; v < g.positions.rows(); ++v)
    g.positions.row(v) = (R * g.positions.row(v).transpose() + Eigen::Vector3d(5, -1, 2)).transpose();
  return g;
}

TEST(Lscm, PlaneIsReproducedUpToASimilarity) {
  const Mesh g = tiltedIrregularPlane();
  auto uv = lscm(g.positions, g.faces);
  ASSERT_TRUE(uv.hasValue()) << uv.status().toString();
  // Every edge keeps its length up to one common scale, which the pins fix at 1: pin1 sits at
  // its 3D distance from pin0, and a planar chart is flattened without distortion.
  double worst = 0.0;
  for (Eigen::Index f = 0; f < g.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = g.faces(f, k), b = g.faces(f, (k + 1) % 3);
      const double l3 = (g.positions.row(a) - g.positions.row(b)).norm();
      const double l2 = (uv->row(a) - uv->row(b)).norm();
      worst = std::max(worst, std::abs(l2 / l3 - 1.0));
    }
  EXPECT_LT(worst, 1e-9);
  for (Eigen::Index f = 0; f < g.faces.rows(); ++f) ASSERT_GT(twiceArea(*uv, g.faces, f), 0.0) << f;
  const StretchMetrics s = stretchOf(g, *uv);
  EXPECT_NEAR(s.l2, 1.0, 1e-6);
  EXPECT_NEAR(s.linf, 1.0, 1e-6);
}

TEST(Lscm, PinsLandWhereDocumented) {
  const Mesh g = makeGrid(1.0, 1.0, 4, 4);
  LscmOptions o;
  o.pin0 = 6;
  o.pin1 = 18;
  auto uv = lscm(g.positions, g.faces, o);
  ASSERT_TRUE(uv.hasValue()) << uv.status().toString();
  EXPECT_EQ(uv->row(6), Eigen::RowVector2d(0.0, 0.0));
  EXPECT_DOUBLE_EQ((*uv)(18, 0), (g.positions.row(18) - g.positions.row(6)).norm());
  EXPECT_EQ((*uv)(18, 1), 0.0);
}

TEST(Lscm, OpenCylinderIsDevelopedIsometrically) {
  // The side of a cylinder, cut open along its UV seam (the seam vertices are not welded): a
  // prism's faces unfold into the plane without distortion, and LSCM finds that unfolding.
  const Mesh c = makeCylinder(1.0, 2.0, 48, 16, /*capped=*/false);
  auto uv = lscm(c.positions, c.faces);
  ASSERT_TRUE(uv.hasValue()) << uv.status().toString();
  for (Eigen::Index f = 0; f < c.faces.rows(); ++f) ASSERT_GT(twiceArea(*uv, c.faces, f), 0.0) << f;
  const StretchMetrics s = stretchOf(c, *uv);
  EXPECT_NEAR(s.l2, 1.0, 1e-6);
  EXPECT_NEAR(s.linf, 1.0, 1e-6);
}

TEST(Lscm, SphericalCapIsConformalWithBoundedStretch) {
  // A cap of angular radius 40° (the default chart cone). The conformal map of a cap scales
  // lengths by a factor that varies between its centre and rim by about 1 / cos²(α/2) = 1.13 for
  // α = 40° (stereographic projection); normalized L∞ is therefore near sqrt(1.13) ≈ 1.06 and L2,
  // which only sees the variance of that factor, close to 1. Measured: L2 1.0026, L∞ 1.0641.
  const Mesh sphere = makeIcosphere(1.0, 5);
  std::vector<Eigen::Vector3i> tris;
  const double cos_cap = std::cos(40.0 * std::numbers::pi / 180.0);
  for (Eigen::Index f = 0; f < sphere.faces.rows(); ++f) {
    const Eigen::Vector3d c = (sphere.positions.row(sphere.faces(f, 0)) + sphere.positions.row(sphere.faces(f, 1)) +
                               sphere.positions.row(sphere.faces(f, 2)))
                                  .transpose()
                                  .normalized();
    if (c.dot(Eigen::Vector3d(0.3, 0.4, 1).normalized()) >= cos_cap) tris.push_back(sphere.faces.row(f).transpose());
  }
  Mesh cap = sphere;
  cap.faces.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) cap.faces.row(i) = tris[i].transpose();
  auto uv = lscm(cap.positions, cap.faces);
  ASSERT_TRUE(uv.hasValue()) << uv.status().toString();
  for (Eigen::Index f = 0; f < cap.faces.rows(); ++f) ASSERT_GT(twiceArea(*uv, cap.faces, f), 0.0) << f;
  const StretchMetrics s = stretchOf(cap, *uv);
  EXPECT_GT(s.l2, 1.0);
  EXPECT_LT(s.l2, 1.005);
  EXPECT_GT(s.linf, 1.04);
  EXPECT_LT(s.linf, 1.08);
  // Conformality: every triangle keeps its angles up to the discretization.
  double worst = 0.0;
  for (Eigen::Index f = 0; f < cap.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = cap.faces(f, k), b = cap.faces(f, (k + 1) % 3), c = cap.faces(f, (k + 2) % 3);
      const Eigen::Vector3d e1 = (cap.positions.row(b) - cap.positions.row(a)).transpose();
      const Eigen::Vector3d e2 = (cap.positions.row(c) - cap.positions.row(a)).transpose();
      const Eigen::Vector2d f1 = (uv->row(b) - uv->row(a)).transpose(), f2 = (uv->row(c) - uv->row(a)).transpose();
      const double a3 = std::acos(e1.normalized().dot(e2.normalized()));
      const double a2 = std::acos(std::clamp(f1.normalized().dot(f2.normalized()), -1.0, 1.0));
      worst = std::max(worst, std::abs(a3 - a2) * 180.0 / std::numbers::pi);
    }
  EXPECT_LT(worst, 1.5);  // measured 0.51° on this 20,480-face icosphere
}

TEST(Lscm, RejectsChartsItCannotSolve) {
  // Two triangles that share only a vertex: each could rotate freely about it.
  const Mesh bowtie = test::meshFrom({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -1, 0}}, {{0, 1, 2}, {0, 3, 4}});
  EXPECT_EQ(lscm(bowtie.positions, bowtie.faces).status().code(), StatusCode::kFailedPrecondition);
  const Mesh flat = test::meshFrom({{0, 0, 0}, {1, 0, 0}, {2, 0, 0}}, {{0, 1, 2}});
  EXPECT_EQ(lscm(flat.positions, flat.faces).status().code(), StatusCode::kFailedPrecondition);
  const Mesh g = makeGrid(1.0, 1.0, 2, 2);
  Triangles bad = g.faces;
  bad(0, 0) = 99;
  EXPECT_EQ(lscm(g.positions, bad).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(lscm(g.positions, Triangles(0, 3)).status().code(), StatusCode::kInvalidArgument);
  LscmOptions same;
  same.pin0 = same.pin1 = 3;
  EXPECT_EQ(lscm(g.positions, g.faces, same).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace flexi
