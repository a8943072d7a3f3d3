#include "core/synthetic/photo_scene.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>

#include "core/mesh/primitives.h"

namespace flexi {

ProjectionMatrix lookAtCamera(const Eigen::Vector3d& center, const Eigen::Vector3d& target, double focal_px, int width,
                              int height) {
  const Eigen::Vector3d fwd = (target - center).normalized();
  const Eigen::Vector3d right = fwd.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = fwd.cross(right);
  Eigen::Matrix3d R;
  R.row(0) = right.transpose();
  R.row(1) = down.transpose();
  R.row(2) = fwd.transpose();
  Eigen::Matrix3d K;
  K << focal_px, 0, 0.5 * width, 0, focal_px, 0.5 * height, 0, 0, 1;
  ProjectionMatrix P;
  P.leftCols<3>() = K * R;
  P.col(3) = -K * R * center;
  return P;
}

PhotoScene makePhotoScene(const PhotoSceneOptions& o) {
  PhotoScene s;
  s.model = makeCylinder(o.model_radius, o.model_height, o.segments, o.stacks, /*capped=*/true);
  s.object = s.model;
  // Object vertex = model vertex re-proportioned: height fraction t, angle a kept.
  for (Eigen::Index v = 0; v < s.model.positions.rows(); ++v) {
    const Eigen::RowVector3d p = s.model.positions.row(v);
    const double t = p.z() / o.model_height;
    const double r = std::hypot(p.x(), p.y()) / o.model_radius;  // 1 on the side, < 1 on caps
    const double a = std::atan2(p.y(), p.x());
    const double radius = r * (o.object_radius_bottom + t * (o.object_radius_top - o.object_radius_bottom));
    const double z = t * o.object_height - 0.5 * o.object_height;
    s.object.positions.row(v) << radius * std::cos(a) + o.object_bend * t * t, radius * std::sin(a), z;
  }
  // Camera on the +x side, looking at the object's centre; image y down.
  const Eigen::Vector3d C = Eigen::AngleAxisd(o.camera_azimuth * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()) *
                            Eigen::Vector3d(o.camera_distance, 0.35 * o.camera_distance, o.camera_elevation);
  s.camera = lookAtCamera(C, Eigen::Vector3d::Zero(), o.focal_px, o.image_width, o.image_height);
  s.image_width = o.image_width;
  s.image_height = o.image_height;

  const Eigen::Index nv = s.object.positions.rows();
  s.truth.resize(nv, 2);
  s.visible.assign(static_cast<size_t>(nv), 0);
  // Vertex normals of the object by area-weighted face normals.
  Normals n = Normals::Zero(nv, 3);
  for (Eigen::Index f = 0; f < s.object.faces.rows(); ++f) {
    const Eigen::RowVector3d a = s.object.positions.row(s.object.faces(f, 0));
    const Eigen::RowVector3d b = s.object.positions.row(s.object.faces(f, 1));
    const Eigen::RowVector3d c = s.object.positions.row(s.object.faces(f, 2));
    const Eigen::RowVector3d fn = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k) n.row(s.object.faces(f, k)) += fn;
  }
  for (Eigen::Index v = 0; v < nv; ++v) {
    const Eigen::Vector3d p = s.object.positions.row(v).transpose();
    s.truth.row(v) = projectPoint(s.camera, p).transpose();
    // Convex object: a vertex is visible iff its normal faces the camera centre.
    s.visible[v] = n.row(v).dot((C - p).transpose()) > 0 ? 1 : 0;
  }
  // Constraints: side vertices on a grid of angles (within ±55° of the camera's azimuth) and heights.
  const double cam_azimuth = std::atan2(C.y(), C.x());
  const int rows = 3, cols = std::max(1, (o.num_constraints + rows - 1) / rows);
  for (int r = 0; r < rows && static_cast<int>(s.constraints.size()) < o.num_constraints; ++r)
    for (int c = 0; c < cols && static_cast<int>(s.constraints.size()) < o.num_constraints; ++c) {
      const double a = cam_azimuth + (cols == 1 ? 0.0 : (-55.0 + 110.0 * c / (cols - 1)) * std::numbers::pi / 180.0);
      int i = static_cast<int>(std::lround(a / (2 * std::numbers::pi) * o.segments));
      i = ((i % o.segments) + o.segments) % o.segments;
      const int j = static_cast<int>(std::lround((0.15 + 0.7 * r / (rows - 1)) * o.stacks));
      const int32_t v = j * (o.segments + 1) + i;
      s.constraints.push_back(Constraint{SurfacePoint::atVertex(v), s.truth.row(v).transpose()});
    }
  return s;
}

ReprojectionError reprojectionError(const PhotoScene& scene, const ImagePoints& T) {
  ReprojectionError e;
  for (Eigen::Index v = 0; v < T.rows(); ++v) {
    if (!scene.visible[v]) continue;
    const double d = (T.row(v) - scene.truth.row(v)).norm();
    e.mean += d;
    e.max = std::max(e.max, d);
    ++e.count;
  }
  if (e.count) e.mean /= e.count;
  return e;
}

}  // namespace flexi
