#include "core/io/polygon_triangulation.h"

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <string>

namespace flexi {

namespace {

using Vec2 = Eigen::Vector2d;

double orient(const Vec2& a, const Vec2& b, const Vec2& c) {
  return (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
}

// True when segments ab and cd cross at a point interior to both (touching does not count, so
// polygons that revisit a vertex, as "keyhole" exports do, are not rejected).
bool segmentsCross(const Vec2& a, const Vec2& b, const Vec2& c, const Vec2& d) {
  const double o1 = orient(a, b, c), o2 = orient(a, b, d), o3 = orient(c, d, a), o4 = orient(c, d, b);
  return ((o1 > 0 && o2 < 0) || (o1 < 0 && o2 > 0)) && ((o3 > 0 && o4 < 0) || (o3 < 0 && o4 > 0));
}

bool isSelfIntersecting(std::span<const Vec2> p) {
  const size_t n = p.size();
  for (size_t i = 0; i < n; ++i)
    for (size_t j = i + 2; j < n; ++j) {
      if (i == 0 && j == n - 1) continue;  // adjacent through the closing edge
      if (segmentsCross(p[i], p[i + 1], p[j], p[(j + 1) % n])) return true;
    }
  return false;
}

// All turns are left turns (or straight ahead) and the boundary winds around once.
bool isConvex(std::span<const Vec2> p) {
  const size_t n = p.size();
  double turning = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Vec2 e0 = p[i] - p[(i + n - 1) % n];
    const Vec2 e1 = p[(i + 1) % n] - p[i];
    const double c = e0.x() * e1.y() - e0.y() * e1.x();
    const double d = e0.dot(e1);
    if (c < 0 || (c == 0 && d < 0)) return false;
    if (n > 4) turning += std::atan2(c, d);
  }
  // Each turn is below pi, so four corners cannot wind twice; five or more can (a pentagram).
  return n <= 4 || turning < 3 * std::numbers::pi;
}

// Ear clipping of a counter-clockwise polygon; appends corner triples. O(n^2): every ear test
// scans the remaining corners, and only the two neighbours of a clipped ear are re-tested.
bool earClip(std::span<const Vec2> p, std::vector<std::array<int32_t, 3>>* out) {
  const int32_t n = static_cast<int32_t>(p.size());
  std::vector<int32_t> prev(n), next(n);
  for (int32_t i = 0; i < n; ++i) {
    prev[i] = (i + n - 1) % n;
    next[i] = (i + 1) % n;
  }
  auto reflex = [&](int32_t i) { return orient(p[prev[i]], p[i], p[next[i]]) <= 0; };
  auto isEar = [&](int32_t i) {
    const int32_t a = prev[i], c = next[i];
    if (reflex(i)) return false;
    for (int32_t j = next[c]; j != a; j = next[j]) {
      if (p[j] == p[a] || p[j] == p[i] || p[j] == p[c] || !reflex(j)) continue;
      if (orient(p[a], p[i], p[j]) >= 0 && orient(p[i], p[c], p[j]) >= 0 && orient(p[c], p[a], p[j]) >= 0) return false;
    }
    return true;
  };
  std::vector<char> ear(n);
  for (int32_t i = 0; i < n; ++i) ear[i] = isEar(i);
  int32_t i = 0;
  for (int32_t remaining = n; remaining > 3; --remaining) {
    const int32_t start = i;
    while (!ear[i]) {
      i = next[i];
      if (i != start) continue;
      // No cached ear: recompute once (the cache is exact for simple polygons, so this only
      // happens for degenerate input) and give up if there still is none.
      bool any = false;
      for (int32_t j = next[start];; j = next[j]) {
        any |= (ear[j] = isEar(j)) != 0;
        if (j == start) break;
      }
      if (!any) return false;
    }
    const int32_t a = prev[i], c = next[i];
    out->push_back({a, i, c});
    next[a] = c;
    prev[c] = a;
    ear[a] = isEar(a);
    ear[c] = isEar(c);
    i = c;
  }
  out->push_back({prev[i], i, next[i]});
  return true;
}

}  // namespace

Status triangulatePolygon(std::span<const Eigen::Vector3d> corners, std::vector<std::array<int32_t, 3>>* triangles) {
  const size_t n = corners.size();
  if (n < 3) return invalidArgument("polygon has " + std::to_string(n) + " corners; a face needs at least 3");
  if (n == 3) {
    triangles->push_back({0, 1, 2});
    return Status::ok();
  }
  auto what = [n] { return "polygon with " + std::to_string(n) + " corners "; };
  // Newell normal, computed relative to the first corner for precision far from the origin.
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  double extent = 0.0;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d a = corners[i] - corners[0];
    const Eigen::Vector3d b = corners[(i + 1) % n] - corners[0];
    normal += a.cross(b);
    extent = std::max(extent, a.norm());
  }
  const double length = normal.norm();
  if (!(length > 1e-12 * extent * extent))
    return invalidArgument(what() + "is degenerate: its corners are collinear or coincide");
  normal /= length;

  // Basis (u, v) of the plane with u x v = normal, so the projected polygon is counter-clockwise.
  const Eigen::Vector3d u = normal.unitOrthogonal();
  const Eigen::Vector3d v = normal.cross(u);
  std::array<Vec2, 8> small;  // no allocation for the common small polygons
  std::vector<Vec2> large(n > small.size() ? n : 0);
  const std::span<Vec2> p = n > small.size() ? std::span<Vec2>(large) : std::span<Vec2>(small.data(), n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = corners[i] - corners[0];
    p[i] = Vec2(d.dot(u), d.dot(v));
  }

  if (isConvex(p)) {
    for (int32_t k = 1; k + 1 < static_cast<int32_t>(n); ++k) triangles->push_back({0, k, k + 1});
    return Status::ok();
  }
  if (isSelfIntersecting(p)) return invalidArgument(what() + "is self-intersecting (seen along its normal)");
  std::vector<std::array<int32_t, 3>> clipped;
  clipped.reserve(n - 2);
  if (!earClip(p, &clipped)) return invalidArgument(what() + "could not be triangulated (no ear left to clip)");
  triangles->insert(triangles->end(), clipped.begin(), clipped.end());
  return Status::ok();
}

}  // namespace flexi
