#include "core/atlas/stretch.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

namespace flexi {

StretchMetrics textureStretch(const Positions& positions, const Triangles& faces, const TexCoords& uvs,
                              const Triangles& face_uvs, double u_scale, double v_scale,
                              const std::vector<uint8_t>* exclude) {
  StretchMetrics out;
  double surface = 0.0, texture = 0.0, weighted_l2 = 0.0, worst = 0.0;
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    if (exclude != nullptr && (*exclude)[f]) continue;
    const Eigen::Vector3d q[3] = {positions.row(faces(f, 0)).transpose(), positions.row(faces(f, 1)).transpose(),
                                  positions.row(faces(f, 2)).transpose()};
    double s[3], t[3];
    for (int k = 0; k < 3; ++k) {
      s[k] = uvs(face_uvs(f, k), 0) * u_scale;
      t[k] = uvs(face_uvs(f, k), 1) * v_scale;
    }
    const double twice_uv = (s[1] - s[0]) * (t[2] - t[0]) - (s[2] - s[0]) * (t[1] - t[0]);
    const double area = 0.5 * (q[1] - q[0]).cross(q[2] - q[0]).norm();
    if (!(area > 0.0) || twice_uv == 0.0 || !std::isfinite(twice_uv)) continue;
    // Partial derivatives of the surface point with respect to s and t.
    const Eigen::Vector3d ss = (q[0] * (t[1] - t[2]) + q[1] * (t[2] - t[0]) + q[2] * (t[0] - t[1])) / twice_uv;
    const Eigen::Vector3d st = (q[0] * (s[2] - s[1]) + q[1] * (s[0] - s[2]) + q[2] * (s[1] - s[0])) / twice_uv;
    const double a = ss.squaredNorm(), b = ss.dot(st), c = st.squaredNorm();
    const double big = std::sqrt(0.5 * (a + c + std::sqrt((a - c) * (a - c) + 4.0 * b * b)));
    surface += area;
    texture += 0.5 * std::abs(twice_uv);
    weighted_l2 += area * 0.5 * (a + c);
    worst = std::max(worst, big);
    ++out.faces;
  }
  if (out.faces == 0) return out;
  const double normalization = std::sqrt(texture / surface);
  out.l2 = std::sqrt(weighted_l2 / surface) * normalization;
  out.linf = worst * normalization;
  return out;
}

}  // namespace flexi
