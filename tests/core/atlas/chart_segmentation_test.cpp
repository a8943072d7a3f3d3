#include "core/atlas/chart_segmentation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <set>

#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"
#include "tests/core/atlas/atlas_test_util.h"

namespace flexi {
namespace {

struct Segmented {
  WeldedMesh welded;
  ChartAdjacency adjacency;
  ChartSegmentation seg;
};

Segmented segment(const Mesh& m, const ChartSegmentationOptions& options = {}) {
  Segmented s;
  s.welded = weldByPosition(m);
  s.adjacency = buildChartAdjacency(s.welded.positions, s.welded.faces);
  auto seg = segmentCharts(s.welded.positions, s.welded.faces, s.adjacency, options);
  EXPECT_TRUE(seg.hasValue()) << seg.status().toString();
  if (seg) s.seg = *seg;
  return s;
}

Eigen::Vector3d faceNormal(const WeldedMesh& w, Eigen::Index f) {
  const Eigen::Vector3d a = w.positions.row(w.faces(f, 0)).transpose();
  return (w.positions.row(w.faces(f, 1)).transpose() - a).cross(w.positions.row(w.faces(f, 2)).transpose() - a);
}

// Every chart is one connected piece of the chart graph; every non-degenerate face has a chart.
void expectConnectedCharts(const Segmented& s) {
  const Eigen::VectorXi& chart = s.seg.chart;
  const int32_t nf = static_cast<int32_t>(chart.size());
  std::vector<int32_t> seen(static_cast<size_t>(nf), 0);
  std::set<int32_t> started;
  for (int32_t f = 0; f < nf; ++f) {
    if (s.adjacency.degenerate[f]) {
      EXPECT_EQ(chart[f], -1);
      continue;
    }
    ASSERT_GE(chart[f], 0);
    ASSERT_LT(chart[f], s.seg.num_charts);
    if (seen[f]) continue;
    EXPECT_TRUE(started.insert(chart[f]).second) << "chart " << chart[f] << " is in two pieces";
    std::vector<int32_t> stack{f};
    seen[f] = 1;
    while (!stack.empty()) {
      const int32_t g = stack.back();
      stack.pop_back();
      for (int k = 0; k < 3; ++k) {
        const int32_t h = s.adjacency.neighbor(g, k);
        if (h >= 0 && !seen[h] && chart[h] == chart[f]) {
          seen[h] = 1;
          stack.push_back(h);
        }
      }
    }
  }
  EXPECT_EQ(static_cast<int32_t>(started.size()), s.seg.num_charts);
}

TEST(ChartSegmentation, PlaneIsOneChart) {
  const Segmented s = segment(makeGrid(2.0, 1.0, 20, 10));
  EXPECT_EQ(s.seg.num_charts, 1);
  expectConnectedCharts(s);
}

TEST(ChartSegmentation, CubeHasOneChartPerSide) {
  const Segmented s = segment(test::makeCube(1.0));
  ASSERT_EQ(s.seg.num_charts, 6);
  expectConnectedCharts(s);
  for (int c = 0; c < 6; ++c) {
    std::vector<Eigen::Vector3d> normals;
    for (Eigen::Index f = 0; f < 12; ++f)
      if (s.seg.chart[f] == c) normals.push_back(faceNormal(s.welded, f).normalized());
    ASSERT_EQ(normals.size(), 2u) << "chart " << c;
    EXPECT_NEAR(normals[0].dot(normals[1]), 1.0, 1e-12);
  }
}

TEST(ChartSegmentation, OppositeFacesOfAPillowAreSeparated) {
  const Mesh pillow = test::meshFrom({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}}, {{0, 1, 2}, {1, 0, 2}});
  const Segmented s = segment(pillow);
  EXPECT_EQ(s.seg.num_charts, 2);
  EXPECT_NE(s.seg.chart[0], s.seg.chart[1]);
}

TEST(ChartSegmentation, SphereChartsAreCapsWithinTheCone) {
  ChartSegmentationOptions options;
  const Segmented s = segment(makeIcosphere(1.0, 4), options);  // 5,120 faces
  expectConnectedCharts(s);
  // Caps of angular radius θ = 40° cover a fraction (1 - cos θ) / 2 = 0.117 of the sphere each,
  // so at least 9 are needed; a segmentation ignoring the cone would find fewer.
  EXPECT_GE(s.seg.num_charts, 9);
  EXPECT_LE(s.seg.num_charts, 40);
  // Every chart's normals lie within the cone around its mean normal. Growth measures the angle
  // to the proxy (the previous iteration's mean) and merging bounds the union cone, so the final
  // mean may sit off the cone's axis by a few degrees: 45° allows 5°.
  std::vector<Eigen::Vector3d> mean(static_cast<size_t>(s.seg.num_charts), Eigen::Vector3d::Zero());
  for (Eigen::Index f = 0; f < s.seg.chart.size(); ++f) mean[s.seg.chart[f]] += faceNormal(s.welded, f);
  double worst = 0.0;
  for (Eigen::Index f = 0; f < s.seg.chart.size(); ++f) {
    const double c = faceNormal(s.welded, f).normalized().dot(mean[s.seg.chart[f]].normalized());
    worst = std::max(worst, std::acos(std::clamp(c, -1.0, 1.0)) * 180.0 / std::numbers::pi);
  }
  EXPECT_LE(worst, 45.0);
  EXPECT_GE(worst, 20.0);  // and the charts are not needlessly small
}

TEST(ChartSegmentation, SeparateComponentsNeverShareAChart) {
  const Mesh a = makeIcosphere(1.0, 2);
  Mesh b = makeIcosphere(1.0, 2);
  b.positions.col(0).array() += 3.0;
  const Mesh both = test::concatenate(a, b);
  const Segmented s = segment(both);
  expectConnectedCharts(s);
  std::set<int> first, second;
  for (Eigen::Index f = 0; f < a.faces.rows(); ++f) first.insert(s.seg.chart[f]);
  for (Eigen::Index f = a.faces.rows(); f < both.faces.rows(); ++f) second.insert(s.seg.chart[f]);
  for (int c : first) EXPECT_EQ(second.count(c), 0u) << "chart " << c;
}

TEST(ChartSegmentation, RejectsBadOptions) {
  const Mesh g = makeGrid(1.0, 1.0, 2, 2);
  const ChartAdjacency a = buildChartAdjacency(g.positions, g.faces);
  for (double cone : {0.0, -5.0, 90.0, std::nan("")}) {
    ChartSegmentationOptions o;
    o.max_cone_angle_deg = cone;
    o.small_chart_cone_deg = 89.0;
    auto r = segmentCharts(g.positions, g.faces, a, o);
    ASSERT_FALSE(r.hasValue()) << cone;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  }
  ChartSegmentationOptions o;
  o.relaxation_iterations = -1;
  EXPECT_EQ(segmentCharts(g.positions, g.faces, a, o).status().code(), StatusCode::kInvalidArgument);
  o = {};
  o.small_chart_cone_deg = 30.0;  // below max_cone_angle_deg
  EXPECT_EQ(segmentCharts(g.positions, g.faces, a, o).status().code(), StatusCode::kInvalidArgument);
}

TEST(ChartSegmentation, ProgressCanCancel) {
  const Mesh m = makeIcosphere(1.0, 3);
  const WeldedMesh w = weldByPosition(m);
  const ChartAdjacency a = buildChartAdjacency(w.positions, w.faces);
  ChartSegmentationOptions o;
  int calls = 0;
  o.progress = [&](float) { return ++calls < 2; };
  auto r = segmentCharts(w.positions, w.faces, a, o);
  ASSERT_FALSE(r.hasValue());
  EXPECT_EQ(r.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_EQ(calls, 2);
}

}  // namespace
}  // namespace flexi
