#include "server/app/obj_zip.h"

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "core/export/textured_obj_writer.h"
#include "core/texturing/texturing_engine.h"
#include "server/app/zip_writer.h"

namespace flexi::server {

Expected<std::string> texturedObjZip(const Mesh& mesh, const Atlas& atlas, const Image8& image) {
  FLEXI_ASSIGN_OR_RETURN(EncodedImage png, encodeTexture(image));
  static std::atomic<uint64_t> counter{0};
  const std::filesystem::path dir = std::filesystem::temp_directory_path() /
                                    ("flexistickers_obj_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return ioError("OBJ export: cannot create a temporary directory: " + ec.message());
  Status st = writeTexturedObj((dir / "model.obj").string(), mesh, atlas.uvs, atlas.face_uvs, png);
  std::string files[3];
  const char* names[3] = {"model.obj", "model.mtl", "model.png"};
  for (int k = 0; k < 3 && st; ++k) {
    std::ifstream in(dir / names[k], std::ios::binary);
    std::ostringstream text;
    text << in.rdbuf();
    files[k] = text.str();
    if (!in) st = ioError(std::string("OBJ export: cannot read back ") + names[k]);
  }
  std::filesystem::remove_all(dir, ec);
  FLEXI_RETURN_IF_ERROR(st);
  const ZipEntry entries[3] = {{names[0], files[0]}, {names[1], files[1]}, {names[2], files[2]}};
  return writeZip(entries);
}

}  // namespace flexi::server
