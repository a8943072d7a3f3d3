#include "core/export/textured_obj_writer.h"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "core/export/export_input.h"
#include "core/mesh/smooth_normals.h"

namespace flexi {

namespace {

using File = std::unique_ptr<FILE, int (*)(FILE*)>;

// Text goes through one buffer flushed in large blocks: fprintf("%.17g") per number is several
// times slower than to_chars and prints digits that are not needed.
class TextOut {
 public:
  TextOut(FILE* f, std::string path) : f_(f), path_(std::move(path)) { buffer_.reserve(kFlushAt + 256); }

  void text(std::string_view s) {
    buffer_.append(s);
    maybeFlush();
  }
  void number(double value) {
    char digits[32];
    const auto result = std::to_chars(digits, digits + sizeof digits, value);  // shortest round trip
    buffer_.append(digits, result.ptr);
  }
  void index(int64_t value) {
    char digits[24];
    const auto result = std::to_chars(digits, digits + sizeof digits, value);
    buffer_.append(digits, result.ptr);
  }
  void endLine() {
    buffer_.push_back('\n');
    maybeFlush();
  }
  Status finish() {
    flush();
    if (failed_ || std::fflush(f_) != 0) return ioError(path_ + ": write failed");
    return Status::ok();
  }

 private:
  static constexpr size_t kFlushAt = 1 << 20;
  void maybeFlush() {
    if (buffer_.size() >= kFlushAt) flush();
  }
  void flush() {
    if (!buffer_.empty() && std::fwrite(buffer_.data(), 1, buffer_.size(), f_) != buffer_.size()) failed_ = true;
    buffer_.clear();
  }

  FILE* f_;
  std::string path_;
  std::string buffer_;
  bool failed_ = false;
};

Expected<File> openForWriting(const std::filesystem::path& path) {
  File f(std::fopen(path.string().c_str(), "wb"), &std::fclose);
  if (!f) return ioError(path.string() + ": cannot open for writing");
  return f;
}

Status closeFile(File f, const std::string& path) {
  if (std::fclose(f.release()) != 0) return ioError(path + ": write failed on close");
  return Status::ok();
}

Status checkObjPath(const std::filesystem::path& path) {
  std::string extension = path.extension().string();
  std::transform(extension.begin(), extension.end(), extension.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (extension != ".obj" || path.stem().empty())
    return invalidArgument("OBJ export path '" + path.string() + "' must name a file ending in .obj");
  return Status::ok();
}

Status checkMaterialName(const std::string& name) {
  const bool ok =
      !name.empty() && std::all_of(name.begin(), name.end(), [](unsigned char c) { return std::isgraph(c) != 0; });
  if (!ok) return invalidArgument("OBJ material name '" + name + "' must be non-empty and printable without blanks");
  return Status::ok();
}

Status writeMtl(const std::filesystem::path& path, const std::string& material, const std::string& texture_file) {
  FLEXI_ASSIGN_OR_RETURN(File f, openForWriting(path));
  TextOut out(f.get(), path.string());
  out.text("# FlexiStickers texture atlas material\nnewmtl ");
  out.text(material);
  // Colour from the texture only: white diffuse factor, no ambient or specular term (illum 1).
  out.text("\nKa 0 0 0\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\nmap_Kd ");
  out.text(texture_file);
  out.endLine();
  FLEXI_RETURN_IF_ERROR(out.finish());
  return closeFile(std::move(f), path.string());
}

Status writeObjText(const std::filesystem::path& path, const Mesh& mesh, const TexCoords& uvs,
                    const Triangles& face_uvs, const std::string& mtl_file, const TexturedObjOptions& options) {
  const Normals* normals = nullptr;
  const Triangles* face_normals = nullptr;
  Normals smooth;
  if (options.normals && mesh.hasNormals()) {
    normals = &mesh.normals;
    face_normals = &mesh.face_normals;
  } else if (options.normals) {
    smooth = smoothVertexNormals(mesh);
    normals = &smooth;
    face_normals = &mesh.faces;  // one smooth normal per position
  }

  FLEXI_ASSIGN_OR_RETURN(File f, openForWriting(path));
  TextOut out(f.get(), path.string());
  out.text("# FlexiStickers textured mesh: ");
  out.index(mesh.positions.rows());
  out.text(" vertices, ");
  out.index(mesh.faces.rows());
  out.text(" triangles\nmtllib ");
  out.text(mtl_file);
  out.endLine();
  for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v) {
    out.text("v");
    for (int k = 0; k < 3; ++k) {
      out.text(" ");
      out.number(mesh.positions(v, k));
    }
    out.endLine();
  }
  for (Eigen::Index t = 0; t < uvs.rows(); ++t) {
    out.text("vt ");
    out.number(uvs(t, 0));
    out.text(" ");
    out.number(1.0 - uvs(t, 1));  // OBJ's v grows upward from the bottom of the image
    out.endLine();
  }
  if (normals != nullptr)
    for (Eigen::Index n = 0; n < normals->rows(); ++n) {
      out.text("vn");
      for (int k = 0; k < 3; ++k) {
        out.text(" ");
        out.number((*normals)(n, k));
      }
      out.endLine();
    }
  out.text("usemtl ");
  out.text(options.material_name);
  out.endLine();
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    out.text("f");
    for (int k = 0; k < 3; ++k) {
      out.text(" ");
      out.index(int64_t{mesh.faces(f, k)} + 1);
      out.text("/");
      out.index(int64_t{face_uvs(f, k)} + 1);
      if (face_normals != nullptr) {
        out.text("/");
        out.index(int64_t{(*face_normals)(f, k)} + 1);
      }
    }
    out.endLine();
  }
  FLEXI_RETURN_IF_ERROR(out.finish());
  return closeFile(std::move(f), path.string());
}

}  // namespace

Status writeTexturedObj(const std::string& obj_path, const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs,
                        const EncodedImage& texture, const TexturedObjOptions& options) {
  const std::filesystem::path path(obj_path);
  FLEXI_RETURN_IF_ERROR(checkObjPath(path));
  FLEXI_RETURN_IF_ERROR(checkMaterialName(options.material_name));
  FLEXI_RETURN_IF_ERROR(checkTexturedMeshInput(mesh, uvs, face_uvs));
  FLEXI_RETURN_IF_ERROR(checkEncodedImage(texture));

  const std::string stem = path.stem().string();
  const std::string texture_file = stem + "." + imageFileExtension(texture);
  const std::string mtl_file = stem + ".mtl";
  const std::filesystem::path texture_path = path.parent_path() / texture_file;

  FLEXI_ASSIGN_OR_RETURN(File image, openForWriting(texture_path));
  if (std::fwrite(texture.bytes.data(), 1, texture.bytes.size(), image.get()) != texture.bytes.size())
    return ioError(texture_path.string() + ": write failed");
  FLEXI_RETURN_IF_ERROR(closeFile(std::move(image), texture_path.string()));
  FLEXI_RETURN_IF_ERROR(writeMtl(path.parent_path() / mtl_file, options.material_name, texture_file));
  return writeObjText(path, mesh, uvs, face_uvs, mtl_file, options);
}

}  // namespace flexi
