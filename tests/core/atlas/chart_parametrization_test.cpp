#include "core/atlas/chart_parametrization.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numeric>

#include "core/atlas/chart_embedding.h"
#include "core/atlas/lscm.h"
#include "core/mesh/primitives.h"
#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

ChartMesh wholeMesh(const Mesh& m) {
  ChartMesh c;
  c.positions = m.positions;
  c.tris = m.faces;
  c.faces.resize(static_cast<size_t>(m.numFaces()));
  std::iota(c.faces.begin(), c.faces.end(), 0);
  return c;
}

// Largest relative spread of |uv edge| / |surface edge| over the chart: 0 for a similarity.
double edgeRatioSpread(const ChartMesh& c, const TexCoords& uv) {
  double lo = INFINITY, hi = 0.0;
  for (Eigen::Index f = 0; f < c.tris.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = c.tris(f, k), b = c.tris(f, (k + 1) % 3);
      const double r = (uv.row(a) - uv.row(b)).norm() / (c.positions.row(a) - c.positions.row(b)).norm();
      lo = std::min(lo, r);
      hi = std::max(hi, r);
    }
  return hi / lo - 1.0;
}

double worstEdgeRatio(const ChartMesh& c, const TexCoords& uv) {
  double worst = 0.0;
  for (Eigen::Index f = 0; f < c.tris.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = c.tris(f, k), b = c.tris(f, (k + 1) % 3);
      worst = std::max(worst,
                       std::abs((uv.row(a) - uv.row(b)).norm() / (c.positions.row(a) - c.positions.row(b)).norm() - 1));
    }
  return worst;
}

TEST(ChartParametrization, SingleFaceAndPlanarChartsAreExact) {
  const ChartMesh one = wholeMesh(test::meshFrom({{1, 2, 3}, {2, 2, 4}, {1, 5, 3}}, {{0, 1, 2}}));
  const ChartParametrization p = parametrizeChart(one);
  EXPECT_EQ(p.method, ChartFlattening::kSingleFace);
  EXPECT_LT(worstEdgeRatio(one, p.uv), 1e-12);
  EXPECT_TRUE(checkChartEmbedding(p.uv, one.tris).isEmbedding());

  Mesh g = makeGrid(2.0, 1.0, 10, 5);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Eigen::Vector3d(-1, 2, 0.5).normalized()).toRotationMatrix();
  for (Eigen::Index v = 0; v < g.positions.rows(); ++v)
    g.positions.row(v) = (R * g.positions.row(v).transpose()).transpose();
  const ChartMesh plane = wholeMesh(g);
  const ChartParametrization q = parametrizeChart(plane);
  EXPECT_EQ(q.method, ChartFlattening::kPlanar);
  EXPECT_LT(worstEdgeRatio(plane, q.uv), 1e-12);
  EXPECT_TRUE(checkChartEmbedding(q.uv, plane.tris).isEmbedding());
}

TEST(ChartParametrization, CurvedChartsUseLscm) {
  const ChartMesh side = wholeMesh(makeCylinder(1.0, 1.0, 12, 4, /*capped=*/false));  // seam open
  const ChartParametrization p = parametrizeChart(side);
  EXPECT_EQ(p.method, ChartFlattening::kLscm);
  // Developable: LSCM unfolds it isometrically up to the scale its pins set (their chord).
  EXPECT_LT(edgeRatioSpread(side, p.uv), 1e-6);
}

TEST(ChartParametrization, SaddleFanFallsBackToProjection) {
  // Seven faces around a vertex, rim vertices alternately 0.5 above and below its plane over 330°
  // of azimuth: each face's angle at the centre is 70°, 489° in all. A conformal map keeps those
  // angles, so LSCM must overlap; the projection onto the mean plane keeps the 330°.
  std::vector<Eigen::Vector3d> pts{{0, 0, 0}};
  for (int k = 0; k <= 7; ++k) {
    const double a = k * (330.0 / 7.0) * M_PI / 180.0;
    pts.emplace_back(std::cos(a), std::sin(a), k % 2 == 0 ? 0.5 : -0.5);
  }
  std::vector<Eigen::Vector3i> tris;
  for (int k = 0; k < 7; ++k) tris.emplace_back(0, 1 + k, 2 + k);
  const ChartMesh fan = wholeMesh(test::meshFrom(pts, tris));
  auto conformal = lscm(fan.positions, fan.tris);
  ASSERT_TRUE(conformal.hasValue());
  EXPECT_FALSE(checkChartEmbedding(*conformal, fan.tris).isEmbedding());
  const ChartParametrization p = parametrizeChart(fan);
  EXPECT_EQ(p.method, ChartFlattening::kProjection);
  EXPECT_TRUE(checkChartEmbedding(p.uv, fan.tris).isEmbedding());
  EXPECT_STREQ(toString(p.method), "projection");
}

TEST(ChartParametrization, SpiralRampFails) {
  // A flat ramp winding 1.6 times: every flattening covers its start twice.
  const int n = 80;
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector3i> tris;
  for (int i = 0; i <= n; ++i) {
    const double a = 1.6 * 2.0 * M_PI * i / n;
    pts.emplace_back(std::cos(a), std::sin(a), 0.05 * a);
    pts.emplace_back(2.0 * std::cos(a), 2.0 * std::sin(a), 0.05 * a);
  }
  for (int i = 0; i < n; ++i) {
    tris.emplace_back(2 * i, 2 * i + 1, 2 * i + 3);
    tris.emplace_back(2 * i, 2 * i + 3, 2 * i + 2);
  }
  const ChartParametrization p = parametrizeChart(wholeMesh(test::meshFrom(pts, tris)));
  EXPECT_EQ(p.method, ChartFlattening::kFailed);
  EXPECT_EQ(p.uv.rows(), 0);
}

}  // namespace
}  // namespace flexi
