#pragma once
// A point on the mesh surface: a vertex, or a face with barycentric coordinates.

#include <Eigen/Core>
#include <cstdint>

namespace flexi {

struct SurfacePoint {
  int32_t vertex = -1;                                    // >= 0: the point is this vertex (face and bary are ignored)
  int32_t face = -1;                                      // used when vertex < 0
  Eigen::Vector3d bary = Eigen::Vector3d(1.0, 0.0, 0.0);  // weights of the face's corners, sum 1

  static SurfacePoint atVertex(int32_t v) { return SurfacePoint{v, -1, Eigen::Vector3d(1, 0, 0)}; }
  static SurfacePoint inFace(int32_t f, const Eigen::Vector3d& b) { return SurfacePoint{-1, f, b}; }
  bool isVertex() const { return vertex >= 0; }
  /// Field by field (a vertex point with another face or bary is another value).
  bool operator==(const SurfacePoint&) const = default;
};

}  // namespace flexi
