#include "core/synthetic/photo_render.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "core/raster/triangle_raster.h"

namespace flexi {

namespace {

constexpr int kMaxSide = 16384;

// Gradient (per sample) of the linear function taking values f[k] at screen positions s[k]; zero
// for a triangle without screen area (it produces no samples, and a point on it is on a
// silhouette where visibility is ambiguous anyway).
Eigen::Vector2d screenGradient(const Eigen::Vector2d s[3], const double f[3]) {
  Eigen::Matrix2d E;
  E << s[1] - s[0], s[2] - s[0];
  const double det = E.determinant();
  if (!(std::abs(det) > 0.0)) return Eigen::Vector2d::Zero();
  return E.transpose().inverse() * Eigen::Vector2d(f[1] - f[0], f[2] - f[0]);
}

}  // namespace

Expected<SyntheticPhoto> SyntheticPhoto::render(const Mesh& object, const TexCoords& uvs, const Triangles& face_uvs,
                                                const MipPyramid& texture, const ProjectionMatrix& camera,
                                                const PhotoRenderOptions& o) {
  if (o.width < 1 || o.height < 1 || o.width > kMaxSide || o.height > kMaxSide)
    return invalidArgument("photo size must be 1.." + std::to_string(kMaxSide) + " per side, got " +
                           std::to_string(o.width) + "x" + std::to_string(o.height));
  if (o.supersample < 1 || o.supersample > 8)
    return invalidArgument("supersample must be 1..8, got " + std::to_string(o.supersample));
  if (!o.background.allFinite()) return invalidArgument("background colour must be finite");
  if (!o.light_direction.allFinite()) return invalidArgument("light direction must be finite");
  if (!(o.ambient >= 0.0f && o.ambient <= 1.0f)) return invalidArgument("ambient must be in [0, 1]");
  FLEXI_RETURN_IF_ERROR(validateMesh(object));
  if (face_uvs.rows() != object.faces.rows())
    return invalidArgument("UV table has " + std::to_string(face_uvs.rows()) + " faces, the mesh " +
                           std::to_string(object.faces.rows()));
  if (face_uvs.size() > 0 && (face_uvs.minCoeff() < 0 || face_uvs.maxCoeff() >= uvs.rows()))
    return invalidArgument("UV table references a UV that does not exist");
  if (!uvs.allFinite()) return invalidArgument("UVs must be finite");
  if (texture.empty()) return invalidArgument("texture is empty");
  const double m3 = camera.block<1, 3>(2, 0).norm();
  if (!camera.allFinite() || !(m3 > 0.0)) return invalidArgument("camera must be finite with a non-zero third row");

  SyntheticPhoto photo;
  photo.ss_ = o.supersample;
  photo.sw_ = o.width * o.supersample;
  photo.sh_ = o.height * o.supersample;
  photo.camera_ = camera / m3;
  photo.positions_ = object.positions;
  photo.faces_ = object.faces;
  const Eigen::Index nv = object.positions.rows(), nf = object.faces.rows();
  const double ss = o.supersample;

  // Vertices in sample coordinates with their camera depth.
  std::vector<Eigen::Vector2d> screen(static_cast<size_t>(nv), Eigen::Vector2d::Zero());
  std::vector<double> w(static_cast<size_t>(nv), 1.0);
  photo.vertex_face_.assign(static_cast<size_t>(nv), -1);
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t v = object.faces(f, k);
      if (photo.vertex_face_[v] >= 0) continue;
      photo.vertex_face_[v] = static_cast<int32_t>(f);
      const Eigen::Vector3d h = photo.camera_ * object.positions.row(v).transpose().homogeneous();
      if (!(h.z() > 0.0))
        return invalidArgument("vertex " + std::to_string(v) + " is at or behind the camera plane (w = " +
                               std::to_string(h.z()) + "); the photo renderer does not clip");
      w[v] = h.z();
      screen[v] = h.head<2>() / h.z() * ss;
    }

  // Pass 1: depth buffer of 1/w with the winning face and its screen barycentrics (deferred
  // shading: each sample is textured once, whatever the overdraw).
  const size_t samples = static_cast<size_t>(photo.sw_) * photo.sh_;
  photo.inv_depth_.assign(samples, 0.0f);
  photo.sample_face_.assign(samples, -1);
  std::vector<Eigen::Vector2f> sample_bary(samples);
  // Per face: gradients (per sample) of 1/w, u/w and v/w (u, v in texels) for the UV footprint.
  std::vector<std::array<double, 6>> grads(static_cast<size_t>(nf));
  photo.face_gradient_.assign(static_cast<size_t>(nf), 0.0f);
  const double tw = texture.width(), th = texture.height();
  for (Eigen::Index f = 0; f < nf; ++f) {
    Eigen::Vector2d s[3];
    double q[3], qu[3], qv[3];
    for (int k = 0; k < 3; ++k) {
      const int32_t v = object.faces(f, k);
      s[k] = screen[v];
      q[k] = 1.0 / w[v];
      qu[k] = q[k] * uvs(face_uvs(f, k), 0) * tw;
      qv[k] = q[k] * uvs(face_uvs(f, k), 1) * th;
    }
    const Eigen::Vector2d gq = screenGradient(s, q), gu = screenGradient(s, qu), gv = screenGradient(s, qv);
    grads[f] = {gq.x(), gq.y(), gu.x(), gu.y(), gv.x(), gv.y()};
    photo.face_gradient_[f] = static_cast<float>(gq.norm());
    const int32_t fi = static_cast<int32_t>(f);
    const bool ok =
        rasterizeTriangle(s[0], s[1], s[2], photo.sw_, photo.sh_, [&](int i, int j, const Eigen::Vector3d& b) {
          const float inv = static_cast<float>(b[0] * q[0] + b[1] * q[1] + b[2] * q[2]);
          const size_t idx = static_cast<size_t>(j) * photo.sw_ + i;
          if (inv > photo.inv_depth_[idx]) {  // ties: lower face kept
            photo.inv_depth_[idx] = inv;
            photo.sample_face_[idx] = fi;
            sample_bary[idx] = Eigen::Vector2f(float(b[1]), float(b[2]));
          }
        });
    if (!ok)
      return invalidArgument("face " + std::to_string(f) +
                             " projects farther than the rasterizer's range from the photo (move the camera back)");
  }
  for (int32_t face : photo.sample_face_) photo.covered_samples_ += face >= 0;

  // Shading (optional): area-weighted vertex normals and the camera centre, to turn them to it.
  const bool lit = o.light_direction.norm() > 0.0;
  const Eigen::Vector3d light = lit ? o.light_direction.normalized() : Eigen::Vector3d::Zero();
  Normals vertex_normals;
  Eigen::Vector3d eye = Eigen::Vector3d::Zero();
  if (lit) {
    vertex_normals = Normals::Zero(nv, 3);
    for (Eigen::Index f = 0; f < nf; ++f) {
      const Eigen::RowVector3d a = object.positions.row(object.faces(f, 0));
      const Eigen::RowVector3d fn =
          (object.positions.row(object.faces(f, 1)) - a).cross(object.positions.row(object.faces(f, 2)) - a);
      for (int k = 0; k < 3; ++k) vertex_normals.row(object.faces(f, k)) += fn;
    }
    for (Eigen::Index v = 0; v < nv; ++v)
      if (vertex_normals.row(v).norm() > 0.0) vertex_normals.row(v).normalize();
    eye = -photo.camera_.leftCols<3>().fullPivLu().solve(photo.camera_.col(3));
  }

  // Pass 2: texture every sample, box-filter each pixel's samples.
  photo.image_.width = o.width;
  photo.image_.height = o.height;
  photo.image_.rgba.resize(static_cast<size_t>(o.width) * o.height * 4);
  const Eigen::Vector4f background(o.background.x() * o.background.w(), o.background.y() * o.background.w(),
                                   o.background.z() * o.background.w(), o.background.w());
  const float inv_count = 1.0f / float(o.supersample * o.supersample);
  tbb::parallel_for(tbb::blocked_range<int>(0, o.height), [&](const tbb::blocked_range<int>& rows) {
    for (int j = rows.begin(); j < rows.end(); ++j)
      for (int i = 0; i < o.width; ++i) {
        Eigen::Vector4f sum = Eigen::Vector4f::Zero();
        for (int b = 0; b < o.supersample; ++b)
          for (int a = 0; a < o.supersample; ++a) {
            const size_t idx = static_cast<size_t>(j * o.supersample + b) * photo.sw_ + (i * o.supersample + a);
            const int32_t f = photo.sample_face_[idx];
            if (f < 0) {
              sum += background;
              continue;
            }
            const Eigen::Vector3d bary(1.0 - sample_bary[idx].x() - sample_bary[idx].y(), sample_bary[idx].x(),
                                       sample_bary[idx].y());
            // Perspective-correct interpolation: screen barycentrics weighted by 1/w.
            double Q = 0, U = 0, V = 0;
            for (int k = 0; k < 3; ++k) {
              const double qk = bary[k] / w[object.faces(f, k)];
              Q += qk;
              U += qk * uvs(face_uvs(f, k), 0);
              V += qk * uvs(face_uvs(f, k), 1);
            }
            const double u = U / Q * tw, v = V / Q * th;  // texels
            // d(u)/dx = (d(u/w)/dx - u d(1/w)/dx) / (1/w), likewise for v and y.
            const std::array<double, 6>& g = grads[f];
            const double dudx = (g[2] - u * g[0]) / Q, dudy = (g[3] - u * g[1]) / Q;
            const double dvdx = (g[4] - v * g[0]) / Q, dvdy = (g[5] - v * g[1]) / Q;
            const double rho = std::max(std::hypot(dudx, dvdx), std::hypot(dudy, dvdy));
            const float lod = rho > 0.0 && std::isfinite(rho) ? static_cast<float>(std::log2(rho)) : 0.0f;
            Eigen::Vector4f texel = texture.sample(static_cast<float>(u), static_cast<float>(v), lod);
            if (lit) {
              Eigen::Vector3d n = Eigen::Vector3d::Zero(), x = Eigen::Vector3d::Zero();
              for (int k = 0; k < 3; ++k) {
                const int32_t vk = object.faces(f, k);
                const double wk = bary[k] / w[vk] / Q;
                n += wk * vertex_normals.row(vk).transpose();
                x += wk * object.positions.row(vk).transpose();
              }
              if (n.dot(eye - x) < 0.0) n = -n;
              const double lambert = n.norm() > 0.0 ? std::max(0.0, n.normalized().dot(light)) : 0.0;
              texel.head<3>() *= static_cast<float>(o.ambient + (1.0 - o.ambient) * lambert);
            }
            sum += texel;
          }
        uint16_t* p = photo.image_.pixel(i, j);
        for (int c = 0; c < 4; ++c)
          p[c] = static_cast<uint16_t>(std::clamp(sum[c] * inv_count, 0.0f, 1.0f) * 65535.0f + 0.5f);
      }
  });
  return photo;
}

bool SyntheticPhoto::resolve(const SurfacePoint& p, int32_t& face, Eigen::Vector3d& bary) const {
  if (p.isVertex()) {
    if (p.vertex >= static_cast<int32_t>(vertex_face_.size()) || vertex_face_[p.vertex] < 0) return false;
    face = vertex_face_[p.vertex];
    bary.setZero();
    for (int k = 0; k < 3; ++k)
      if (faces_(face, k) == p.vertex) bary[k] = 1.0;
    return true;
  }
  if (p.face < 0 || p.face >= faces_.rows() || !p.bary.allFinite()) return false;
  face = p.face;
  bary = p.bary;
  return true;
}

Eigen::Vector3d SyntheticPhoto::position(int32_t face, const Eigen::Vector3d& bary) const {
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) x += bary[k] * positions_.row(faces_(face, k)).transpose();
  return x;
}

std::vector<float> SyntheticPhoto::coverage() const {
  const int w = image_.width, h = image_.height;
  std::vector<float> cover(static_cast<size_t>(w) * h, 0.0f);
  const float inv_count = 1.0f / float(ss_ * ss_);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      int hits = 0;
      for (int b = 0; b < ss_; ++b)
        for (int a = 0; a < ss_; ++a) hits += sample_face_[static_cast<size_t>(j * ss_ + b) * sw_ + (i * ss_ + a)] >= 0;
      cover[static_cast<size_t>(j) * w + i] = hits == ss_ * ss_ ? 1.0f : float(hits) * inv_count;
    }
  return cover;
}

Eigen::Vector2d SyntheticPhoto::project(const SurfacePoint& p) const {
  int32_t f;
  Eigen::Vector3d b;
  if (!resolve(p, f, b)) return Eigen::Vector2d::Constant(std::nan(""));
  const Eigen::Vector3d h = camera_ * position(f, b).homogeneous();
  return h.head<2>() / h.z();
}

double SyntheticPhoto::depth(const SurfacePoint& p) const {
  int32_t f;
  Eigen::Vector3d b;
  if (!resolve(p, f, b)) return std::nan("");
  return (camera_ * position(f, b).homogeneous()).z();
}

bool SyntheticPhoto::visible(const SurfacePoint& p) const {
  int32_t f;
  Eigen::Vector3d b;
  if (!resolve(p, f, b)) return false;
  const Eigen::Vector3d h = camera_ * position(f, b).homogeneous();
  if (!(h.z() > 0.0)) return false;
  const double x = h.x() / h.z(), y = h.y() / h.z();
  if (!(x >= 0.0 && x < image_.width && y >= 0.0 && y < image_.height)) return false;
  const int si = std::min(sw_ - 1, static_cast<int>(x * ss_)), sj = std::min(sh_ - 1, static_cast<int>(y * ss_));
  const size_t idx = static_cast<size_t>(sj) * sw_ + si;
  const int32_t winner = sample_face_[idx];
  if (winner < 0) return true;
  const double B = inv_depth_[idx];
  const double g = std::max(face_gradient_[winner], face_gradient_[f]);
  return 1.0 / h.z() >= B - 0.75 * g - 1e-6 * B;
}

TexelSurfacePoints texelSurfacePoints(int width, int height, const TexCoords& uvs, const Triangles& face_uvs) {
  TexelSurfacePoints t;
  t.width = std::max(0, width);
  t.height = std::max(0, height);
  const size_t n = static_cast<size_t>(t.width) * t.height;
  t.face.assign(n, -1);
  t.bary.assign(n, Eigen::Vector3f::Zero());
  const Eigen::Vector2d size(t.width, t.height);
  for (Eigen::Index f = 0; f < face_uvs.rows(); ++f) {
    Eigen::Vector2d a[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      const int32_t u = face_uvs(f, k);
      ok = ok && u >= 0 && u < uvs.rows();
      if (ok) a[k] = uvs.row(u).transpose().cwiseProduct(size);
    }
    if (!ok) continue;
    rasterizeTriangle(a[0], a[1], a[2], t.width, t.height, [&](int i, int j, const Eigen::Vector3d& b) {
      const size_t idx = static_cast<size_t>(j) * t.width + i;
      t.face[idx] = static_cast<int32_t>(f);
      t.bary[idx] = b.cast<float>();
    });
  }
  return t;
}

}  // namespace flexi
