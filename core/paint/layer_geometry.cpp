#include "core/paint/layer_geometry.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <Eigen/LU>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <numeric>
#include <string>

#include "core/visibility/dbuffer.h"

namespace flexi {

void dbufferSize(int image_width, int image_height, int max_side, int& width, int& height) {
  const int longest = std::max(image_width, image_height);
  if (max_side <= 0 || longest <= max_side) {
    width = image_width;
    height = image_height;
    return;
  }
  const double s = double(max_side) / longest;
  width = std::max(1, static_cast<int>(std::lround(image_width * s)));
  height = std::max(1, static_cast<int>(std::lround(image_height * s)));
}

Status buildLayerGeometry(const Triangles& faces, const AtlasLayout& atlas, const Mapping& mapping, int image_width,
                          int image_height, int dbuffer_width, int dbuffer_height, render::LayerGeometry& g,
                          std::vector<int32_t>& kept_faces, const FacingStreams* facing) {
  if (!atlas.uvs || !atlas.face_uvs || atlas.face_uvs->rows() != faces.rows())
    return invalidArgument("atlas layout must have one UV triple per face");
  if (atlas.width <= 0 || atlas.height <= 0) return invalidArgument("atlas size must be positive");
  if (image_width <= 0 || image_height <= 0 || dbuffer_width <= 0 || dbuffer_height <= 0)
    return invalidArgument("image and D-Buffer sizes must be positive");
  const ImagePoints& T = mapping.image;
  const Eigen::VectorXd& F = mapping.distance_sum;
  if (T.rows() != F.size()) return invalidArgument("mapping: T and F have different vertex counts");
  const TexCoords& uv = *atlas.uvs;
  const Triangles& fuv = *atlas.face_uvs;
  const Eigen::Vector2d scale(double(dbuffer_width) / image_width, double(dbuffer_height) / image_height);
  const Eigen::Vector2d atlas_size(atlas.width, atlas.height);

  // Every face is computed in parallel into its own slot, then the faces with a non-finite
  // corner are squeezed out in order (usually none are).
  const Eigen::Index nf = faces.rows();
  const size_t n = static_cast<size_t>(nf);
  g.weight.clear();
  g.atlas_xy.resize(6 * n);
  g.image_xy.resize(6 * n);
  g.depth.resize(3 * n);
  g.face_lod.resize(n);
  g.face_slack.resize(n);
  kept_faces.resize(n);
  if (facing) {
    const size_t nv = 3 * static_cast<size_t>(T.rows());
    if (facing->vertex_normals.size() != nv || facing->vertex_toward.size() != nv)
      return invalidArgument("facing streams need 3 normal and 3 toward values per vertex (" +
                             std::to_string(T.rows()) + " vertices)");
    g.normal.resize(9 * n);
    g.toward.resize(9 * n);
  } else {
    g.normal.clear();
    g.toward.clear();
  }
  std::atomic<Eigen::Index> bad_face{nf};  // the lowest face with an index out of range
  std::atomic<bool> all_kept{true};
  tbb::parallel_for(tbb::blocked_range<Eigen::Index>(0, nf, 2048), [&](const tbb::blocked_range<Eigen::Index>& r) {
    for (Eigen::Index f = r.begin(); f < r.end(); ++f) {
      Eigen::Vector2d a[3], t[3];
      double d[3];
      bool ok = true;
      for (int k = 0; k < 3; ++k) {
        const int32_t v = faces(f, k), u = fuv(f, k);
        if (v < 0 || v >= T.rows() || u < 0 || u >= uv.rows()) {
          Eigen::Index seen = bad_face.load();
          while (f < seen && !bad_face.compare_exchange_weak(seen, f)) {
          }
          return;
        }
        a[k] = uv.row(u).transpose().cwiseProduct(atlas_size);
        t[k] = T.row(v).transpose();
        d[k] = F[v];
        ok = ok && t[k].allFinite() && std::isfinite(d[k]) && a[k].allFinite();
      }
      kept_faces[f] = ok ? 1 : 0;
      if (!ok) {
        all_kept.store(false, std::memory_order_relaxed);
        continue;
      }
      if (facing)
        for (int k = 0; k < 3; ++k) {
          const size_t v = static_cast<size_t>(faces(f, k));
          for (int c = 0; c < 3; ++c) {
            g.normal[9 * f + 3 * k + c] = facing->vertex_normals[3 * v + c];
            g.toward[9 * f + 3 * k + c] = facing->vertex_toward[3 * v + c];
          }
        }
      for (int k = 0; k < 3; ++k) {
        g.atlas_xy[6 * f + 2 * k] = float(a[k].x());
        g.atlas_xy[6 * f + 2 * k + 1] = float(a[k].y());
        g.image_xy[6 * f + 2 * k] = float(t[k].x());
        g.image_xy[6 * f + 2 * k + 1] = float(t[k].y());
        g.depth[3 * f + k] = float(d[k]);
      }
      // Level of detail: J maps atlas texel offsets to image pixel offsets on this face.
      Eigen::Matrix2d A, B;
      A << a[1] - a[0], a[2] - a[0];
      B << t[1] - t[0], t[2] - t[0];
      float lod = 0.0f;
      const double det = A.determinant();
      if (det != 0.0) {
        const Eigen::Matrix2d J = B * A.inverse();
        const double rho = std::max(J.col(0).norm(), J.col(1).norm());
        if (rho > 0.0 && std::isfinite(rho)) lod = static_cast<float>(std::clamp(std::log2(rho), -32.0, 32.0));
      }
      g.face_lod[f] = lod;
      g.face_slack[f] = faceSlack(t[0].cwiseProduct(scale), t[1].cwiseProduct(scale), t[2].cwiseProduct(scale),
                                  float(d[0]), float(d[1]), float(d[2]));
    }
  });
  if (bad_face.load() < nf)
    return invalidArgument("face " + std::to_string(bad_face.load()) +
                           " references a vertex or UV that does not exist");
  if (all_kept.load()) {
    std::iota(kept_faces.begin(), kept_faces.end(), 0);
    return Status::ok();
  }
  size_t kept = 0;
  for (size_t f = 0; f < n; ++f) {
    if (!kept_faces[f]) continue;
    if (kept != f) {
      std::copy_n(&g.atlas_xy[6 * f], 6, &g.atlas_xy[6 * kept]);
      std::copy_n(&g.image_xy[6 * f], 6, &g.image_xy[6 * kept]);
      std::copy_n(&g.depth[3 * f], 3, &g.depth[3 * kept]);
      if (facing) {
        std::copy_n(&g.normal[9 * f], 9, &g.normal[9 * kept]);
        std::copy_n(&g.toward[9 * f], 9, &g.toward[9 * kept]);
      }
      g.face_lod[kept] = g.face_lod[f];
      g.face_slack[kept] = g.face_slack[f];
    }
    kept_faces[kept++] = static_cast<int32_t>(f);
  }
  g.atlas_xy.resize(6 * kept);
  g.image_xy.resize(6 * kept);
  g.depth.resize(3 * kept);
  g.face_lod.resize(kept);
  g.face_slack.resize(kept);
  if (facing) {
    g.normal.resize(9 * kept);
    g.toward.resize(9 * kept);
  }
  kept_faces.resize(kept);
  return Status::ok();
}

}  // namespace flexi
