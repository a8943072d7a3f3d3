#include "core/atlas/chart_packing.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

// Two triangles covering [0, w] x [0, h], rotated by `angle` about the origin and moved by (dx, dy).
PackingChart rectangle(double w, double h, double angle = 0.0, double dx = 0.0, double dy = 0.0) {
  PackingChart c;
  c.uv.resize(4, 2);
  const double cs = std::cos(angle), sn = std::sin(angle);
  const double pts[4][2] = {{0, 0}, {w, 0}, {w, h}, {0, h}};
  for (int i = 0; i < 4; ++i) c.uv.row(i) << cs * pts[i][0] - sn * pts[i][1] + dx, sn * pts[i][0] + cs * pts[i][1] + dy;
  c.faces.resize(2, 3);
  c.faces << 0, 1, 2, 0, 2, 3;
  return c;
}

// The packed charts as one atlas, for test::checkLayout.
Atlas asAtlas(const std::vector<PackingChart>& charts, const ChartPacking& p, int width, int height) {
  Atlas a;
  a.width = width;
  a.height = height;
  Eigen::Index rows = 0, faces = 0;
  for (size_t c = 0; c < charts.size(); ++c) {
    rows += p.uv[c].rows();
    faces += charts[c].faces.rows();
  }
  a.uvs.resize(rows, 2);
  a.face_uvs.resize(faces, 3);
  a.chart.resize(faces);
  Eigen::Index r = 0, f = 0;
  for (size_t c = 0; c < charts.size(); ++c) {
    a.uvs.middleRows(r, p.uv[c].rows()) = p.uv[c];
    for (Eigen::Index i = 0; i < charts[c].faces.rows(); ++i, ++f) {
      a.face_uvs.row(f) = charts[c].faces.row(i).array() + static_cast<int32_t>(r);
      a.chart[f] = static_cast<int>(c);
    }
    r += p.uv[c].rows();
  }
  return a;
}

void expectGuarantees(const std::vector<PackingChart>& charts, const ChartPacking& p, const ChartPackingOptions& o) {
  const test::LayoutReport r = test::checkLayout(asAtlas(charts, p, o.width, o.height), o.gutter + 1);
  EXPECT_EQ(r.cross_chart, 0);
  EXPECT_EQ(r.covered_twice, 0);
  EXPECT_GT(r.min_distance, o.gutter);
  EXPECT_GE(r.min_border, (o.gutter + 1) / 2);
  EXPECT_GE(r.uv_min, 0.0);
  EXPECT_LE(r.uv_max, 1.0);
  EXPECT_EQ(r.covered, p.covered_texels);
  EXPECT_TRUE(p.self_overlapping.empty());
}

TEST(ChartPacking, EqualSquaresFillTheAtlasNearlyOptimally) {
  // 16 unit squares in a 256 x 256 atlas with a gutter of 4: at best 4 per row, each S texels
  // wide with 4 empty texels between neighbours and 2 at each border: 4 S + 3·4 + 2·2 <= 256,
  // S <= 60. The skyline packer must come within 5% of that scale.
  std::vector<PackingChart> charts;
  for (int i = 0; i < 16; ++i) charts.push_back(rectangle(1.0, 1.0, 0.1 * i, 3.0 * i, -2.0 * i));
  ChartPackingOptions o;
  o.width = o.height = 256;
  o.gutter = 4;
  auto p = packCharts(charts, o);
  ASSERT_TRUE(p.hasValue()) << p.status().toString();
  EXPECT_GT(p->scale, 0.95 * 60.0);
  EXPECT_LE(p->scale, 61.0);
  expectGuarantees(charts, *p, o);
}

TEST(ChartPacking, MixedChartsKeepTheGuarantees) {
  std::vector<PackingChart> charts;
  for (int i = 0; i < 60; ++i) {
    const double w = 0.2 + 0.05 * (i % 7), h = 0.1 + 0.13 * (i % 5);
    charts.push_back(rectangle(w, h, 0.37 * i));
  }
  for (int gutter : {0, 1, 3, 8}) {
    ChartPackingOptions o;
    o.width = 512;
    o.height = 300;
    o.gutter = gutter;
    auto p = packCharts(charts, o);
    ASSERT_TRUE(p.hasValue()) << p.status().toString();
    expectGuarantees(charts, *p, o);
    // Rectangles of total area A cover about scale² A texels.
    double area = 0.0;
    for (int i = 0; i < 60; ++i) area += (0.2 + 0.05 * (i % 7)) * (0.1 + 0.13 * (i % 5));
    EXPECT_NEAR(static_cast<double>(p->covered_texels), p->scale * p->scale * area, 0.05 * p->scale * p->scale * area);
    EXPECT_GT(static_cast<double>(p->covered_texels) / (512.0 * 300.0), gutter <= 3 ? 0.6 : 0.5) << gutter;
  }
}

TEST(ChartPacking, ChartsTurnToTheirTightestBoxWithoutMirroring) {
  // A 4 x 1 rectangle tilted by 30°: packed with its long side horizontal, its corners on the
  // axes of the atlas, and its faces keep their winding.
  const std::vector<PackingChart> charts{rectangle(4.0, 1.0, std::numbers::pi / 6, 10.0, 5.0)};
  ChartPackingOptions o;
  o.width = o.height = 256;
  auto p = packCharts(charts, o);
  ASSERT_TRUE(p.hasValue()) << p.status().toString();
  const TexCoords& uv = p->uv[0];
  const Eigen::RowVector2d lo = uv.colwise().minCoeff(), hi = uv.colwise().maxCoeff();
  EXPECT_NEAR((hi - lo).x() / (hi - lo).y(), 4.0, 1e-9);
  for (int i = 0; i < 4; ++i) {
    const bool x_on_box = std::abs(uv(i, 0) - lo.x()) < 1e-12 || std::abs(uv(i, 0) - hi.x()) < 1e-12;
    const bool y_on_box = std::abs(uv(i, 1) - lo.y()) < 1e-12 || std::abs(uv(i, 1) - hi.y()) < 1e-12;
    EXPECT_TRUE(x_on_box && y_on_box) << "corner " << i;
  }
  auto winding = [](const TexCoords& t, int a, int b, int c) {
    return (t(b, 0) - t(a, 0)) * (t(c, 1) - t(a, 1)) - (t(b, 1) - t(a, 1)) * (t(c, 0) - t(a, 0));
  };
  EXPECT_GT(winding(charts[0].uv, 0, 1, 2), 0.0);
  EXPECT_GT(winding(uv, 0, 1, 2), 0.0);
  EXPECT_GT(winding(uv, 0, 2, 3), 0.0);
  // Filling the width: 256 - 2·2 border texels for a chart 4 units long (a little less: the
  // scale is bisected to 0.5%).
  EXPECT_NEAR(p->scale, 252.0 / 4.0, 0.02 * 63.0);
}

TEST(ChartPacking, SelfOverlappingChartsAreReported) {
  PackingChart c;
  c.uv.resize(6, 2);
  c.uv << 0, 0, 1, 0, 0, 1, 0.2, 0.2, 1.2, 0.2, 0.2, 1.2;  // two triangles, one on the other
  c.faces.resize(2, 3);
  c.faces << 0, 1, 2, 3, 4, 5;
  const std::vector<PackingChart> charts{rectangle(1.0, 1.0), c};
  auto p = packCharts(charts, {});
  ASSERT_TRUE(p.hasValue()) << p.status().toString();
  EXPECT_EQ(p->self_overlapping, std::vector<int32_t>{1});
}

TEST(ChartPacking, TooManyChartsForTheAtlasIsResourceExhausted) {
  // Each chart needs at least one texel, and texels of two charts are more than 4 apart: with
  // 2 border texels, at most (60 / 5 + 1)² = 169 charts fit in 64 x 64.
  std::vector<PackingChart> charts(200, rectangle(1.0, 1.0));
  ChartPackingOptions o;
  o.width = o.height = 64;
  auto p = packCharts(charts, o);
  ASSERT_FALSE(p.hasValue());
  EXPECT_EQ(p.status().code(), StatusCode::kResourceExhausted);
  charts.resize(100);
  auto q = packCharts(charts, o);
  ASSERT_TRUE(q.hasValue()) << q.status().toString();
  expectGuarantees(charts, *q, o);
}

TEST(ChartPacking, RejectsBadInputAndCancels) {
  const std::vector<PackingChart> one{rectangle(1.0, 1.0)};
  ChartPackingOptions o;
  o.width = 0;
  EXPECT_EQ(packCharts(one, o).status().code(), StatusCode::kInvalidArgument);
  o = {};
  o.gutter = -1;
  EXPECT_EQ(packCharts(one, o).status().code(), StatusCode::kInvalidArgument);
  std::vector<PackingChart> bad = one;
  bad[0].faces(0, 2) = 7;
  EXPECT_EQ(packCharts(bad, {}).status().code(), StatusCode::kInvalidArgument);
  bad = one;
  bad[0].uv(0, 0) = std::nan("");
  EXPECT_EQ(packCharts(bad, {}).status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(packCharts({}, {}).hasValue());
  o = {};
  int calls = 0;
  o.progress = [&](float) { return ++calls < 3; };
  auto p = packCharts(one, o);
  ASSERT_FALSE(p.hasValue());
  EXPECT_EQ(p.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(calls, 3);
}

}  // namespace
}  // namespace flexi
