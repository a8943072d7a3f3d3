#include "core/mesh/primitives.h"

#include <cmath>
#include <map>
#include <numbers>
#include <utility>
#include <vector>

namespace flexi {

namespace {
Positions toPositions(const std::vector<Eigen::Vector3d>& pts) {
  Positions p(static_cast<Eigen::Index>(pts.size()), 3);
  for (size_t i = 0; i < pts.size(); ++i) p.row(i) = pts[i].transpose();
  return p;
}
Triangles toTriangles(const std::vector<Eigen::Vector3i>& tris) {
  Triangles t(static_cast<Eigen::Index>(tris.size()), 3);
  for (size_t i = 0; i < tris.size(); ++i) t.row(i) = tris[i].transpose();
  return t;
}
}  // namespace

Mesh makeIcosphere(double radius, int subdivisions) {
  const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
  std::vector<Eigen::Vector3d> v = {{-1, phi, 0}, {1, phi, 0}, {-1, -phi, 0}, {1, -phi, 0},
                                    {0, -1, phi}, {0, 1, phi}, {0, -1, -phi}, {0, 1, -phi},
                                    {phi, 0, -1}, {phi, 0, 1}, {-phi, 0, -1}, {-phi, 0, 1}};
  for (auto& p : v) p.normalize();
  std::vector<Eigen::Vector3i> f = {{0, 11, 5},  {0, 5, 1},  {0, 1, 7},  {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                                    {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                                    {3, 8, 9},   {4, 9, 5},  {2, 4, 11}, {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (int s = 0; s < subdivisions; ++s) {
    std::map<std::pair<int, int>, int> mid;
    auto midpoint = [&](int a, int b) {
      auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      v.push_back((v[a] + v[b]).normalized());
      const int id = static_cast<int>(v.size()) - 1;
      mid.emplace(key, id);
      return id;
    };
    std::vector<Eigen::Vector3i> next;
    next.reserve(f.size() * 4);
    for (const auto& t : f) {
      const int a = midpoint(t[0], t[1]), b = midpoint(t[1], t[2]), c = midpoint(t[2], t[0]);
      next.emplace_back(t[0], a, c);
      next.emplace_back(t[1], b, a);
      next.emplace_back(t[2], c, b);
      next.emplace_back(a, b, c);
    }
    f = std::move(next);
  }
  for (auto& p : v) p *= radius;
  Mesh m;
  m.positions = toPositions(v);
  m.faces = toTriangles(f);
  return m;
}

Mesh makeUVSphere(double radius, int rings, int segments) {
  // (segments + 1) columns so the u seam carries its own UVs; poles are single vertices.
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector2d> uv;
  std::vector<Eigen::Vector3i> tris, tuv;
  pts.emplace_back(0, 0, radius);  // north pole, vertex 0
  for (int r = 1; r < rings; ++r) {
    const double theta = std::numbers::pi * r / rings;
    for (int s = 0; s < segments; ++s) {
      const double ph = 2.0 * std::numbers::pi * s / segments;
      pts.emplace_back(radius * std::sin(theta) * std::cos(ph), radius * std::sin(theta) * std::sin(ph),
                       radius * std::cos(theta));
    }
  }
  pts.emplace_back(0, 0, -radius);  // south pole
  const int south = static_cast<int>(pts.size()) - 1;
  for (int r = 0; r <= rings; ++r)
    for (int s = 0; s <= segments; ++s) uv.emplace_back(double(s) / segments, double(r) / rings);
  auto vid = [&](int r, int s) {  // r in [1, rings-1]
    return 1 + (r - 1) * segments + (s % segments);
  };
  auto uid = [&](int r, int s) { return r * (segments + 1) + s; };
  for (int r = 0; r < rings; ++r)
    for (int s = 0; s < segments; ++s) {
      if (r == 0) {
        tris.emplace_back(0, vid(1, s), vid(1, s + 1));
        tuv.emplace_back(uid(0, s), uid(1, s), uid(1, s + 1));
      } else if (r == rings - 1) {
        tris.emplace_back(vid(r, s), south, vid(r, s + 1));
        tuv.emplace_back(uid(r, s), uid(r + 1, s), uid(r, s + 1));
      } else {
        tris.emplace_back(vid(r, s), vid(r + 1, s), vid(r + 1, s + 1));
        tuv.emplace_back(uid(r, s), uid(r + 1, s), uid(r + 1, s + 1));
        tris.emplace_back(vid(r, s), vid(r + 1, s + 1), vid(r, s + 1));
        tuv.emplace_back(uid(r, s), uid(r + 1, s + 1), uid(r, s + 1));
      }
    }
  Mesh m;
  m.positions = toPositions(pts);
  m.faces = toTriangles(tris);
  m.uvs.resize(static_cast<Eigen::Index>(uv.size()), 2);
  for (size_t i = 0; i < uv.size(); ++i) m.uvs.row(i) = uv[i].transpose();
  m.face_uvs = toTriangles(tuv);
  return m;
}

Mesh makeCylinder(double radius, double height, int segments, int stacks, bool capped) {
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector3i> tris;
  // Side: (segments + 1) columns; column `segments` duplicates column 0 (the UV seam).
  for (int j = 0; j <= stacks; ++j)
    for (int i = 0; i <= segments; ++i) {
      const double a = 2.0 * std::numbers::pi * (i % segments) / segments;
      pts.emplace_back(radius * std::cos(a), radius * std::sin(a), height * j / stacks);
    }
  auto id = [&](int i, int j) { return j * (segments + 1) + i; };
  for (int j = 0; j < stacks; ++j)
    for (int i = 0; i < segments; ++i) {
      tris.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      tris.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  Mesh m;
  const int side_vertices = static_cast<int>(pts.size());
  m.uvs.resize(side_vertices + (capped ? 2 : 0), 2);
  for (int j = 0; j <= stacks; ++j)
    for (int i = 0; i <= segments; ++i) m.uvs.row(id(i, j)) << double(i) / segments, 1.0 - double(j) / stacks;
  if (capped) {
    const int bottom = static_cast<int>(pts.size());
    pts.emplace_back(0, 0, 0);
    const int top = static_cast<int>(pts.size());
    pts.emplace_back(0, 0, height);
    m.uvs.row(bottom) << 0.5, 1.0;
    m.uvs.row(top) << 0.5, 0.0;
    for (int i = 0; i < segments; ++i) {
      tris.emplace_back(bottom, id(i + 1, 0), id(i, 0));
      tris.emplace_back(top, id(i, stacks), id(i + 1, stacks));
    }
  }
  m.positions = toPositions(pts);
  m.faces = toTriangles(tris);
  m.face_uvs = m.faces;  // one UV per vertex of this construction
  return m;
}

Mesh makeGrid(double width, double height, int nx, int ny) {
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector3i> tris;
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) pts.emplace_back(width * i / nx, height * j / ny, 0.0);
  auto id = [&](int i, int j) { return j * (nx + 1) + i; };
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      tris.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
      tris.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
    }
  Mesh m;
  m.positions = toPositions(pts);
  m.faces = toTriangles(tris);
  m.uvs.resize(m.positions.rows(), 2);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) m.uvs.row(id(i, j)) << double(i) / nx, 1.0 - double(j) / ny;
  m.face_uvs = m.faces;
  return m;
}

}  // namespace flexi
