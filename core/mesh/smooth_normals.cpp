#include "core/mesh/smooth_normals.h"

#include <Eigen/Geometry>
#include <cmath>

#include "core/mesh/weld.h"

namespace flexi {

Normals smoothVertexNormals(const Mesh& mesh) { return smoothVertexNormals(mesh, weldByPosition(mesh)); }

Normals smoothVertexNormals(const Mesh& mesh, const WeldedMesh& welded) {
  Normals sum = Normals::Zero(welded.numVertices(), 3);
  for (Eigen::Index f = 0; f < welded.faces.rows(); ++f) {
    const Eigen::RowVector3d a = welded.positions.row(welded.faces(f, 0));
    const Eigen::RowVector3d b = welded.positions.row(welded.faces(f, 1));
    const Eigen::RowVector3d c = welded.positions.row(welded.faces(f, 2));
    const Eigen::RowVector3d n = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k) sum.row(welded.faces(f, k)) += n;
  }
  for (Eigen::Index w = 0; w < sum.rows(); ++w) {
    const double length = sum.row(w).norm();
    // Zero when no face or only degenerate ones touch the node; infinite only past 1e150 units.
    if (length > 0.0 && std::isfinite(length))
      sum.row(w) /= length;
    else
      sum.row(w) << 0.0, 0.0, 1.0;
  }
  Normals out(mesh.positions.rows(), 3);
  for (Eigen::Index v = 0; v < out.rows(); ++v) out.row(v) = sum.row(index(welded.to_welded[static_cast<size_t>(v)]));
  return out;
}

}  // namespace flexi
