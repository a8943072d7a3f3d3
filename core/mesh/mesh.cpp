#include "core/mesh/mesh.h"

#include <cmath>
#include <limits>
#include <string>

namespace flexi {

namespace {
Status checkIndexTable(const Triangles& table, Eigen::Index limit, const char* table_name, const char* target) {
  for (Eigen::Index f = 0; f < table.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (table(f, k) < 0 || table(f, k) >= limit)
        return invalidArgument(std::string(table_name) + " of face " + std::to_string(f) + " corner " +
                               std::to_string(k) + " is " + std::to_string(table(f, k)) + ", outside [0, " +
                               std::to_string(limit) + ") " + target);
  return Status::ok();
}
}  // namespace

Status validateMesh(const Mesh& mesh) {
  if (mesh.faces.rows() == 0) return invalidArgument("mesh has no faces");
  if (mesh.positions.rows() == 0) return invalidArgument("mesh has no vertices");
  for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v)
    if (!mesh.positions.row(v).allFinite())
      return invalidArgument("vertex " + std::to_string(v) + " has a non-finite coordinate");
  FLEXI_RETURN_IF_ERROR(checkIndexTable(mesh.faces, mesh.positions.rows(), "vertex index", "of vertices"));
  if (mesh.face_uvs.rows() != 0) {
    if (mesh.face_uvs.rows() != mesh.faces.rows()) return invalidArgument("UV index table has a different face count");
    FLEXI_RETURN_IF_ERROR(checkIndexTable(mesh.face_uvs, mesh.uvs.rows(), "UV index", "of UVs"));
    for (Eigen::Index i = 0; i < mesh.uvs.rows(); ++i)
      if (!mesh.uvs.row(i).allFinite()) return invalidArgument("UV " + std::to_string(i) + " is not finite");
  }
  if (mesh.face_normals.rows() != 0) {
    if (mesh.face_normals.rows() != mesh.faces.rows())
      return invalidArgument("normal index table has a different face count");
    FLEXI_RETURN_IF_ERROR(checkIndexTable(mesh.face_normals, mesh.normals.rows(), "normal index", "of normals"));
  }
  if (mesh.source_face.size() != 0 && mesh.source_face.size() != mesh.faces.rows())
    return invalidArgument("source face table has a different face count");
  return Status::ok();
}

double boundingBoxDiagonal(const Positions& positions, const Triangles& faces) {
  Eigen::RowVector3d lo = Eigen::RowVector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::RowVector3d hi = -lo;
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const auto p = positions.row(faces(f, k));
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
  if (faces.rows() == 0) return 0.0;
  return (hi - lo).norm();
}

}  // namespace flexi
