#include "core/mapping/mapping.h"

namespace flexi {

Eigen::Vector2d Mapping::mapPoint(const Triangles& faces, const SurfacePoint& p) const {
  if (p.isVertex()) return image.row(p.vertex).transpose();
  Eigen::Vector2d t = Eigen::Vector2d::Zero();
  for (int k = 0; k < 3; ++k) t += p.bary[k] * image.row(faces(p.face, k)).transpose();
  return t;
}

}  // namespace flexi
