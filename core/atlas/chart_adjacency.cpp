#include "core/atlas/chart_adjacency.h"

#include <Eigen/Geometry>
#include <algorithm>

namespace flexi {

bool isDegenerateFace(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, bc = c - b, ca = a - c;
  const double longest = std::max({ab.squaredNorm(), bc.squaredNorm(), ca.squaredNorm()});
  const double twice_area = ab.cross(-ca).norm();
  // `!(x > y)` also catches NaN from overflowing coordinates.
  return !(twice_area > kDegenerateFaceRelativeArea * longest) || longest == 0.0;
}

ChartAdjacency buildChartAdjacency(const Positions& positions, const Triangles& faces) {
  const Eigen::Index nf = faces.rows();
  const Eigen::Index nv = positions.rows();
  ChartAdjacency out;
  out.neighbor = Triangles::Constant(nf, 3, -1);
  out.degenerate.assign(static_cast<size_t>(nf), 0);
  for (Eigen::Index f = 0; f < nf; ++f) {
    const Eigen::Vector3d a = positions.row(faces(f, 0)).transpose();
    const Eigen::Vector3d b = positions.row(faces(f, 1)).transpose();
    const Eigen::Vector3d c = positions.row(faces(f, 2)).transpose();
    out.degenerate[f] = isDegenerateFace(a, b, c) ? 1 : 0;
  }

  // Half-edges of non-degenerate faces bucketed by their lower vertex (counting sort), so the
  // half-edges of one undirected edge end up in one small bucket.
  std::vector<int32_t> offsets(static_cast<size_t>(nv) + 1, 0);
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (out.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k) ++offsets[std::min(faces(f, k), faces(f, (k + 1) % 3)) + 1];
  }
  for (Eigen::Index v = 0; v < nv; ++v) offsets[v + 1] += offsets[v];
  std::vector<int32_t> half_edges(static_cast<size_t>(offsets[nv]));  // 3f + k
  std::vector<int32_t> fill(offsets.begin(), offsets.end() - 1);
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (out.degenerate[f]) continue;
    for (int k = 0; k < 3; ++k)
      half_edges[fill[std::min(faces(f, k), faces(f, (k + 1) % 3))]++] = static_cast<int32_t>(3 * f + k);
  }
  auto upper = [&](int32_t h) {
    const int32_t f = h / 3, k = h % 3;
    return std::max(faces(f, k), faces(f, (k + 1) % 3));
  };
  for (Eigen::Index v = 0; v < nv; ++v) {
    auto begin = half_edges.begin() + offsets[v], end = half_edges.begin() + offsets[v + 1];
    std::sort(begin, end, [&](int32_t x, int32_t y) { return upper(x) < upper(y) || (upper(x) == upper(y) && x < y); });
    for (auto it = begin; it != end;) {
      auto run = it;
      while (run != end && upper(*run) == upper(*it)) ++run;
      if (run - it == 2) {
        const int32_t h0 = it[0], h1 = it[1];
        const int32_t f0 = h0 / 3, k0 = h0 % 3, f1 = h1 / 3, k1 = h1 % 3;
        // Opposite directions: the start vertex of one is the start of the other's reverse.
        if (faces(f0, k0) == faces(f1, (k1 + 1) % 3) && f0 != f1) {
          out.neighbor(f0, k0) = f1;
          out.neighbor(f1, k1) = f0;
        }
      }
      it = run;
    }
  }
  return out;
}

}  // namespace flexi
