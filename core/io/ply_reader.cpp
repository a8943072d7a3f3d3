#include "core/io/ply_reader.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstring>
#include <optional>
#include <vector>

#include "core/io/polygon_triangulation.h"
#include "core/io/text_scanner.h"

namespace flexi {

namespace {

using namespace io_detail;

constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();

enum class PlyType : uint8_t { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

size_t sizeOf(PlyType t) {
  static constexpr size_t kSizes[] = {1, 1, 2, 2, 4, 4, 4, 8};
  return kSizes[static_cast<int>(t)];
}
bool isInteger(PlyType t) { return t < PlyType::kFloat32; }

std::optional<PlyType> typeFromName(std::string_view name) {
  static constexpr std::pair<std::string_view, PlyType> kNames[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUint8},
      {"uint8", PlyType::kUint8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUint16},  {"uint16", PlyType::kUint16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUint32},     {"uint32", PlyType::kUint32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [n, t] : kNames)
    if (n == name) return t;
  return std::nullopt;
}

// What a property is used for; the coordinates come first so they index a row directly.
enum Role : int8_t { kSkip = -1, kX, kY, kZ, kNx, kNy, kNz, kU, kV, kFaceIndices };

struct Property {
  std::string name;
  PlyType type = PlyType::kFloat32;  // of the values (the items, for a list)
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;
  Role role = kSkip;
};

struct Element {
  std::string name;
  int64_t count = 0;
  std::vector<Property> properties;
};

enum class Format { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct Header {
  Format format = Format::kAscii;
  std::vector<Element> elements;
  size_t body_offset = 0;
  int vertex_element = -1, face_element = -1;
  bool has_normals = false, has_uvs = false;
};

enum class ReadResult { kOk, kEnd, kBad };

// Binary body: values of any type, in the file's byte order.
class BinarySource {
 public:
  BinarySource(std::string_view bytes, size_t offset, bool big_endian, const std::string& name)
      : begin_(bytes.data()),
        p_(bytes.data() + offset),
        end_(bytes.data() + bytes.size()),
        name_(name),
        swap_(big_endian != (std::endian::native == std::endian::big)) {}

  ReadResult read(PlyType type, double* out) {
    const size_t n = sizeOf(type);
    if (static_cast<size_t>(end_ - p_) < n) return ReadResult::kEnd;
    unsigned char b[8];
    std::memcpy(b, p_, n);
    if (swap_) std::reverse(b, b + n);
    p_ += n;
    switch (type) {
      case PlyType::kInt8:
        return store<int8_t>(b, out);
      case PlyType::kUint8:
        return store<uint8_t>(b, out);
      case PlyType::kInt16:
        return store<int16_t>(b, out);
      case PlyType::kUint16:
        return store<uint16_t>(b, out);
      case PlyType::kInt32:
        return store<int32_t>(b, out);
      case PlyType::kUint32:
        return store<uint32_t>(b, out);
      case PlyType::kFloat32:
        return store<float>(b, out);
      case PlyType::kFloat64:
        return store<double>(b, out);
    }
    return ReadResult::kBad;
  }
  ReadResult skip(PlyType type, int64_t count) {
    const uint64_t n = static_cast<uint64_t>(count) * sizeOf(type);  // count < 2^32, no overflow
    if (static_cast<uint64_t>(end_ - p_) < n) return ReadResult::kEnd;
    p_ += n;
    return ReadResult::kOk;
  }
  std::string_view lastToken() const { return {}; }
  Status fail(const std::string& what) const {
    return parseError(name_ + ": " + what + " (byte offset " + std::to_string(p_ - begin_) + ")");
  }

 private:
  template <typename T>
  static ReadResult store(const unsigned char* b, double* out) {
    T v;
    std::memcpy(&v, b, sizeof v);
    *out = static_cast<double>(v);
    return ReadResult::kOk;
  }
  const char* begin_;
  const char* p_;
  const char* end_;
  const std::string& name_;
  bool swap_;
};

// ASCII body: whitespace-separated numbers; line numbers for messages.
class AsciiSource {
 public:
  AsciiSource(std::string_view bytes, size_t offset, int64_t first_line, const std::string& name)
      : p_(bytes.data() + offset),
        end_(bytes.data() + bytes.size()),
        line_(first_line),
        token_line_(first_line),
        name_(name) {}

  ReadResult read(PlyType type, double* out) {
    while (p_ != end_ && (isBlank(*p_) || *p_ == '\n')) {
      if (*p_ == '\n') ++line_;
      ++p_;
    }
    if (p_ == end_) {
      line_ = token_line_;  // report the last line with data, not the one after the final newline
      return ReadResult::kEnd;
    }
    token_line_ = line_;
    const char* e = p_;
    while (e != end_ && !isBlank(*e) && *e != '\n') ++e;
    token_ = std::string_view(p_, static_cast<size_t>(e - p_));
    p_ = e;
    if (!parseDouble(token_, out)) return ReadResult::kBad;
    if (isInteger(type) && *out != std::floor(*out)) return ReadResult::kBad;
    return ReadResult::kOk;
  }
  ReadResult skip(PlyType type, int64_t count) {
    double unused;
    for (int64_t i = 0; i < count; ++i)
      if (const ReadResult r = read(type, &unused); r != ReadResult::kOk) return r;
    return ReadResult::kOk;
  }
  std::string_view lastToken() const { return token_; }
  Status fail(const std::string& what) const { return parseError(name_ + ":" + std::to_string(line_) + ": " + what); }

 private:
  const char* p_;
  const char* end_;
  int64_t line_;
  int64_t token_line_;
  const std::string& name_;
  std::string_view token_;
};

class PlyParser {
 public:
  PlyParser(std::string_view bytes, std::string_view name, const MeshReadOptions& options)
      : bytes_(bytes), name_(name), options_(options) {}
  Expected<Mesh> parse();

 private:
  Status headerError(int64_t line, const std::string& what) const {
    return parseError(name_ + ":" + std::to_string(line) + ": " + what);
  }
  Status parseHeader();
  Status checkHeader() const;
  template <typename Source>
  Status readBody(Source& source);
  template <typename Source>
  Status readFaceList(Source& source, const Property& property, int64_t face);
  Expected<Mesh> buildMesh();

  std::string_view bytes_;
  std::string name_;
  MeshReadOptions options_;
  Header header_;
  int64_t body_line_ = 1;  // line number at the start of an ascii body

  int64_t num_vertices_ = 0;
  Mesh mesh_;                           // positions, normals and UVs are read in place
  std::vector<int32_t> corners_;        // vertex indices of all faces, concatenated
  std::vector<int32_t> polygon_sizes_;  // corners per face, only filled once a face is no triangle
  bool all_triangles_ = true;
};

Status PlyParser::parseHeader() {
  const char* const begin = bytes_.data();
  const char* const end = begin + bytes_.size();
  const char* p = begin;
  int64_t line = 0;
  bool have_format = false;
  while (true) {
    ++line;
    const char* eol = static_cast<const char*>(std::memchr(p, '\n', static_cast<size_t>(end - p)));
    if (eol == nullptr) return headerError(line, "the header has no end_header line");
    const char* content_end = eol > p && eol[-1] == '\r' ? eol - 1 : eol;
    std::vector<std::string_view> words;
    for (const char* t = skipBlanks(p, content_end); t != content_end; t = skipBlanks(t, content_end)) {
      const char* te = skipToken(t, content_end);
      words.emplace_back(t, static_cast<size_t>(te - t));
      t = te;
    }
    p = eol + 1;
    if (line == 1) {
      if (words.size() != 1 || words[0] != "ply") return headerError(1, "not a PLY file (no 'ply' magic line)");
      continue;
    }
    if (words.empty() || words[0] == "comment" || words[0] == "obj_info") continue;
    if (words[0] == "end_header") break;
    if (words[0] == "format") {
      if (words.size() != 3) return headerError(line, "expected 'format <type> 1.0'");
      if (words[1] == "ascii")
        header_.format = Format::kAscii;
      else if (words[1] == "binary_little_endian")
        header_.format = Format::kBinaryLittleEndian;
      else if (words[1] == "binary_big_endian")
        header_.format = Format::kBinaryBigEndian;
      else
        return headerError(line, "unknown format " + quoted(words[1]));
      if (words[2] != "1.0") return headerError(line, "unsupported format version " + quoted(words[2]));
      have_format = true;
    } else if (words[0] == "element") {
      if (words.size() != 3) return headerError(line, "expected 'element <name> <count>'");
      Element element;
      element.name = words[1];
      if (!parseInt64(words[2], &element.count) || element.count < 0)
        return headerError(line, "element count " + quoted(words[2]) + " is not a valid count");
      header_.elements.push_back(std::move(element));
    } else if (words[0] == "property") {
      if (header_.elements.empty()) return headerError(line, "property before any element");
      Property property;
      const bool is_list = words.size() >= 2 && words[1] == "list";
      if (words.size() != (is_list ? 5u : 3u))
        return headerError(line, is_list ? "expected 'property list <count type> <item type> <name>'"
                                         : "expected 'property <type> <name>'");
      property.is_list = is_list;
      const auto type = typeFromName(words[is_list ? 3 : 1]);
      if (!type) return headerError(line, "unknown property type " + quoted(words[is_list ? 3 : 1]));
      property.type = *type;
      if (is_list) {
        const auto count_type = typeFromName(words[2]);
        if (!count_type) return headerError(line, "unknown property type " + quoted(words[2]));
        if (!isInteger(*count_type))
          return headerError(line, "list count type " + quoted(words[2]) + " is not an integer type");
        property.count_type = *count_type;
      }
      property.name = words[is_list ? 4 : 2];
      header_.elements.back().properties.push_back(std::move(property));
    } else {
      return headerError(line, "unknown header keyword " + quoted(words[0]));
    }
  }
  if (!have_format) return headerError(line, "the header has no format line");
  header_.body_offset = static_cast<size_t>(p - begin);
  body_line_ = line + 1;

  // Assign roles.
  for (int e = 0; e < static_cast<int>(header_.elements.size()); ++e) {
    Element& element = header_.elements[static_cast<size_t>(e)];
    auto find = [&](std::string_view n) -> Property* {
      for (Property& property : element.properties)
        if (property.name == n && !property.is_list && property.role == kSkip) return &property;
      return nullptr;
    };
    if (element.name == "vertex" && header_.vertex_element < 0) {
      header_.vertex_element = e;
      Property* xyz[3] = {find("x"), find("y"), find("z")};
      for (int k = 0; k < 3; ++k) {
        if (xyz[k] == nullptr)
          return parseError(name_ + ": element 'vertex' has no scalar property '" + "xyz"[k] + "'");
        xyz[k]->role = static_cast<Role>(kX + k);
      }
      Property* n[3] = {find("nx"), find("ny"), find("nz")};
      if (n[0] && n[1] && n[2]) {
        for (int k = 0; k < 3; ++k) n[k]->role = static_cast<Role>(kNx + k);
        header_.has_normals = true;
      }
      static constexpr std::pair<std::string_view, std::string_view> kUvNames[] = {
          {"s", "t"}, {"u", "v"}, {"texture_u", "texture_v"}, {"texture_s", "texture_t"}};
      for (const auto& [un, vn] : kUvNames) {
        Property* u = find(un);
        Property* v = find(vn);
        if (u && v) {
          u->role = kU;
          v->role = kV;
          header_.has_uvs = true;
          break;
        }
      }
    } else if (element.name == "face" && header_.face_element < 0) {
      header_.face_element = e;
      for (Property& property : element.properties)
        if (property.is_list && (property.name == "vertex_indices" || property.name == "vertex_index")) {
          if (!isInteger(property.type))
            return parseError(name_ + ": face property '" + property.name + "' has a non-integer index type");
          property.role = kFaceIndices;
          break;
        }
    }
  }
  return Status::ok();
}

Status PlyParser::checkHeader() const {
  if (header_.vertex_element < 0) return parseError(name_ + ": the header declares no 'vertex' element");
  if (header_.face_element < 0)
    return parseError(name_ + ": the header declares no 'face' element (a point cloud has no faces)");
  const Element& vertices = header_.elements[static_cast<size_t>(header_.vertex_element)];
  const Element& faces = header_.elements[static_cast<size_t>(header_.face_element)];
  if (std::none_of(faces.properties.begin(), faces.properties.end(),
                   [](const Property& p) { return p.role == kFaceIndices; }))
    return parseError(name_ + ": element 'face' has no list property 'vertex_indices'");
  const int64_t max_vertices = std::min(options_.max_vertices, kInt32Max);
  const int64_t max_faces = std::min(options_.max_faces, kInt32Max);
  if (vertices.count > max_vertices)
    return resourceExhausted(name_ + ": the header declares " + std::to_string(vertices.count) +
                             " vertices, more than the limit of " + std::to_string(max_vertices) +
                             " (MeshReadOptions::max_vertices)");
  if (faces.count > max_faces)
    return resourceExhausted(name_ + ": the header declares " + std::to_string(faces.count) +
                             " faces, more than the limit of " + std::to_string(max_faces) +
                             " (MeshReadOptions::max_faces)");
  if (vertices.count == 0) return parseError(name_ + ": the header declares 0 vertices");
  if (faces.count == 0) return parseError(name_ + ": the header declares 0 faces");

  // The smallest body that could hold the declared elements: binary values take their size, ascii
  // values at least one character and a separator. A face lists at least 3 indices.
  const bool ascii = header_.format == Format::kAscii;
  uint64_t available = bytes_.size() - header_.body_offset + (ascii ? 1 : 0);
  const uint64_t total = bytes_.size() - header_.body_offset;
  for (const Element& element : header_.elements) {
    uint64_t min_size = 0;
    for (const Property& p : element.properties) {
      const uint64_t items = p.role == kFaceIndices ? 3 : 0;
      if (ascii)
        min_size += 2 * (1 + items);
      else
        min_size += p.is_list ? sizeOf(p.count_type) + items * sizeOf(p.type) : sizeOf(p.type);
    }
    if (min_size == 0) continue;
    if (static_cast<uint64_t>(element.count) > available / min_size)
      return parseError(name_ + ": the header declares " + std::to_string(element.count) + " '" + element.name +
                        "' elements, needing at least " + std::to_string(min_size) + " bytes each, but only " +
                        std::to_string(total) + " bytes follow the header");
    available -= static_cast<uint64_t>(element.count) * min_size;
  }
  return Status::ok();
}

template <typename Source>
Status PlyParser::readFaceList(Source& source, const Property& property, int64_t face) {
  auto where = [&] {
    return "face " + std::to_string(face) + " of " +
           std::to_string(header_.elements[static_cast<size_t>(header_.face_element)].count);
  };
  double value;
  ReadResult r = source.read(property.count_type, &value);
  if (r == ReadResult::kEnd) return source.fail("unexpected end of data in " + where());
  if (r == ReadResult::kBad)
    return source.fail("expected an integer, found " + quoted(source.lastToken()) + ", in " + where());
  if (value < 3)
    return source.fail("face " + std::to_string(face) + " has " + std::to_string(static_cast<int64_t>(value)) +
                       " vertices; a face needs at least 3");
  if (value > options_.max_polygon_corners)
    return resourceExhausted(name_ + ": face " + std::to_string(face) + " has " +
                             std::to_string(static_cast<int64_t>(value)) + " vertices, more than the limit of " +
                             std::to_string(options_.max_polygon_corners) + " (MeshReadOptions::max_polygon_corners)");
  const int32_t n = static_cast<int32_t>(value);
  for (int32_t k = 0; k < n; ++k) {
    r = source.read(property.type, &value);
    if (r == ReadResult::kEnd) return source.fail("unexpected end of data in " + where());
    if (r == ReadResult::kBad)
      return source.fail("expected an integer, found " + quoted(source.lastToken()) + ", in " + where());
    if (value < 0 || value >= static_cast<double>(num_vertices_))
      return source.fail("face " + std::to_string(face) + ": vertex index " +
                         std::to_string(static_cast<int64_t>(value)) + " out of range (the file has " +
                         std::to_string(num_vertices_) + " vertices)");
    corners_.push_back(static_cast<int32_t>(value));
  }
  if (n != 3 && all_triangles_) {
    polygon_sizes_.assign(static_cast<size_t>(face), 3);
    all_triangles_ = false;
  }
  if (!all_triangles_) polygon_sizes_.push_back(n);
  return Status::ok();
}

template <typename Source>
Status PlyParser::readBody(Source& source) {
  for (int e = 0; e < static_cast<int>(header_.elements.size()); ++e) {
    const Element& element = header_.elements[static_cast<size_t>(e)];
    if (element.properties.empty()) continue;
    const bool is_vertex = e == header_.vertex_element;
    const bool is_face = e == header_.face_element;
    for (int64_t i = 0; i < element.count; ++i) {
      for (const Property& property : element.properties) {
        if (is_face && property.role == kFaceIndices) {
          FLEXI_RETURN_IF_ERROR(readFaceList(source, property, i));
          continue;
        }
        double value;
        ReadResult r = source.read(property.is_list ? property.count_type : property.type, &value);
        if (r == ReadResult::kOk && property.is_list) {
          if (value < 0) return source.fail("negative list count in " + element.name + " " + std::to_string(i));
          r = source.skip(property.type, static_cast<int64_t>(value));
        }
        if (r == ReadResult::kEnd)
          return source.fail("unexpected end of data in " + element.name + " " + std::to_string(i) + " of " +
                             std::to_string(element.count));
        if (r == ReadResult::kBad)
          return source.fail("expected a number for property '" + property.name + "', found " +
                             quoted(source.lastToken()) + ", in " + element.name + " " + std::to_string(i));
        if (!is_vertex || property.role == kSkip) continue;
        if (property.role <= kZ)
          mesh_.positions(i, property.role) = value;
        else if (property.role <= kNz)
          mesh_.normals(i, property.role - kNx) = value;
        else
          mesh_.uvs(i, property.role - kU) = property.role == kV ? 1.0 - value : value;
      }
    }
  }
  return Status::ok();
}

Expected<Mesh> PlyParser::buildMesh() {
  Mesh& mesh = mesh_;
  if (!mesh.positions.allFinite())
    for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v)
      if (!mesh.positions.row(v).allFinite())
        return parseError(name_ + ": vertex " + std::to_string(v) + " has a non-finite coordinate");

  if (all_triangles_) {
    mesh.faces = Eigen::Map<const Triangles>(corners_.data(), static_cast<Eigen::Index>(corners_.size() / 3), 3);
  } else {
    const int64_t max_faces = std::min(options_.max_faces, kInt32Max);
    std::vector<int32_t> triangles, source_face;
    triangles.reserve(corners_.size());
    std::vector<Eigen::Vector3d> points;
    std::vector<std::array<int32_t, 3>> local;
    const int32_t* c = corners_.data();
    for (size_t f = 0; f < polygon_sizes_.size(); c += polygon_sizes_[f++]) {
      const int32_t n = polygon_sizes_[f];
      if (static_cast<int64_t>(triangles.size() / 3) + n - 2 > max_faces)
        return resourceExhausted(name_ + ": more than " + std::to_string(max_faces) +
                                 " triangles (MeshReadOptions::max_faces)");
      points.clear();
      for (int32_t k = 0; k < n; ++k) points.push_back(mesh.positions.row(c[k]).transpose());
      local.clear();
      const Status s = triangulatePolygon(points, &local);
      if (!s) return parseError(name_ + ": face " + std::to_string(f) + ": " + s.message());
      for (const auto& t : local) {
        for (int32_t k : t) triangles.push_back(c[k]);
        source_face.push_back(static_cast<int32_t>(f));
      }
    }
    const Eigen::Index num_triangles = static_cast<Eigen::Index>(triangles.size() / 3);
    mesh.faces = Eigen::Map<const Triangles>(triangles.data(), num_triangles, 3);
    mesh.source_face = Eigen::Map<const Eigen::VectorXi>(source_face.data(), num_triangles);
  }
  if (header_.has_normals) mesh.face_normals = mesh.faces;
  if (header_.has_uvs) mesh.face_uvs = mesh.faces;
  return std::move(mesh);
}

Expected<Mesh> PlyParser::parse() {
  if (bytes_.empty()) return parseError(name_ + ": empty file");
  FLEXI_RETURN_IF_ERROR(parseHeader());
  FLEXI_RETURN_IF_ERROR(checkHeader());
  num_vertices_ = header_.elements[static_cast<size_t>(header_.vertex_element)].count;
  const int64_t num_faces = header_.elements[static_cast<size_t>(header_.face_element)].count;
  // Every vertex sets x, y, z (and all normal / UV components when present) or the body is cut.
  mesh_.positions.resize(num_vertices_, 3);
  if (header_.has_normals) mesh_.normals.resize(num_vertices_, 3);
  if (header_.has_uvs) mesh_.uvs.resize(num_vertices_, 2);
  corners_.reserve(3 * static_cast<size_t>(num_faces));
  if (header_.format == Format::kAscii) {
    AsciiSource source(bytes_, header_.body_offset, body_line_, name_);
    FLEXI_RETURN_IF_ERROR(readBody(source));
  } else {
    BinarySource source(bytes_, header_.body_offset, header_.format == Format::kBinaryBigEndian, name_);
    FLEXI_RETURN_IF_ERROR(readBody(source));
  }
  return buildMesh();
}

}  // namespace

Expected<Mesh> readPlyFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options) {
  return PlyParser(bytes, name, options).parse();
}

}  // namespace flexi
