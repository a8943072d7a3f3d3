#include "core/paint/layer_geometry.h"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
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
                          std::vector<int32_t>& kept_faces) {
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

  g.atlas_xy.clear();
  g.image_xy.clear();
  g.depth.clear();
  g.weight.clear();
  g.face_lod.clear();
  g.face_slack.clear();
  kept_faces.clear();
  const Eigen::Index nf = faces.rows();
  g.atlas_xy.reserve(6 * nf);
  g.image_xy.reserve(6 * nf);
  g.depth.reserve(3 * nf);
  g.face_lod.reserve(nf);
  g.face_slack.reserve(nf);
  kept_faces.reserve(nf);
  for (Eigen::Index f = 0; f < nf; ++f) {
    Eigen::Vector2d a[3], t[3];
    double d[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      const int32_t v = faces(f, k), u = fuv(f, k);
      if (v < 0 || v >= T.rows() || u < 0 || u >= uv.rows())
        return invalidArgument("face " + std::to_string(f) + " references a vertex or UV that does not exist");
      a[k] = uv.row(u).transpose().cwiseProduct(atlas_size);
      t[k] = T.row(v).transpose();
      d[k] = F[v];
      ok = ok && t[k].allFinite() && std::isfinite(d[k]) && a[k].allFinite();
    }
    if (!ok) continue;
    kept_faces.push_back(static_cast<int32_t>(f));
    for (int k = 0; k < 3; ++k) {
      g.atlas_xy.push_back(float(a[k].x()));
      g.atlas_xy.push_back(float(a[k].y()));
      g.image_xy.push_back(float(t[k].x()));
      g.image_xy.push_back(float(t[k].y()));
      g.depth.push_back(float(d[k]));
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
    g.face_lod.push_back(lod);
    g.face_slack.push_back(faceSlack(t[0].cwiseProduct(scale), t[1].cwiseProduct(scale), t[2].cwiseProduct(scale),
                                     float(d[0]), float(d[1]), float(d[2])));
  }
  return Status::ok();
}

}  // namespace flexi
