#pragma once
// Shared fixtures for the mapping tests: exact cameras and constraint sets.

#include <Eigen/Geometry>
#include <random>

#include "core/mapping/mapping.h"
#include "core/mapping/mls_moments.h"
#include "core/mesh/mesh.h"

namespace flexi::testing {

/// A rotation from a fixed axis-angle.
inline Eigen::Matrix3d rotation(double angle, Eigen::Vector3d axis) {
  return Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
}

/// n constraint points: well-spread vertices of the mesh (every (V/n)-th vertex).
inline std::vector<int32_t> spreadVertices(const Positions& V, int n) {
  std::vector<int32_t> ids;
  for (int i = 0; i < n; ++i)
    ids.push_back(static_cast<int32_t>((static_cast<long long>(i) * V.rows()) / n + (V.rows() / (2 * n))));
  return ids;
}

/// Euclidean distances from every vertex to every point, normalized by `scale` (a stand-in for
/// geodesics where the test is about the MLS algebra, not about distances).
inline Eigen::MatrixXd euclideanDistances(const Positions& V, const ConstraintPoints& P, double scale) {
  Eigen::MatrixXd D(V.rows(), P.rows());
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    for (Eigen::Index i = 0; i < P.rows(); ++i) D(v, i) = (V.row(v) - P.row(i)).norm() / scale;
  return D;
}

}  // namespace flexi::testing
