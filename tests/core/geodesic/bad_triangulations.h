#pragma once
// Deliberately bad triangulations of surfaces whose geodesic distances are known in closed form,
// for testing the geodesic operators on the kind of mesh real files contain:
//   * non-uniform random sampling: edges split at random points (log-uniform parameter, down to
//     1e-3 of the edge), concentrated around a "dense" point, so edge lengths span > 1000×;
//   * slivers (angles < 1°) from those splits;
//   * non-Delaunay edges and obtuse triangles from random extrinsic flips (negative cotangent
//     weights on the input triangles);
//   * zero-area faces: T-junctions closed by a face through a vertex on the chord;
//   * non-manifold edges: duplicated faces and fins (a face hanging off an edge).
// The vertices stay on the surface (splits are projected onto it), except the T-junction
// vertices (on a chord, within the sagitta of the surface) and the fin tips (flagged: their
// geodesic distance is not the surface's). The surfaces:
//   sphere of radius R:     D(p, q) = R acos(p̂ · q̂)
//   cylinder (uncapped) radius R, axis z: D = sqrt((R Δθ)² + Δz²), Δθ the shorter way round.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <unordered_map>
#include <vector>

#include "core/mesh/mesh.h"
#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"

namespace flexi::testing {

struct BadTriangulationOptions {
  uint32_t seed = 1;
  int splits = 6000;             // random edge splits (each adds a vertex and two faces)
  double dense_fraction = 0.7;   // share of the splits drawn near the dense point
  double dense_radius = 0.35;    // extent of the dense region, mesh units
  double min_split = 1e-3;       // smallest split parameter along an edge (log-uniform up to 0.5)
  double min_split_edge = 0.01;  // edges shorter than this (mesh units) are not split again
  int flips = 2500;              // random extrinsic flips attempted
  int zero_area_faces = 6;       // T-junctions closed by a zero-area face
  int duplicated_faces = 4;      // faces listed twice (three faces on each of their edges)
  int fins = 4;                  // faces hanging off an edge (non-manifold edge, a vertex off the surface)
};

struct BadTriangulation {
  Mesh mesh;                         // welded: one vertex per position
  std::vector<uint8_t> off_surface;  // #V: 1 for fin tips (no closed-form distance)
  Eigen::Vector3d dense_point = Eigen::Vector3d::Zero();
};

namespace detail {

class SoupEditor {
 public:
  std::vector<Eigen::Vector3d> p;
  std::vector<std::array<int, 3>> f;

  void build() {
    edges_.clear();
    for (int i = 0; i < static_cast<int>(f.size()); ++i) addFace(i);
  }
  const std::vector<int>* facesOf(int a, int b) const {
    auto it = edges_.find(key(a, b));
    return it == edges_.end() ? nullptr : &it->second;
  }
  void setFace(int i, std::array<int, 3> nf) {
    removeFace(i);
    f[static_cast<size_t>(i)] = nf;
    addFace(i);
  }
  int newFace(std::array<int, 3> nf) {
    f.push_back(nf);
    addFace(static_cast<int>(f.size()) - 1);
    return static_cast<int>(f.size()) - 1;
  }
  // The two faces of a manifold edge a→b / b→a: (a, b, c) and (b, a, d), or false.
  bool manifoldPair(int a, int b, int* fab, int* c, int* fba, int* d) const {
    *fab = *fba = *c = *d = -1;
    const std::vector<int>* fs = facesOf(a, b);
    if (!fs || fs->size() != 2) return false;
    for (int i : *fs)
      for (int k = 0; k < 3; ++k) {
        const auto& t = f[static_cast<size_t>(i)];
        if (t[k] == a && t[(k + 1) % 3] == b) *fab = i, *c = t[(k + 2) % 3];
        if (t[k] == b && t[(k + 1) % 3] == a) *fba = i, *d = t[(k + 2) % 3];
      }
    return *fab >= 0 && *fba >= 0;
  }

 private:
  static uint64_t key(int a, int b) {
    return (static_cast<uint64_t>(std::min(a, b)) << 32) | static_cast<uint32_t>(std::max(a, b));
  }
  void addFace(int i) {
    for (int k = 0; k < 3; ++k) edges_[key(f[i][k], f[i][(k + 1) % 3])].push_back(i);
  }
  void removeFace(int i) {
    for (int k = 0; k < 3; ++k) {
      auto& v = edges_[key(f[i][k], f[i][(k + 1) % 3])];
      v.erase(std::find(v.begin(), v.end(), i));
    }
  }
  std::unordered_map<uint64_t, std::vector<int>> edges_;
};

template <typename Project, typename Outward>
BadTriangulation degrade(const Mesh& base, const Eigen::Vector3d& dense_point, const BadTriangulationOptions& o,
                         Project project, Outward outward) {
  SoupEditor s;
  const WeldedMesh w = weldByPosition(base);
  for (int v = 0; v < w.numVertices(); ++v) s.p.push_back(w.positions.row(v).transpose());
  for (int i = 0; i < w.numFaces(); ++i) s.f.push_back({w.faces(i, 0), w.faces(i, 1), w.faces(i, 2)});
  s.build();
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  auto randomEdge = [&](bool dense, int* a, int* b) {
    for (int tries = 0; tries < 1000; ++tries) {
      const auto& t = s.f[static_cast<size_t>(rng() % s.f.size())];
      const int k = static_cast<int>(rng() % 3);
      *a = t[k];
      *b = t[(k + 1) % 3];
      if (!dense || (0.5 * (s.p[*a] + s.p[*b]) - dense_point).norm() < o.dense_radius) return true;
    }
    return false;
  };
  auto normal = [&](int a, int b, int c) { return (s.p[b] - s.p[a]).cross(s.p[c] - s.p[a]); };
  // A triangle that faces outward (no fold), whatever its shape.
  auto faceOk = [&](int a, int b, int c) {
    const Eigen::Vector3d n = normal(a, b, c);
    const Eigen::Vector3d centroid = (s.p[a] + s.p[b] + s.p[c]) / 3.0;
    return n.norm() > 0.0 && n.dot(outward(centroid)) > 0.5 * n.norm();
  };
  // Random splits: a → m → b with m projected onto the surface.
  for (int i = 0; i < o.splits; ++i) {
    int a, b, fab, c, fba, d;
    if (!randomEdge(uni(rng) < o.dense_fraction, &a, &b)) continue;
    if ((s.p[a] - s.p[b]).norm() < o.min_split_edge || !s.manifoldPair(a, b, &fab, &c, &fba, &d)) continue;
    double t = std::exp(std::log(o.min_split) + (std::log(0.5) - std::log(o.min_split)) * uni(rng));
    if (uni(rng) < 0.5) t = 1.0 - t;
    const Eigen::Vector3d m = project((1.0 - t) * s.p[a] + t * s.p[b]);
    s.p.push_back(m);
    const int vm = static_cast<int>(s.p.size()) - 1;
    if (!faceOk(a, vm, c) || !faceOk(vm, b, c) || !faceOk(b, vm, d) || !faceOk(vm, a, d)) {
      s.p.pop_back();
      continue;
    }
    s.setFace(fab, {a, vm, c});
    s.newFace({vm, b, c});
    s.setFace(fba, {b, vm, d});
    s.newFace({vm, a, d});
  }
  // Random flips (the new diagonal must not exist yet and both new faces must face outward).
  for (int i = 0; i < o.flips; ++i) {
    int a, b, fab, c, fba, d;
    if (!randomEdge(false, &a, &b) || !s.manifoldPair(a, b, &fab, &c, &fba, &d)) continue;
    if (c == d || s.facesOf(c, d)) continue;
    if (!faceOk(c, a, d) || !faceOk(d, b, c)) continue;
    s.setFace(fab, {c, a, d});
    s.setFace(fba, {d, b, c});
  }
  // Zero-area faces: m on the chord ab splits (a, b, c) only; (a, b, m) closes the T-junction.
  for (int i = 0; i < o.zero_area_faces; ++i) {
    int a, b, fab, c, fba, d;
    if (!randomEdge(false, &a, &b) || !s.manifoldPair(a, b, &fab, &c, &fba, &d)) continue;
    s.p.push_back(0.5 * (s.p[a] + s.p[b]));
    const int vm = static_cast<int>(s.p.size()) - 1;
    s.setFace(fab, {a, vm, c});
    s.newFace({vm, b, c});
    s.newFace({a, b, vm});
  }
  std::vector<uint8_t> off(s.p.size(), 0);
  for (int i = 0; i < o.duplicated_faces; ++i) s.newFace(s.f[rng() % s.f.size()]);
  for (int i = 0; i < o.fins; ++i) {
    int a, b;
    if (!randomEdge(false, &a, &b)) continue;
    const Eigen::Vector3d mid = 0.5 * (s.p[a] + s.p[b]);
    s.p.push_back(mid + 0.5 * (s.p[b] - s.p[a]).norm() * outward(mid));
    off.push_back(1);
    s.newFace({a, b, static_cast<int>(s.p.size()) - 1});
  }
  BadTriangulation out;
  out.dense_point = dense_point;
  out.off_surface = off;
  out.mesh.positions.resize(static_cast<Eigen::Index>(s.p.size()), 3);
  for (size_t v = 0; v < s.p.size(); ++v) out.mesh.positions.row(static_cast<Eigen::Index>(v)) = s.p[v].transpose();
  out.mesh.faces.resize(static_cast<Eigen::Index>(s.f.size()), 3);
  for (size_t i = 0; i < s.f.size(); ++i)
    for (int k = 0; k < 3; ++k) out.mesh.faces(static_cast<Eigen::Index>(i), k) = s.f[i][k];
  return out;
}

}  // namespace detail

/// A badly triangulated sphere of radius `radius` (icosphere(4) refined and degraded).
inline BadTriangulation badlyTriangulatedSphere(double radius = 1.0, const BadTriangulationOptions& o = {}) {
  const Eigen::Vector3d dense = Eigen::Vector3d(1.0, 0.3, 0.2).normalized() * radius;
  return detail::degrade(
      makeIcosphere(radius, 4), dense, o,
      [&](const Eigen::Vector3d& x) { return Eigen::Vector3d(radius * x.normalized()); },
      [](const Eigen::Vector3d& x) { return Eigen::Vector3d(x.normalized()); });
}

/// A badly triangulated open cylinder (radius `radius`, z in [0, height]) from a 64 × 32 grid.
inline BadTriangulation badlyTriangulatedCylinder(double radius = 1.0, double height = 2.0,
                                                  const BadTriangulationOptions& o = {}) {
  const Eigen::Vector3d dense(radius, 0.0, 0.5 * height);
  auto radial = [](const Eigen::Vector3d& x) {
    return Eigen::Vector3d(Eigen::Vector3d(x.x(), x.y(), 0.0).normalized());
  };
  return detail::degrade(
      makeCylinder(radius, height, 64, 32, /*capped=*/false), dense, o,
      [&](const Eigen::Vector3d& x) {
        const Eigen::Vector3d r = radial(x) * radius;
        return Eigen::Vector3d(r.x(), r.y(), x.z());
      },
      radial);
}

inline double sphereDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius) {
  return radius * std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0));
}

inline double cylinderDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double radius) {
  double dth = std::abs(std::atan2(b.y(), b.x()) - std::atan2(a.y(), a.x()));
  if (dth > std::numbers::pi) dth = 2 * std::numbers::pi - dth;
  return std::hypot(radius * dth, b.z() - a.z());
}

}  // namespace flexi::testing
