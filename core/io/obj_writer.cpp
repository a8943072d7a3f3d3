#include "core/io/obj_writer.h"

#include <cstdio>
#include <memory>

namespace flexi {

Status writeObj(const Mesh& mesh, const std::string& path) {
  FLEXI_RETURN_IF_ERROR(validateMesh(mesh));
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(path.c_str(), "wb"), &std::fclose);
  if (!f) return ioError(path + ": cannot open for writing");
  std::fprintf(f.get(), "# written by flexistickers\n");
  for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v)
    std::fprintf(f.get(), "v %.17g %.17g %.17g\n", mesh.positions(v, 0), mesh.positions(v, 1), mesh.positions(v, 2));
  const bool uv = mesh.hasUVs(), nrm = mesh.hasNormals();
  if (uv)
    for (Eigen::Index i = 0; i < mesh.uvs.rows(); ++i)
      std::fprintf(f.get(), "vt %.17g %.17g\n", mesh.uvs(i, 0), 1.0 - mesh.uvs(i, 1));
  if (nrm)
    for (Eigen::Index i = 0; i < mesh.normals.rows(); ++i)
      std::fprintf(f.get(), "vn %.17g %.17g %.17g\n", mesh.normals(i, 0), mesh.normals(i, 1), mesh.normals(i, 2));
  for (Eigen::Index t = 0; t < mesh.faces.rows(); ++t) {
    std::fputc('f', f.get());
    for (int k = 0; k < 3; ++k) {
      std::fprintf(f.get(), " %d", mesh.faces(t, k) + 1);
      if (uv && nrm)
        std::fprintf(f.get(), "/%d/%d", mesh.face_uvs(t, k) + 1, mesh.face_normals(t, k) + 1);
      else if (uv)
        std::fprintf(f.get(), "/%d", mesh.face_uvs(t, k) + 1);
      else if (nrm)
        std::fprintf(f.get(), "//%d", mesh.face_normals(t, k) + 1);
    }
    std::fputc('\n', f.get());
  }
  if (std::ferror(f.get())) return ioError(path + ": write failed");
  return Status::ok();
}

}  // namespace flexi
