#include "core/raster/triangle_raster.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace flexi::render {
namespace {

struct Coverage {
  int width, height;
  std::vector<int> count;
  Coverage(int w, int h) : width(w), height(h), count(static_cast<size_t>(w) * h, 0) {}
  void add(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c) {
    ASSERT_TRUE(rasterizeTriangle(a, b, c, width, height, [&](int i, int j, const Eigen::Vector3d& bary) {
      ASSERT_GE(i, 0);
      ASSERT_LT(i, width);
      ASSERT_GE(j, 0);
      ASSERT_LT(j, height);
      ASSERT_NEAR(bary.sum(), 1.0, 1e-12);
      ASSERT_GE(bary.minCoeff(), -1e-12);
      ++count[static_cast<size_t>(j) * width + i];
    }));
  }
};

TEST(Raster, ClosedJitteredGridCoversEveryPixelExactlyOnce) {
  // A grid of triangles with jittered interior vertices and mixed windings: the union is the
  // whole target, so with an exact top-left rule every pixel is produced exactly once, including
  // centres that lie exactly on shared edges and vertices (vertices on the half-pixel lattice).
  const int W = 97, H = 61, nx = 13, ny = 9;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> jitter(-2.0, 2.0);
  std::vector<Eigen::Vector2d> p((nx + 1) * (ny + 1));
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) {
      Eigen::Vector2d v(double(W) * i / nx, double(H) * j / ny);
      if (i > 0 && i < nx && j > 0 && j < ny) {
        v += Eigen::Vector2d(jitter(rng), jitter(rng));
        if ((i + j) % 3 == 0) v = (v * 2.0).array().round() / 2.0 + 0.5;  // exactly on pixel centres
      }
      p[j * (nx + 1) + i] = v;
    }
  Coverage cov(W, H);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const auto& a = p[j * (nx + 1) + i];
      const auto& b = p[j * (nx + 1) + i + 1];
      const auto& c = p[(j + 1) * (nx + 1) + i + 1];
      const auto& d = p[(j + 1) * (nx + 1) + i];
      if ((i + j) % 2) {
        cov.add(a, b, c);
        cov.add(a, d, c);  // opposite winding
      } else {
        cov.add(a, b, d);
        cov.add(b, c, d);
      }
    }
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i) ASSERT_EQ(cov.count[j * W + i], 1) << "pixel " << i << "," << j;
}

TEST(Raster, AxisAlignedSquareProducesExactlyItsPixels) {
  // The square [2, 7] x [3, 5] contains the centres of pixels i = 2..6, j = 3..4.
  Coverage cov(10, 10);
  const Eigen::Vector2d a(2, 3), b(7, 3), c(7, 5), d(2, 5);
  cov.add(a, b, c);
  cov.add(a, c, d);
  for (int j = 0; j < 10; ++j)
    for (int i = 0; i < 10; ++i) EXPECT_EQ(cov.count[j * 10 + i], (i >= 2 && i <= 6 && j >= 3 && j <= 4) ? 1 : 0);
}

TEST(Raster, BarycentricsInterpolateLinearFunctionsExactly) {
  // Vertices on the 1/256 grid, so snapping changes nothing.
  const Eigen::Vector2d a(3.25, 1.5), b(40.75, 12.0), c(10.5, 33.125);
  auto f = [](const Eigen::Vector2d& p) { return 3.0 * p.x() - 2.0 * p.y() + 5.0; };
  int n = 0;
  rasterizeTriangle(a, b, c, 64, 64, [&](int i, int j, const Eigen::Vector3d& w) {
    const Eigen::Vector2d centre(i + 0.5, j + 0.5);
    EXPECT_NEAR(w[0] * f(a) + w[1] * f(b) + w[2] * f(c), f(centre), 1e-9);
    EXPECT_LT((w[0] * a + w[1] * b + w[2] * c - centre).norm(), 1e-9);
    ++n;
  });
  // Pixel count is the area up to a perimeter's worth of boundary pixels.
  const double area = 0.5 * std::abs((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
  const double perimeter = (b - a).norm() + (c - b).norm() + (a - c).norm();
  EXPECT_NEAR(n, area, perimeter);
}

TEST(Raster, ClipsToTheTargetAndIgnoresDegenerateTriangles) {
  Coverage cov(8, 8);
  cov.add({-20, -20}, {60, -20}, {-20, 60});  // covers the whole target and beyond
  for (int v : cov.count) EXPECT_EQ(v, 1);
  int n = 0;
  rasterizeTriangle({1, 1}, {5, 5}, {3, 3}, 8, 8, [&](int, int, const Eigen::Vector3d&) { ++n; });
  rasterizeTriangle({1, 1}, {1, 1}, {6, 2}, 8, 8, [&](int, int, const Eigen::Vector3d&) { ++n; });
  EXPECT_EQ(n, 0);
  EXPECT_FALSE(rasterizeTriangle({1e9, 0}, {0, 1}, {1, 1}, 8, 8, [&](int, int, const Eigen::Vector3d&) { ++n; }));
  EXPECT_FALSE(
      rasterizeTriangle({std::nan(""), 0}, {0, 1}, {1, 1}, 8, 8, [&](int, int, const Eigen::Vector3d&) { ++n; }));
  EXPECT_EQ(n, 0);
}

}  // namespace
}  // namespace flexi::render
