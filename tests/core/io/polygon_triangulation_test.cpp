#include "core/io/polygon_triangulation.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

namespace flexi {
namespace {

using Triangle = std::array<int32_t, 3>;

std::vector<Eigen::Vector3d> points2d(std::initializer_list<std::pair<double, double>> xy) {
  std::vector<Eigen::Vector3d> p;
  for (const auto& [x, y] : xy) p.emplace_back(x, y, 0.0);
  return p;
}

double signedArea2d(const std::vector<Eigen::Vector3d>& p, const Triangle& t) {
  const Eigen::Vector3d a = p[t[0]], b = p[t[1]], c = p[t[2]];
  return 0.5 * ((b - a).cross(c - a)).z();
}

TEST(PolygonTriangulation, TriangleIsPassedThroughEvenWhenDegenerate) {
  const auto p = points2d({{0, 0}, {1, 0}, {2, 0}});
  std::vector<Triangle> t;
  ASSERT_TRUE(triangulatePolygon(p, &t));
  EXPECT_EQ(t, (std::vector<Triangle>{{0, 1, 2}}));
}

TEST(PolygonTriangulation, ConvexPolygonBecomesFanFromCornerZero) {
  const auto p = points2d({{0, 0}, {2, 0}, {3, 1}, {2, 2}, {0, 2}});
  std::vector<Triangle> t;
  ASSERT_TRUE(triangulatePolygon(p, &t));
  EXPECT_EQ(t, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}, {0, 3, 4}}));
}

TEST(PolygonTriangulation, NonConvexLShapeIsEarClippedWithinThePolygon) {
  // L shape, counter-clockwise; corner 3 is reflex, so a fan from corner 0 would leave the polygon.
  const auto p = points2d({{0, 0}, {2, 0}, {2, 1}, {1, 1}, {1, 2}, {0, 2}});
  std::vector<Triangle> t;
  ASSERT_TRUE(triangulatePolygon(p, &t));
  ASSERT_EQ(t.size(), 4u);
  double area = 0;
  for (const Triangle& tri : t) {
    EXPECT_GT(signedArea2d(p, tri), 0) << "every triangle keeps the polygon's orientation";
    area += signedArea2d(p, tri);
    const Eigen::Vector3d centroid = (p[tri[0]] + p[tri[1]] + p[tri[2]]) / 3;
    EXPECT_FALSE(centroid.x() > 1 && centroid.y() > 1) << "triangle outside the L";
  }
  EXPECT_DOUBLE_EQ(area, 3.0);
}

TEST(PolygonTriangulation, ClockwisePolygonKeepsItsOrientation) {
  // The same L listed clockwise: triangles are clockwise too (the Newell normal points down).
  const auto p = points2d({{0, 2}, {1, 2}, {1, 1}, {2, 1}, {2, 0}, {0, 0}});
  std::vector<Triangle> t;
  ASSERT_TRUE(triangulatePolygon(p, &t));
  ASSERT_EQ(t.size(), 4u);
  double area = 0;
  for (const Triangle& tri : t) area += signedArea2d(p, tri);
  EXPECT_DOUBLE_EQ(area, -3.0);
}

TEST(PolygonTriangulation, TiltedNonPlanarQuadUsesBestFitPlane) {
  // A unit square in the plane x = z, slightly warped; convex seen along its normal.
  std::vector<Eigen::Vector3d> p = {{0, 0, 0}, {1, 0, 1}, {1, 1, 1.01}, {0, 1, 0}};
  std::vector<Triangle> t;
  ASSERT_TRUE(triangulatePolygon(p, &t));
  EXPECT_EQ(t, (std::vector<Triangle>{{0, 1, 2}, {0, 2, 3}}));
}

TEST(PolygonTriangulation, CollinearCornersAreRejected) {
  const std::vector<Eigen::Vector3d> p = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
  std::vector<Triangle> t;
  const Status s = triangulatePolygon(p, &t);
  ASSERT_FALSE(s);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("polygon with 4 corners is degenerate"), std::string::npos) << s.message();
  EXPECT_TRUE(t.empty());
}

TEST(PolygonTriangulation, SelfIntersectingPolygonIsRejected) {
  // A bow tie with lobes of different size (non-zero Newell normal).
  const auto p = points2d({{0, 0}, {3, 3}, {3, 0}, {0, 1}});
  std::vector<Triangle> t;
  const Status s = triangulatePolygon(p, &t);
  ASSERT_FALSE(s);
  EXPECT_NE(s.message().find("self-intersecting"), std::string::npos) << s.message();
  EXPECT_TRUE(t.empty());
}

TEST(PolygonTriangulation, PentagramIsRejected) {
  std::vector<Eigen::Vector3d> p;
  for (int k = 0; k < 5; ++k) {
    const double a = 2 * M_PI * (2 * k) / 5;
    p.emplace_back(std::cos(a), std::sin(a), 0);
  }
  std::vector<Triangle> t;
  const Status s = triangulatePolygon(p, &t);
  ASSERT_FALSE(s);
  EXPECT_NE(s.message().find("self-intersecting"), std::string::npos) << s.message();
}

TEST(PolygonTriangulation, TooFewCornersAreRejected) {
  const auto p = points2d({{0, 0}, {1, 0}});
  std::vector<Triangle> t;
  const Status s = triangulatePolygon(p, &t);
  ASSERT_FALSE(s);
  EXPECT_NE(s.message().find("at least 3"), std::string::npos) << s.message();
}

TEST(PolygonTriangulation, LargeStarShapedPolygonIsTriangulatedCompletely) {
  // 400 corners alternating between radius 1 and 0.5: half of them reflex.
  std::vector<Eigen::Vector3d> p;
  const int n = 400;
  for (int k = 0; k < n; ++k) {
    const double a = 2 * M_PI * k / n;
    const double r = k % 2 ? 0.5 : 1.0;
    p.emplace_back(r * std::cos(a), r * std::sin(a), 0);
  }
  std::vector<Triangle> t;
  ASSERT_TRUE(triangulatePolygon(p, &t));
  ASSERT_EQ(t.size(), static_cast<size_t>(n - 2));
  double area = 0, expected = 0;
  for (const Triangle& tri : t) {
    EXPECT_GT(signedArea2d(p, tri), 0);
    area += signedArea2d(p, tri);
  }
  for (int k = 0; k < n; ++k) expected += 0.5 * p[k].cross(p[(k + 1) % n]).z();  // shoelace
  EXPECT_NEAR(area, expected, 1e-12);
}

}  // namespace
}  // namespace flexi
