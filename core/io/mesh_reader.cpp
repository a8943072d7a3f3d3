#include "core/io/mesh_reader.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <new>
#include <utility>

#include "core/io/draco_reader.h"
#include "core/io/gltf_reader.h"
#include "core/io/obj_reader.h"
#include "core/io/off_reader.h"
#include "core/io/ply_reader.h"

namespace flexi {

namespace {

Expected<Mesh> parse(MeshFormat format, std::string_view bytes, const std::string& name, const MeshReadOptions& options,
                     const std::string& base_dir) {
  switch (format) {
    case MeshFormat::kObj:
      return readObjFromMemory(bytes, name, options, base_dir);
    case MeshFormat::kPly:
      return readPlyFromMemory(bytes, name, options);
    case MeshFormat::kOff:
      return readOffFromMemory(bytes, name, options);
    case MeshFormat::kGltf:
    case MeshFormat::kGlb:
      return readGltfFromMemory(bytes, name, options, base_dir);
    case MeshFormat::kDraco:
      return readDracoFromMemory(bytes, name, options);
    case MeshFormat::kUnknown:
      break;
  }
  return invalidArgument(name + ": unknown mesh format (expected .obj .ply .off .gltf .glb or .drc)");
}

// Parses, validates and turns any escaping exception (allocation failure in a dependency) into a
// Status, so that bad input never crashes the caller.
Expected<Mesh> parseAndValidate(std::string_view bytes, MeshFormat format, const std::string& name,
                                const MeshReadOptions& options, const std::string& base_dir) {
  if (bytes.empty()) return parseError(name + ": the file is empty");
  if (format == MeshFormat::kUnknown) format = meshFormatFromMagic(bytes);
  try {
    FLEXI_ASSIGN_OR_RETURN(Mesh mesh, parse(format, bytes, name, options, base_dir));
    if (const Status s = validateMesh(mesh); !s) return Status(s.code(), name + ": " + s.message());
    return mesh;
  } catch (const std::bad_alloc&) {
    return resourceExhausted(name + ": out of memory while reading the mesh");
  } catch (const std::exception& e) {
    return parseError(name + ": " + e.what());
  }
}

// A file's bytes, memory-mapped when possible: the page cache is used in place, which for a 50 MB
// OBJ saves a copy and a zero-fill that cost more than parsing it. Other files are read.
class MappedFile {
 public:
  static Expected<MappedFile> open(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return ioError(path + ": cannot open file (" + std::strerror(errno) + ")");
    MappedFile file;
    struct stat st;
    Status status;
    if (::fstat(fd, &st) != 0) {
      status = ioError(path + ": cannot stat file (" + std::strerror(errno) + ")");
    } else if (S_ISDIR(st.st_mode)) {
      status = ioError(path + ": is a directory, not a mesh file");
    } else if (S_ISREG(st.st_mode) && st.st_size > 0 &&
               (file.map_ = ::mmap(nullptr, static_cast<size_t>(st.st_size), PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd,
                                   0)) != MAP_FAILED) {
      file.size_ = static_cast<size_t>(st.st_size);
    } else {
      file.map_ = nullptr;
      char buffer[1 << 16];
      ssize_t n;
      while ((n = ::read(fd, buffer, sizeof buffer)) > 0) file.copy_.append(buffer, static_cast<size_t>(n));
      if (n < 0) status = ioError(path + ": read error (" + std::strerror(errno) + ")");
    }
    ::close(fd);
    if (!status) return status;
    return file;
  }
  MappedFile(MappedFile&& other) noexcept
      : map_(std::exchange(other.map_, nullptr)), size_(other.size_), copy_(std::move(other.copy_)) {}
  MappedFile& operator=(MappedFile&&) = delete;
  ~MappedFile() {
    if (map_ != nullptr) ::munmap(map_, size_);
  }
  std::string_view bytes() const { return map_ ? std::string_view(static_cast<const char*>(map_), size_) : copy_; }

 private:
  MappedFile() = default;
  void* map_ = nullptr;
  size_t size_ = 0;
  std::string copy_;
};

}  // namespace

const char* toString(MeshFormat format) {
  switch (format) {
    case MeshFormat::kObj:
      return "obj";
    case MeshFormat::kPly:
      return "ply";
    case MeshFormat::kOff:
      return "off";
    case MeshFormat::kGltf:
      return "gltf";
    case MeshFormat::kGlb:
      return "glb";
    case MeshFormat::kDraco:
      return "drc";
    case MeshFormat::kUnknown:
      break;
  }
  return "unknown";
}

MeshFormat meshFormatFromName(std::string_view name) {
  const size_t slash = name.find_last_of("/\\");
  if (slash != std::string_view::npos) name.remove_prefix(slash + 1);
  if (const size_t dot = name.rfind('.'); dot != std::string_view::npos) name.remove_prefix(dot + 1);
  std::string ext(name);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  for (MeshFormat f :
       {MeshFormat::kObj, MeshFormat::kPly, MeshFormat::kOff, MeshFormat::kGltf, MeshFormat::kGlb, MeshFormat::kDraco})
    if (ext == toString(f)) return f;
  return MeshFormat::kUnknown;
}

MeshFormat meshFormatFromMagic(std::string_view bytes) {
  if (bytes.starts_with("ply\n") || bytes.starts_with("ply\r\n")) return MeshFormat::kPly;
  if (bytes.starts_with("glTF")) return MeshFormat::kGlb;
  if (bytes.starts_with("DRACO")) return MeshFormat::kDraco;
  // [ST][C][N][4][n]OFF as the first word.
  const size_t begin = std::min(bytes.find_first_not_of(" \t\r\n"), bytes.size());
  const size_t end = std::min(bytes.find_first_of(" \t\r\n#", begin), bytes.size());
  const std::string_view word = bytes.substr(begin, end - begin);
  if (word.size() >= 3 && word.size() <= 8 && word.ends_with("OFF") &&
      word.substr(0, word.size() - 3).find_first_not_of("STCN4n") == std::string_view::npos)
    return MeshFormat::kOff;
  return MeshFormat::kUnknown;
}

Expected<Mesh> readMesh(const std::string& path, const MeshReadOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(const MappedFile file, MappedFile::open(path));
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  const std::string base_dir = parent.empty() ? std::string(".") : parent.string();
  return parseAndValidate(file.bytes(), meshFormatFromName(path), path, options, base_dir);
}

Expected<Mesh> readMeshFromMemory(std::string_view bytes, std::string_view format_hint,
                                  const MeshReadOptions& options) {
  const size_t slash = format_hint.find_last_of("/\\");
  const std::string_view file = slash == std::string_view::npos ? format_hint : format_hint.substr(slash + 1);
  const size_t dot = file.rfind('.');
  const std::string name = dot != std::string_view::npos && dot > 0 ? std::string(format_hint) : "<memory>";
  return parseAndValidate(bytes, meshFormatFromName(format_hint), name, options, {});
}

}  // namespace flexi
