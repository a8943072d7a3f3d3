#include "core/visibility/local_culling.h"

#include <Eigen/Geometry>
#include <string>

namespace flexi {

Eigen::Vector3d towardLocalCamera(const LocalCamera& camera) {
  const Eigen::Vector3d m1 = camera.M.row(0).transpose(), m2 = camera.M.row(1).transpose();
  const Eigen::Vector3d axis = m1.cross(m2);
  const double len = axis.norm();
  // Relative test: a cross product far below |m1| |m2| is parallel rows up to rounding.
  if (!(len > 1e-12 * m1.norm() * m2.norm()) || !std::isfinite(len)) return Eigen::Vector3d::Zero();
  return -axis / len;
}

Expected<std::vector<float>> towardLocalCameras(const Mapping& mapping) {
  const size_t n = static_cast<size_t>(mapping.image.rows());
  if (mapping.cameras.size() != n)
    return invalidArgument("mapping has " + std::to_string(mapping.cameras.size()) + " local cameras for " +
                           std::to_string(n) + " vertices");
  std::vector<float> out(3 * n);
  for (size_t v = 0; v < n; ++v) {
    const Eigen::Vector3d u = towardLocalCamera(mapping.cameras[v]);
    for (int k = 0; k < 3; ++k) out[3 * v + k] = static_cast<float>(u[k]);
  }
  return out;
}

Status validateLocalCull(const LocalCullOptions& options) {
  if (!(options.min_cos >= -1.0 && options.min_cos < 1.0))
    return invalidArgument("local culling threshold (cosine) must be in [-1, 1), got " +
                           std::to_string(options.min_cos));
  return Status::ok();
}

}  // namespace flexi
