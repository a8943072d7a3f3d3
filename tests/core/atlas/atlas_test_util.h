#pragma once
// Shared helpers of the atlas tests: small hand-made meshes and a texel-level check of a layout.

#include <Eigen/Core>
#include <algorithm>
#include <climits>
#include <cmath>
#include <vector>

#include "core/atlas/atlas.h"
#include "core/mesh/mesh.h"
#include "core/raster/triangle_raster.h"

namespace flexi::test {

inline Mesh meshFrom(const std::vector<Eigen::Vector3d>& pts, const std::vector<Eigen::Vector3i>& tris) {
  Mesh m;
  m.positions.resize(static_cast<Eigen::Index>(pts.size()), 3);
  for (size_t i = 0; i < pts.size(); ++i) m.positions.row(i) = pts[i].transpose();
  m.faces.resize(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) m.faces.row(i) = tris[i].transpose();
  return m;
}

/// Axis-aligned cube [0, s]^3, 12 faces counter-clockwise seen from outside.
inline Mesh makeCube(double s) {
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < 8; ++i) p.emplace_back(s * (i & 1), s * ((i >> 1) & 1), s * ((i >> 2) & 1));
  return meshFrom(p, {{0, 2, 3},
                      {0, 3, 1},
                      {4, 5, 7},
                      {4, 7, 6},
                      {0, 1, 5},
                      {0, 5, 4},
                      {2, 6, 7},
                      {2, 7, 3},
                      {0, 4, 6},
                      {0, 6, 2},
                      {1, 3, 7},
                      {1, 7, 5}});
}

/// Appends `b` to `a` (vertices and faces; attributes dropped).
inline Mesh concatenate(const Mesh& a, const Mesh& b) {
  Mesh m;
  m.positions.resize(a.positions.rows() + b.positions.rows(), 3);
  m.positions << a.positions, b.positions;
  m.faces.resize(a.faces.rows() + b.faces.rows(), 3);
  m.faces << a.faces, (b.faces.array() + static_cast<int32_t>(a.positions.rows())).matrix();
  return m;
}

/// What a rasterization of an atlas at its own size shows: texels labelled by the chart of the
/// faces covering their centres (core/raster/triangle_raster.h).
struct LayoutReport {
  int64_t covered = 0;         // texels covered by at least one face
  int64_t covered_twice = 0;   // texels covered by two or more faces (any charts)
  int64_t cross_chart = 0;     // texels covered by faces of two different charts
  int min_distance = INT_MAX;  // smallest Chebyshev distance between texels of two charts (up to the radius checked)
  int min_border = INT_MAX;    // smallest distance of a covered texel to the atlas border (texels outside it)
  double uv_min = 1.0, uv_max = 0.0;  // range of the UVs the faces use
  int64_t not_clockwise = 0;          // charted faces whose (u, v) signed area is not negative
};

inline LayoutReport checkLayout(const Atlas& atlas, int radius) {
  LayoutReport r;
  const int W = atlas.width, H = atlas.height;
  std::vector<int32_t> label(static_cast<size_t>(W) * H, -1);
  std::vector<uint8_t> count(static_cast<size_t>(W) * H, 0);
  for (Eigen::Index f = 0; f < atlas.face_uvs.rows(); ++f) {
    Eigen::Vector2d q[3];
    for (int k = 0; k < 3; ++k) {
      const auto uv = atlas.uvs.row(atlas.face_uvs(f, k));
      r.uv_min = std::min({r.uv_min, uv.x(), uv.y()});
      r.uv_max = std::max({r.uv_max, uv.x(), uv.y()});
      q[k] = Eigen::Vector2d(uv.x() * W, uv.y() * H);
    }
    const int c = atlas.chart[f];
    if (c < 0) continue;
    const double area = (q[1].x() - q[0].x()) * (q[2].y() - q[0].y()) - (q[1].y() - q[0].y()) * (q[2].x() - q[0].x());
    if (!(area < 0.0)) ++r.not_clockwise;
    rasterizeTriangle(q[0], q[1], q[2], W, H, [&](int i, int j, const Eigen::Vector3d&) {
      const size_t t = static_cast<size_t>(j) * W + i;
      if (count[t] == 1) ++r.covered_twice;
      if (count[t] >= 1 && label[t] != c) ++r.cross_chart;
      if (count[t] < 255) ++count[t];
      label[t] = c;
    });
  }
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i) {
      const int32_t c = label[static_cast<size_t>(j) * W + i];
      if (c < 0) continue;
      ++r.covered;
      r.min_border = std::min({r.min_border, i, j, W - 1 - i, H - 1 - j});
      for (int dj = -radius; dj <= radius; ++dj)
        for (int di = -radius; di <= radius; ++di) {
          const int x = i + di, y = j + dj;
          if (x < 0 || y < 0 || x >= W || y >= H) continue;
          const int32_t d = label[static_cast<size_t>(y) * W + x];
          if (d >= 0 && d != c) r.min_distance = std::min(r.min_distance, std::max(std::abs(di), std::abs(dj)));
        }
    }
  return r;
}

}  // namespace flexi::test
