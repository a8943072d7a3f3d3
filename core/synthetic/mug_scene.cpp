#include "core/synthetic/mug_scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "core/image/mip_pyramid.h"
#include "core/mesh/smooth_normals.h"
#include "core/synthetic/photo_render.h"

namespace flexi {

namespace {

constexpr double kPi = std::numbers::pi;
constexpr int kRimRings = 2;   // rings across the rim, outer edge included (kRimRings + 1 in all)
constexpr double kGap = 0.01;  // between UV islands and at the atlas border, normalized

struct Counts {
  int S, NZ, NI, NB, L, C;
};
Counts counts(const MugSceneOptions& o) {
  return {std::max(8, o.segments),     std::max(2, o.stacks),          std::max(1, o.inner_stacks),
          std::max(1, o.bottom_rings), std::max(4, o.handle_segments), std::max(4, o.handle_sides)};
}

double outerRadius(const MugShape& m, double t) {
  return m.radius_bottom + (m.radius_top - m.radius_bottom) * t + m.bulge * std::sin(kPi * t);
}

// a + (b - a) k / n with the ends exact, so that rings parts share are bit-identical.
double lerpExact(double a, double b, int k, int n) {
  if (k == 0) return a;
  if (k == n) return b;
  return a + (b - a) * k / n;
}

// The point at column i of a ring (angle 2π (i mod S) / S), the same bits for every part.
Eigen::Vector3d ringPoint(int i, int S, double r, double z) {
  const double a = 2.0 * kPi * (i % S) / S;
  return {r * std::cos(a), r * std::sin(a), z};
}

struct Builder {
  std::vector<Eigen::Vector3d> pts;
  std::vector<Eigen::Vector2d> uvs;
  std::vector<Eigen::Vector3i> tris;
  int32_t add(const Eigen::Vector3d& p, double u, double v) {
    pts.push_back(p);
    uvs.emplace_back(u, v);
    return static_cast<int32_t>(pts.size() - 1);
  }
  // A grid of (cols + 1) x (rows + 1) vertices from `first`, column-major within a row; each cell
  // split in two, (i, j) (i+1, j) (i+1, j+1) and (i, j) (i+1, j+1) (i, j+1), or mirrored.
  void grid(int32_t first, int cols, int rows, bool flip) {
    auto id = [&](int i, int j) { return first + j * (cols + 1) + i; };
    for (int j = 0; j < rows; ++j)
      for (int i = 0; i < cols; ++i) {
        if (!flip) {
          tris.emplace_back(id(i, j), id(i + 1, j), id(i + 1, j + 1));
          tris.emplace_back(id(i, j), id(i + 1, j + 1), id(i, j + 1));
        } else {
          tris.emplace_back(id(i, j), id(i + 1, j + 1), id(i + 1, j));
          tris.emplace_back(id(i, j), id(i, j + 1), id(i + 1, j + 1));
        }
      }
  }
  // A disc at height z: centre, then rings k = 1..NB of S vertices; `up`: facing +z.
  void disc(int S, int NB, double radius, double z, const UvRect& box, bool up) {
    const double cu = 0.5 * (box.u0 + box.u1), cv = 0.5 * (box.v0 + box.v1);
    const double hu = 0.5 * (box.u1 - box.u0), hv = 0.5 * (box.v1 - box.v0);
    const int32_t centre = add({0.0, 0.0, z}, cu, cv);
    for (int k = 1; k <= NB; ++k)
      for (int i = 0; i < S; ++i) {
        const double f = static_cast<double>(k) / NB, a = 2.0 * kPi * i / S;
        // Seen from outside the disc is not mirrored: v runs against y when it faces up.
        add(ringPoint(i, S, lerpExact(0.0, radius, k, NB), z), cu + hu * f * std::cos(a),
            cv + (up ? -1.0 : 1.0) * hv * f * std::sin(a));
      }
    auto id = [&](int k, int i) { return centre + 1 + (k - 1) * S + (i % S); };
    auto tri = [&](int32_t a, int32_t b, int32_t c) {
      if (up)
        tris.emplace_back(a, b, c);
      else
        tris.emplace_back(a, c, b);
    };
    for (int i = 0; i < S; ++i) tri(centre, id(1, i), id(1, i + 1));
    for (int k = 1; k < NB; ++k)
      for (int i = 0; i < S; ++i) {
        tri(id(k, i), id(k + 1, i), id(k + 1, i + 1));
        tri(id(k, i), id(k + 1, i + 1), id(k, i + 1));
      }
  }
};

// Where the handle's arc (radial distance cr + a cos φ, height zc + b sin φ) enters the wall, inset
// into it: bisection between φ = 0 (outside) and φ = ±π (inside the body).
double handleEnd(const MugShape& m, double cr, double zc, double sign) {
  const double inset = 0.3 * m.wall;
  auto f = [&](double phi) {
    const double z = std::clamp(zc + m.handle_span * std::sin(phi), 0.0, m.height);
    return cr + m.handle_reach * std::cos(phi) - (outerRadius(m, z / m.height) - inset);
  };
  double lo = 0.0, hi = sign * kPi;  // f(lo) > 0 > f(hi)
  for (int it = 0; it < 60; ++it) {
    const double mid = 0.5 * (lo + hi);
    (f(mid) > 0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

Mesh buildMug(const MugShape& m, const Counts& n, const MugUvLayout& L, double handle_angle) {
  Builder b;
  const int S = n.S;
  const double h = m.height;
  // Outer wall: row j at height h j / NZ, u around, v down from the rim.
  const UvRect& P = L.print;
  for (int j = 0; j <= n.NZ; ++j)
    for (int i = 0; i <= S; ++i) {
      const double t = static_cast<double>(j) / n.NZ;
      b.add(ringPoint(i, S, outerRadius(m, t), h * t), P.u0 + (P.u1 - P.u0) * i / S, P.v1 - (P.v1 - P.v0) * t);
    }
  b.grid(0, S, n.NZ, false);
  // Rim: from the outer wall's top ring in to the inner wall's, facing up.
  const int32_t rim = static_cast<int32_t>(b.pts.size());
  const double r_top = outerRadius(m, 1.0);
  for (int j = 0; j <= kRimRings; ++j)
    for (int i = 0; i <= S; ++i)
      b.add(ringPoint(i, S, lerpExact(r_top, r_top - m.wall, j, kRimRings), h),
            L.rim.u1 - (L.rim.u1 - L.rim.u0) * i / S, L.rim.v0 + (L.rim.v1 - L.rim.v0) * j / kRimRings);
  b.grid(rim, S, kRimRings, false);
  // Inner wall: from the rim down to the inner bottom, facing the axis.
  const int32_t inner = static_cast<int32_t>(b.pts.size());
  for (int j = 0; j <= n.NI; ++j)
    for (int i = 0; i <= S; ++i) {
      const double z = lerpExact(h, m.bottom, j, n.NI);
      b.add(ringPoint(i, S, outerRadius(m, z / h) - m.wall, z), L.inner.u1 - (L.inner.u1 - L.inner.u0) * i / S,
            L.inner.v0 + (L.inner.v1 - L.inner.v0) * j / n.NI);
    }
  b.grid(inner, S, n.NI, false);
  b.disc(S, n.NB, outerRadius(m, m.bottom / h) - m.wall, m.bottom, L.inner_bottom, /*up=*/true);
  b.disc(S, n.NB, outerRadius(m, 0.0), 0.0, L.outer_bottom, /*up=*/false);
  // Handle: an elliptic tube in the plane of the axis and direction `handle_angle`, its ends in the wall.
  const int32_t handle = static_cast<int32_t>(b.pts.size());
  const Eigen::Vector3d er(std::cos(handle_angle), std::sin(handle_angle), 0.0), et(-er.y(), er.x(), 0.0),
      ez = Eigen::Vector3d::UnitZ();
  const double zc = m.handle_height * h, cr = outerRadius(m, m.handle_height) + m.handle_offset;
  const double phi0 = handleEnd(m, cr, zc, -1.0), phi1 = handleEnd(m, cr, zc, 1.0);
  for (int k = 0; k <= n.L; ++k) {
    const double phi = phi0 + (phi1 - phi0) * k / n.L;
    const Eigen::Vector3d centre =
        (cr + m.handle_reach * std::cos(phi)) * er + (zc + m.handle_span * std::sin(phi)) * ez;
    const Eigen::Vector3d n1 = (m.handle_span * std::cos(phi) * er + m.handle_reach * std::sin(phi) * ez)
                                   .normalized();  // away from the arc's centre
    for (int c = 0; c <= n.C; ++c) {
      const double psi = 2.0 * kPi * (c % n.C) / n.C;
      b.add(centre + 0.5 * m.handle_thickness * std::cos(psi) * n1 + 0.5 * m.handle_width * std::sin(psi) * et,
            L.handle.u0 + (L.handle.u1 - L.handle.u0) * k / n.L, L.handle.v0 + (L.handle.v1 - L.handle.v0) * c / n.C);
    }
  }
  b.grid(handle, n.C, n.L, /*flip=*/false);

  Mesh mesh;
  mesh.positions.resize(static_cast<Eigen::Index>(b.pts.size()), 3);
  for (size_t v = 0; v < b.pts.size(); ++v) mesh.positions.row(static_cast<Eigen::Index>(v)) = b.pts[v].transpose();
  mesh.faces.resize(static_cast<Eigen::Index>(b.tris.size()), 3);
  for (size_t f = 0; f < b.tris.size(); ++f) mesh.faces.row(static_cast<Eigen::Index>(f)) = b.tris[f].transpose();
  mesh.uvs.resize(static_cast<Eigen::Index>(b.uvs.size()), 2);
  for (size_t v = 0; v < b.uvs.size(); ++v) mesh.uvs.row(static_cast<Eigen::Index>(v)) = b.uvs[v].transpose();
  mesh.face_uvs = mesh.faces;  // one UV per vertex
  return mesh;
}

}  // namespace

MugUvLayout mugUvLayout(const MugSceneOptions& o) {
  const MugShape& m = o.model;
  const double r_out = outerRadius(m, 0.5), r_in = std::max(1e-6, r_out - m.wall);
  // One texel density for the walls and the rim: the print as wide as the atlas allows, unless the
  // columns of walls, rim and a row of bottoms and handle (at least 0.2 high) need less.
  const double disc_row = 0.2;
  const double rho = std::min((1.0 - 2 * kGap) / (2 * kPi * r_out),
                              (1.0 - 5 * kGap - disc_row) / (m.height + (m.height - m.bottom) + m.wall));
  MugUvLayout L;
  double v = kGap;
  L.print = {kGap, v, kGap + 2 * kPi * r_out * rho, v + m.height * rho};
  v = L.print.v1 + kGap;
  L.inner = {kGap, v, kGap + 2 * kPi * r_in * rho, v + (m.height - m.bottom) * rho};
  v = L.inner.v1 + kGap;
  L.rim = {kGap, v, kGap + 2 * kPi * r_out * rho, v + std::max(0.5 * kGap, m.wall * rho)};
  v = L.rim.v1 + kGap;
  const double side = std::min(1.0 - kGap - v, 0.5 * (1.0 - 4 * kGap) * 0.5);  // discs: squares
  L.outer_bottom = {kGap, v, kGap + side, v + side};
  L.inner_bottom = {L.outer_bottom.u1 + kGap, v, L.outer_bottom.u1 + kGap + side, v + side};
  L.handle = {L.inner_bottom.u1 + kGap, v, 1.0 - kGap, v + side};
  return L;
}

MugLayout mugLayout(const MugSceneOptions& o) {
  const Counts n = counts(o);
  MugLayout L;
  int32_t first = 0;
  auto range = [&](int32_t count) {
    const MugLayout::Range r{first, count};
    first += count;
    return r;
  };
  L.outer_wall = range((n.S + 1) * (n.NZ + 1));
  L.rim = range((n.S + 1) * (kRimRings + 1));
  L.inner_wall = range((n.S + 1) * (n.NI + 1));
  L.inner_bottom = range(1 + n.S * n.NB);
  L.outer_bottom = range(1 + n.S * n.NB);
  L.handle = range((n.L + 1) * (n.C + 1));
  return L;
}

MugTextureOptions mugTextureOptions(const MugSceneOptions& o) {
  const MugUvLayout L = mugUvLayout(o);
  MugTextureOptions t;
  t.print_u0 = L.print.u0;
  t.print_v0 = L.print.v0;
  t.print_u1 = L.print.u1;
  t.print_v1 = L.print.v1;
  t.text_center_u = 0.5 * (L.print.u0 + L.print.u1);
  return t;
}

PhotoRenderOptions mugPhotoRenderOptions(const PhotoScene& scene) {
  PhotoRenderOptions po;
  po.width = scene.image_width;
  po.height = scene.image_height;
  po.background = {srgbToLinear(178 / 255.0f), srgbToLinear(190 / 255.0f), srgbToLinear(204 / 255.0f), 1.0f};
  const Eigen::Vector3d eye = -scene.camera.leftCols<3>().fullPivLu().solve(scene.camera.col(3));
  const Eigen::Vector3d to_eye = Eigen::Vector3d(eye.x(), eye.y(), 0.0).normalized();
  const Eigen::Vector3d left = to_eye.cross(Eigen::Vector3d::UnitZ());  // the camera's left
  po.light_direction = (to_eye + 0.6 * left + 0.9 * Eigen::Vector3d::UnitZ()).normalized();
  po.ambient = 0.4f;
  return po;
}

PhotoScene makeMugScene(const MugSceneOptions& o) {
  const Counts n = counts(o);
  const MugUvLayout uv = mugUvLayout(o);
  const double deg = kPi / 180.0;
  // The print's middle (column S / 2) is at angle π: the mug's front.
  const double front = kPi, handle_angle = front + o.handle_azimuth * deg;
  PhotoScene s;
  s.model = buildMug(o.model, n, uv, handle_angle);
  s.object = buildMug(o.object, n, uv, handle_angle);

  // Camera: on the front side, above the rim, looking down at the axis; image y down.
  const double cam = front + o.camera_azimuth * deg, h = o.object.height;
  const Eigen::Vector3d C(o.camera_distance * std::cos(cam), o.camera_distance * std::sin(cam),
                          0.5 * h + o.camera_elevation);
  s.camera = lookAtCamera(C, Eigen::Vector3d(0, 0, o.target_height * h), o.focal_px, o.image_width, o.image_height);
  s.image_width = o.image_width;
  s.image_height = o.image_height;

  // Truth and visibility: facing the camera, and not hidden (the mug is not convex: the handle, the
  // far inner wall behind the near one) by a depth test of a plain render.
  const Eigen::Index nv = s.object.positions.rows();
  s.truth.resize(nv, 2);
  s.visible.assign(static_cast<size_t>(nv), 0);
  LinearImage plain;
  plain.width = plain.height = 1;
  plain.rgba = {65535, 65535, 65535, 65535};
  PhotoRenderOptions po;
  po.width = o.image_width;
  po.height = o.image_height;
  po.supersample = 1;
  const Expected<SyntheticPhoto> depth =
      SyntheticPhoto::render(s.object, s.model.uvs, s.model.face_uvs, MipPyramid::build(plain), s.camera, po);
  const Normals normals = smoothVertexNormals(s.object);
  for (Eigen::Index v = 0; v < nv; ++v) {
    const Eigen::Vector3d p = s.object.positions.row(v).transpose();
    s.truth.row(v) = projectPoint(s.camera, p).transpose();
    const bool facing = normals.row(v).dot((C - p).transpose()) > 0;
    s.visible[v] = facing && depth.hasValue() && depth->visible(SurfacePoint::atVertex(static_cast<int32_t>(v)));
  }

  // Constraints: outer-wall vertices on a grid of azimuths within ±50° of the camera's and two heights.
  const int rows = std::max(1, o.constraint_rows), cols = std::max(1, (o.num_constraints + rows - 1) / rows);
  const MugLayout layout = mugLayout(o);
  for (int r = 0; r < rows && static_cast<int>(s.constraints.size()) < o.num_constraints; ++r)
    for (int c = 0; c < cols && static_cast<int>(s.constraints.size()) < o.num_constraints; ++c) {
      const double a = cam + (cols == 1 ? 0.0 : (-1.0 + 2.0 * c / (cols - 1)) * o.constraint_spread * deg);
      int i = static_cast<int>(std::lround(a / (2 * kPi) * n.S));
      i = ((i % n.S) + n.S) % n.S;
      const int j = static_cast<int>(
          std::lround((rows == 1 ? 0.5 * (o.constraint_low + o.constraint_high)
                                 : o.constraint_low + (o.constraint_high - o.constraint_low) * r / (rows - 1)) *
                      n.NZ));
      const int32_t v = layout.outer_wall.first + j * (n.S + 1) + i;
      if (s.visible[v]) s.constraints.push_back(Constraint{SurfacePoint::atVertex(v), s.truth.row(v).transpose()});
    }
  return s;
}

}  // namespace flexi
