#include "core/export/export_input.h"

#include <cstdint>
#include <limits>

namespace flexi {

Status checkTexturedMeshInput(const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs) {
  if (mesh.faces.rows() == 0) return invalidArgument("cannot export an empty mesh (it has no faces)");
  if (const Status s = validateMesh(mesh); !s.isOk()) return {s.code(), "mesh to export: " + s.message()};
  if (mesh.hasNormals())
    for (Eigen::Index i = 0; i < mesh.normals.rows(); ++i)
      if (!mesh.normals.row(i).allFinite())
        return invalidArgument("mesh to export: normal " + std::to_string(i) + " is not finite");
  const Eigen::Index num_faces = mesh.faces.rows();
  if (3 * static_cast<int64_t>(num_faces) > std::numeric_limits<int32_t>::max())
    return resourceExhausted("cannot export " + std::to_string(num_faces) + " faces (more than 2^31 - 1 corners)");
  if (face_uvs.rows() != num_faces)
    return invalidArgument("atlas face_uvs has " + std::to_string(face_uvs.rows()) + " rows but the mesh has " +
                           std::to_string(num_faces) + " faces");
  if (uvs.rows() == 0) return invalidArgument("atlas uvs is empty");
  for (Eigen::Index f = 0; f < num_faces; ++f)
    for (int k = 0; k < 3; ++k)
      if (face_uvs(f, k) < 0 || face_uvs(f, k) >= uvs.rows())
        return invalidArgument("atlas face_uvs(" + std::to_string(f) + ", " + std::to_string(k) +
                               ") = " + std::to_string(face_uvs(f, k)) + " is out of range (" +
                               std::to_string(uvs.rows()) + " UVs)");
  for (Eigen::Index i = 0; i < uvs.rows(); ++i)
    if (!uvs.row(i).allFinite()) return invalidArgument("atlas UV " + std::to_string(i) + " is not finite");
  return Status::ok();
}

}  // namespace flexi
