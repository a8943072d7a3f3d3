#include "core/atlas/chart_embedding.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace flexi {

namespace {

struct Segment {
  int32_t a, b;  // vertex indices
};

double orient(const Eigen::Vector2d& p, const Eigen::Vector2d& q, const Eigen::Vector2d& r) {
  return (q.x() - p.x()) * (r.y() - p.y()) - (q.y() - p.y()) * (r.x() - p.x());
}

bool straddles(double d1, double d2) { return (d1 <= 0.0 && d2 >= 0.0) || (d1 >= 0.0 && d2 <= 0.0); }

// Closed segments p1p2 and q1q2 share a point.
bool segmentsTouch(const Eigen::Vector2d& p1, const Eigen::Vector2d& p2, const Eigen::Vector2d& q1,
                   const Eigen::Vector2d& q2) {
  const double d1 = orient(q1, q2, p1), d2 = orient(q1, q2, p2);
  const double d3 = orient(p1, p2, q1), d4 = orient(p1, p2, q2);
  if (d1 == 0.0 && d2 == 0.0 && d3 == 0.0 && d4 == 0.0) {
    // Collinear: overlap of the projections on the axis along which they extend most.
    const int axis =
        std::abs(p2.x() - p1.x()) + std::abs(q2.x() - q1.x()) >= std::abs(p2.y() - p1.y()) + std::abs(q2.y() - q1.y())
            ? 0
            : 1;
    const double plo = std::min(p1[axis], p2[axis]), phi = std::max(p1[axis], p2[axis]);
    const double qlo = std::min(q1[axis], q2[axis]), qhi = std::max(q1[axis], q2[axis]);
    return plo <= qhi && qlo <= phi;
  }
  return straddles(d1, d2) && straddles(d3, d4);
}

}  // namespace

ChartEmbeddingCheck checkChartEmbedding(const TexCoords& uv, const Triangles& faces) {
  ChartEmbeddingCheck out;
  auto point = [&](int32_t v) { return Eigen::Vector2d(uv(v, 0), uv(v, 1)); };
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const double area = orient(point(faces(f, 0)), point(faces(f, 1)), point(faces(f, 2)));
    if (!(area > 0.0)) ++out.flipped_faces;
  }

  // Boundary edges: directed edges whose reverse no face uses.
  struct Directed {
    int32_t lo, hi, a, b;
  };
  std::vector<Directed> edges;
  edges.reserve(static_cast<size_t>(3 * faces.rows()));
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = faces(f, k), b = faces(f, (k + 1) % 3);
      edges.push_back({std::min(a, b), std::max(a, b), a, b});
    }
  std::sort(edges.begin(), edges.end(),
            [](const Directed& x, const Directed& y) { return x.lo < y.lo || (x.lo == y.lo && x.hi < y.hi); });
  std::vector<Segment> boundary;
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].lo == edges[i].lo && edges[j].hi == edges[i].hi) ++j;
    if (j - i == 1) boundary.push_back({edges[i].a, edges[i].b});
    i = j;
  }
  // Loops: follow each boundary edge to the one leaving its end vertex.
  {
    std::vector<int32_t> leaving(static_cast<size_t>(uv.rows()), -1);
    for (size_t i = 0; i < boundary.size(); ++i) {
      int32_t& l = leaving[boundary[i].a];
      if (l >= 0) {
        out.boundary_crossing = true;  // two loops touch at this vertex
        return out;
      }
      l = static_cast<int32_t>(i);
    }
    std::vector<uint8_t> visited(boundary.size(), 0);
    for (size_t start = 0; start < boundary.size(); ++start) {
      if (visited[start]) continue;
      double twice_area = 0.0;
      const Eigen::Vector2d origin = point(boundary[start].a);  // keeps the sum well conditioned
      for (int32_t e = static_cast<int32_t>(start); e >= 0 && !visited[e]; e = leaving[boundary[e].b]) {
        visited[e] = 1;
        const Eigen::Vector2d p = point(boundary[e].a) - origin, q = point(boundary[e].b) - origin;
        twice_area += p.x() * q.y() - p.y() * q.x();
      }
      if (twice_area > 0.0) ++out.outer_loops;
    }
  }
  if (boundary.size() < 2) return out;

  // Broad phase: a uniform grid with cells about twice the mean boundary edge long, capped so the
  // grid has O(B) cells.
  Eigen::Vector2d lo = point(boundary[0].a), hi = lo;
  double total = 0.0;
  for (const Segment& s : boundary) {
    lo = lo.cwiseMin(point(s.a));
    hi = hi.cwiseMax(point(s.a));
    total += (point(s.b) - point(s.a)).norm();
  }
  const double extent = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const double nb = static_cast<double>(boundary.size());
  double cell = std::max(2.0 * total / nb, extent / (4.0 * std::sqrt(nb)));
  if (!(cell > 0.0) || !std::isfinite(cell)) {
    out.boundary_crossing = true;  // every boundary vertex at one point
    return out;
  }
  const int64_t nx = static_cast<int64_t>((hi.x() - lo.x()) / cell) + 1;
  auto cellOf = [&](double x, double y, int64_t& cx, int64_t& cy) {
    cx = std::clamp<int64_t>(static_cast<int64_t>((x - lo.x()) / cell), 0, nx - 1);
    cy = std::max<int64_t>(0, static_cast<int64_t>((y - lo.y()) / cell));
  };
  std::vector<std::pair<int64_t, int32_t>> entries;  // (cell, segment)
  entries.reserve(boundary.size() * 2);
  for (size_t i = 0; i < boundary.size(); ++i) {
    const Eigen::Vector2d p = point(boundary[i].a), q = point(boundary[i].b);
    int64_t x0, y0, x1, y1;
    cellOf(std::min(p.x(), q.x()), std::min(p.y(), q.y()), x0, y0);
    cellOf(std::max(p.x(), q.x()), std::max(p.y(), q.y()), x1, y1);
    for (int64_t cy = y0; cy <= y1; ++cy)
      for (int64_t cx = x0; cx <= x1; ++cx) entries.emplace_back(cy * nx + cx, static_cast<int32_t>(i));
  }
  std::sort(entries.begin(), entries.end());
  for (size_t i = 0; i < entries.size() && !out.boundary_crossing;) {
    size_t j = i;
    while (j < entries.size() && entries[j].first == entries[i].first) ++j;
    for (size_t x = i; x < j && !out.boundary_crossing; ++x)
      for (size_t y = x + 1; y < j; ++y) {
        const Segment& s = boundary[entries[x].second];
        const Segment& t = boundary[entries[y].second];
        // Consecutive boundary edges share a vertex; every boundary vertex of a chart whose
        // vertices are split at non-manifold points has exactly two boundary edges.
        if (s.a == t.a || s.a == t.b || s.b == t.a || s.b == t.b) continue;
        if (segmentsTouch(point(s.a), point(s.b), point(t.a), point(t.b))) {
          out.boundary_crossing = true;
          break;
        }
      }
    i = j;
  }
  return out;
}

}  // namespace flexi
