#include "core/io/obj_reader.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <vector>

#include "core/io/polygon_triangulation.h"
#include "core/io/text_scanner.h"

namespace flexi {

namespace {

using namespace io_detail;

constexpr int32_t kNone = -1;
constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();

struct Corner {
  int32_t v, vt, vn;
};

// How one kind of numeric statement is named in messages.
struct NumberStatement {
  const char* statement;  // "vertex"
  const char* item;       // "vertex coordinate"
  const char* items;      // "coordinates"
};
constexpr NumberStatement kVertex{"vertex", "vertex coordinate", "coordinates"};
constexpr NumberStatement kTexCoord{"texture coordinate", "texture coordinate", "values"};
constexpr NumberStatement kNormal{"normal", "normal component", "components"};

class ObjParser {
 public:
  ObjParser(std::string_view name, const MeshReadOptions& options)
      : name_(name),
        options_(options),
        max_vertices_(std::min(options.max_vertices, kInt32Max)),
        max_faces_(std::min(options.max_faces, kInt32Max)) {}

  Status parse(std::string_view text);
  Mesh buildMesh() const;
  const std::vector<std::string>& materialLibraries() const { return mtllibs_; }
  const std::string& firstMaterial() const { return first_material_; }

 private:
  Status error(const std::string& what) const { return parseError(name_ + ":" + std::to_string(line_) + ": " + what); }
  Status limitError(const std::string& what) const {
    return resourceExhausted(name_ + ":" + std::to_string(line_) + ": " + what);
  }
  Status parseLine(const char* p, const char* end);
  Status parseNumbers(const char* p, const char* end, const NumberStatement& kind, int required, int optional,
                      double* out);
  Status parseFace(const char* p, const char* end);
  Status parseIndex(const char*& q, const char* token_end, std::string_view token, size_t count, const char* kind,
                    const char* plural, int32_t* out) const;
  Status addPolygon();
  void addCorner(const Corner& c);
  void reserve(std::string_view text);

  std::string name_;
  MeshReadOptions options_;
  int64_t max_vertices_, max_faces_;
  int64_t line_ = 0;  // first physical line of the statement being parsed

  std::vector<double> positions_, uvs_, normals_;  // flat, 3 / 2 / 3 per entry
  // Per triangle corner: vertex, UV and normal index (kNone when absent). The UV and normal
  // tables start with the first corner that has one; earlier corners are backfilled.
  std::vector<int32_t> face_v_, face_vt_, face_vn_;
  // Per triangle: its OBJ face. Starts at the first polygon; earlier triangles are their own faces.
  std::vector<int32_t> source_face_;
  int32_t num_polygons_ = 0;
  bool all_triangles_ = true;
  bool uv_present_ = false, uv_missing_ = false, normal_present_ = false, normal_missing_ = false;
  std::vector<std::string> mtllibs_;
  std::string first_material_;

  // Scratch for the polygon being parsed.
  std::vector<Corner> polygon_;
  std::vector<Eigen::Vector3d> polygon_points_;
  std::vector<std::array<int32_t, 3>> polygon_triangles_;
};

// One quick pass counting statements by their first word, so the tables never reallocate (with
// 1M faces, reallocation copies and fresh page faults cost more than the parsing).
void ObjParser::reserve(std::string_view text) {
  size_t v = 0, vt = 0, vn = 0, triangles = 0;
  for (const char *p = text.data(), *end = p + text.size(); p < end;) {
    p = skipBlanks(p, end);
    const char* eol = static_cast<const char*>(std::memchr(p, '\n', static_cast<size_t>(end - p)));
    if (eol == nullptr) eol = end;
    if (eol - p > 2 && isBlank(p[1])) {
      v += *p == 'v';
      if (*p == 'f') {  // a polygon of n corners becomes n - 2 triangles
        size_t corners = 0;
        for (const char* q = p + 1; q + 1 < eol; ++q) corners += isBlank(q[0]) && !isBlank(q[1]);
        triangles += corners > 2 ? corners - 2 : 0;
      }
    } else if (eol - p > 3 && p[0] == 'v' && isBlank(p[2])) {
      vt += p[1] == 't';
      vn += p[1] == 'n';
    }
    p = eol == end ? end : eol + 1;
  }
  positions_.reserve(3 * std::min<size_t>(v, static_cast<size_t>(max_vertices_)));
  uvs_.reserve(2 * std::min<size_t>(vt, static_cast<size_t>(max_vertices_)));
  normals_.reserve(3 * std::min<size_t>(vn, static_cast<size_t>(max_vertices_)));
  face_v_.reserve(3 * std::min<size_t>(triangles, static_cast<size_t>(max_faces_)));
}

Status ObjParser::parse(std::string_view text) {
  reserve(text);
  const char* p = text.data();
  const char* const end = p + text.size();
  int64_t line = 0;
  std::string joined;
  // One physical line [p, content_end); returns where the next one starts.
  auto lineEnd = [&](const char* from, const char** content_end) {
    const char* eol = static_cast<const char*>(std::memchr(from, '\n', static_cast<size_t>(end - from)));
    if (eol == nullptr) eol = end;
    const char* ce = eol;
    if (ce > from && ce[-1] == '\r') --ce;
    *content_end = ce;
    return eol == end ? end : eol + 1;
  };
  while (p < end) {
    line_ = ++line;
    const char* content_end;
    const char* next = lineEnd(p, &content_end);
    if (content_end > p && content_end[-1] == '\\') {
      // Continuation: join with the following lines, each backslash-newline becoming a space.
      joined.assign(p, content_end - 1);
      while (next < end) {
        const char* q = next;
        next = lineEnd(q, &content_end);
        ++line;
        const bool more = content_end > q && content_end[-1] == '\\';
        joined += ' ';
        joined.append(q, more ? content_end - 1 : content_end);
        if (!more) break;
      }
      FLEXI_RETURN_IF_ERROR(parseLine(joined.data(), joined.data() + joined.size()));
    } else {
      FLEXI_RETURN_IF_ERROR(parseLine(p, content_end));
    }
    p = next;
  }
  if (face_v_.empty())
    return parseError(name_ + ": no faces (the file has " + std::to_string(positions_.size() / 3) + " vertices)");
  return Status::ok();
}

Status ObjParser::parseLine(const char* p, const char* end) {
  p = skipBlanks(p, end);
  if (p == end || *p == '#') return Status::ok();
  const char* key_end = skipToken(p, end);
  const std::string_view key(p, static_cast<size_t>(key_end - p));
  // Data statements may carry a trailing comment.
  auto dataEnd = [&] {
    const void* hash = std::memchr(key_end, '#', static_cast<size_t>(end - key_end));
    return hash ? static_cast<const char*>(hash) : end;
  };
  if (key == "v") {
    if (static_cast<int64_t>(positions_.size() / 3) >= max_vertices_)
      return limitError("more than " + std::to_string(max_vertices_) + " vertices (MeshReadOptions::max_vertices)");
    double xyz[3];
    FLEXI_RETURN_IF_ERROR(parseNumbers(key_end, dataEnd(), kVertex, 3, 0, xyz));
    positions_.insert(positions_.end(), xyz, xyz + 3);
  } else if (key == "vt") {
    if (static_cast<int64_t>(uvs_.size() / 2) >= kInt32Max) return limitError("too many texture coordinates");
    double uv[2] = {0.0, 0.0};
    FLEXI_RETURN_IF_ERROR(parseNumbers(key_end, dataEnd(), kTexCoord, 1, 1, uv));
    uvs_.push_back(uv[0]);
    uvs_.push_back(1.0 - uv[1]);
  } else if (key == "vn") {
    if (static_cast<int64_t>(normals_.size() / 3) >= kInt32Max) return limitError("too many normals");
    double n[3];
    FLEXI_RETURN_IF_ERROR(parseNumbers(key_end, dataEnd(), kNormal, 3, 0, n));
    normals_.insert(normals_.end(), n, n + 3);
  } else if (key == "f") {
    return parseFace(key_end, dataEnd());
  } else if (key == "mtllib") {
    const char* b = skipBlanks(key_end, end);
    const char* e = end;
    while (e > b && isBlank(e[-1])) --e;
    if (b == e) return Status::ok();
    // The whole rest (names may contain spaces), then each word (several libraries on one line).
    mtllibs_.emplace_back(b, e);
    for (const char* t = b; t != e; t = skipBlanks(t, e)) {
      const char* te = skipToken(t, e);
      if (t != b || te != e) mtllibs_.emplace_back(t, te);
      t = te;
    }
  } else if (key == "usemtl" && first_material_.empty()) {
    const char* b = skipBlanks(key_end, end);
    const char* e = end;
    while (e > b && isBlank(e[-1])) --e;
    first_material_.assign(b, e);
  }
  return Status::ok();
}

Status ObjParser::parseNumbers(const char* p, const char* end, const NumberStatement& kind, int required, int optional,
                               double* out) {
  for (int i = 0; i < required + optional; ++i) {
    p = skipBlanks(p, end);
    if (p == end) {
      if (i >= required) return Status::ok();
      return error(std::string(kind.statement) + " needs " + (optional ? "at least " : "") + std::to_string(required) +
                   " " + kind.items + ", found " + std::to_string(i));
    }
    const char* token_end = skipToken(p, end);
    const std::string_view token(p, static_cast<size_t>(token_end - p));
    if (!parseDouble(token, &out[i])) return error(std::string(kind.item) + " " + quoted(token) + " is not a number");
    if (!std::isfinite(out[i])) return error(std::string(kind.item) + " " + quoted(token) + " is not a finite number");
    p = token_end;
  }
  return Status::ok();
}

Status ObjParser::parseIndex(const char*& q, const char* token_end, std::string_view token, size_t count,
                             const char* kind, const char* plural, int32_t* out) const {
  int64_t raw = 0;
  const auto [ptr, ec] = std::from_chars(q, token_end, raw);
  if (ec != std::errc() || ptr == q) return error("face corner " + quoted(token) + " is not a valid vertex reference");
  q = ptr;
  if (raw == 0) return error(std::string(kind) + " 0 is invalid (OBJ indices start at 1)");
  const int64_t n = static_cast<int64_t>(count);
  const int64_t index = raw > 0 ? raw - 1 : n + raw;
  if (index < 0 || index >= n)
    return error(std::string(kind) + " " + std::to_string(raw) + " out of range (file has " + std::to_string(n) + " " +
                 plural + " so far)");
  *out = static_cast<int32_t>(index);
  return Status::ok();
}

Status ObjParser::parseFace(const char* p, const char* end) {
  polygon_.clear();
  for (p = skipBlanks(p, end); p != end; p = skipBlanks(p, end)) {
    const char* token_end = skipToken(p, end);
    const std::string_view token(p, static_cast<size_t>(token_end - p));
    Corner c{kNone, kNone, kNone};
    const char* q = p;
    FLEXI_RETURN_IF_ERROR(parseIndex(q, token_end, token, positions_.size() / 3, "face index", "vertices", &c.v));
    if (q != token_end && *q == '/') {
      ++q;
      if (q != token_end && *q != '/')
        FLEXI_RETURN_IF_ERROR(
            parseIndex(q, token_end, token, uvs_.size() / 2, "texture coordinate index", "texture coordinates", &c.vt));
      if (q != token_end && *q == '/') {
        ++q;
        FLEXI_RETURN_IF_ERROR(parseIndex(q, token_end, token, normals_.size() / 3, "normal index", "normals", &c.vn));
      }
    }
    if (q != token_end) return error("face corner " + quoted(token) + " is not a valid vertex reference");
    if (static_cast<int64_t>(polygon_.size()) >= options_.max_polygon_corners)
      return limitError("face has more than " + std::to_string(options_.max_polygon_corners) +
                        " vertices (MeshReadOptions::max_polygon_corners)");
    polygon_.push_back(c);
    p = token_end;
  }
  return addPolygon();
}

void ObjParser::addCorner(const Corner& c) {
  if (c.vt != kNone && !uv_present_) {
    face_vt_.reserve(face_v_.capacity());
    face_vt_.assign(face_v_.size(), kNone);
    uv_present_ = true;
  }
  if (c.vn != kNone && !normal_present_) {
    face_vn_.reserve(face_v_.capacity());
    face_vn_.assign(face_v_.size(), kNone);
    normal_present_ = true;
  }
  uv_missing_ |= c.vt == kNone;
  normal_missing_ |= c.vn == kNone;
  face_v_.push_back(c.v);
  if (uv_present_) face_vt_.push_back(c.vt);
  if (normal_present_) face_vn_.push_back(c.vn);
}

Status ObjParser::addPolygon() {
  const size_t n = polygon_.size();
  if (n < 3) return error("face needs at least 3 vertices, found " + std::to_string(n));
  const size_t num_triangles = face_v_.size() / 3;
  if (static_cast<int64_t>(num_triangles + n - 2) > max_faces_)
    return limitError("more than " + std::to_string(max_faces_) + " triangles (MeshReadOptions::max_faces)");
  if (n == 3) {
    for (const Corner& c : polygon_) addCorner(c);
    if (!all_triangles_) source_face_.push_back(num_polygons_);
  } else {
    polygon_points_.clear();
    for (const Corner& c : polygon_) {
      const double* x = &positions_[3 * static_cast<size_t>(c.v)];
      polygon_points_.emplace_back(x[0], x[1], x[2]);
    }
    polygon_triangles_.clear();
    const Status s = triangulatePolygon(polygon_points_, &polygon_triangles_);
    if (!s) return error("face: " + s.message());
    if (all_triangles_) {  // so far every face was one triangle
      source_face_.resize(num_triangles);
      std::iota(source_face_.begin(), source_face_.end(), 0);
      all_triangles_ = false;
    }
    for (const auto& t : polygon_triangles_) {
      for (int32_t k : t) addCorner(polygon_[static_cast<size_t>(k)]);
      source_face_.push_back(num_polygons_);
    }
  }
  ++num_polygons_;
  return Status::ok();
}

Mesh ObjParser::buildMesh() const {
  Mesh mesh;
  const Eigen::Index num_vertices = static_cast<Eigen::Index>(positions_.size() / 3);
  const Eigen::Index num_faces = static_cast<Eigen::Index>(face_v_.size() / 3);
  mesh.positions = Eigen::Map<const Positions>(positions_.data(), num_vertices, 3);
  mesh.faces = Eigen::Map<const Triangles>(face_v_.data(), num_faces, 3);
  if (uv_present_) {
    const int32_t num_uvs = static_cast<int32_t>(uvs_.size() / 2);
    mesh.uvs.resize(num_uvs + (uv_missing_ ? 1 : 0), 2);
    mesh.uvs.topRows(num_uvs) = Eigen::Map<const TexCoords>(uvs_.data(), num_uvs, 2);
    if (uv_missing_) mesh.uvs.row(num_uvs).setZero();
    mesh.face_uvs = Eigen::Map<const Triangles>(face_vt_.data(), num_faces, 3);
    if (uv_missing_) mesh.face_uvs = (mesh.face_uvs.array() == kNone).select(num_uvs, mesh.face_uvs);
  }
  if (normal_present_ && !normal_missing_) {
    mesh.normals = Eigen::Map<const Normals>(normals_.data(), static_cast<Eigen::Index>(normals_.size() / 3), 3);
    mesh.face_normals = Eigen::Map<const Triangles>(face_vn_.data(), num_faces, 3);
  }
  if (!all_triangles_) mesh.source_face = Eigen::Map<const Eigen::VectorXi>(source_face_.data(), num_faces);
  return mesh;
}

// Splits "map_Kd [-options args] file name.png" into the file name.
std::string mapFileName(const char* p, const char* end) {
  static const std::pair<std::string_view, int> kOptions[] = {
      {"-blendu", 1}, {"-blendv", 1}, {"-bm", 1}, {"-boost", 1}, {"-cc", 1},     {"-clamp", 1}, {"-imfchan", 1},
      {"-mm", 2},     {"-o", 3},      {"-s", 3},  {"-t", 3},     {"-texres", 1}, {"-type", 1}};
  p = skipBlanks(p, end);
  while (p != end && *p == '-') {
    const char* te = skipToken(p, end);
    const std::string_view option(p, static_cast<size_t>(te - p));
    const auto* it =
        std::find_if(std::begin(kOptions), std::end(kOptions), [&](const auto& o) { return o.first == option; });
    if (it == std::end(kOptions)) break;
    p = skipBlanks(te, end);
    // -o/-s/-t take one to three numbers; the others a fixed count of words.
    const bool numeric = it->second == 3;
    for (int i = 0; i < it->second && p != end; ++i) {
      const char* ae = skipToken(p, end);
      double unused;
      if (numeric && i > 0 && !parseDouble(std::string_view(p, static_cast<size_t>(ae - p)), &unused)) break;
      p = skipBlanks(ae, end);
    }
  }
  while (end > p && isBlank(end[-1])) --end;
  std::string name(p, end);
  std::replace(name.begin(), name.end(), '\\', '/');
  return name;
}

// map_Kd of `material` (or the first map_Kd) in the first library in `libraries` that exists, as
// a path resolved against that library's directory; empty when there is none.
std::string findDiffuseTexture(const std::filesystem::path& base_dir, const std::vector<std::string>& libraries,
                               const std::string& material) {
  for (const std::string& library : libraries) {
    const std::filesystem::path path = base_dir / library;
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) continue;
    std::ifstream in(path, std::ios::binary);
    if (!in) continue;
    std::string first_map, material_map, current, line;
    while (std::getline(in, line)) {
      const char* p = skipBlanks(line.data(), line.data() + line.size());
      const char* end = line.data() + line.size();
      const char* key_end = skipToken(p, end);
      const std::string_view key(p, static_cast<size_t>(key_end - p));
      if (key == "newmtl") {
        const char* b = skipBlanks(key_end, end);
        while (end > b && isBlank(end[-1])) --end;
        current.assign(b, end);
      } else if (key == "map_Kd") {
        const std::string file = mapFileName(key_end, end);
        if (file.empty()) continue;
        if (first_map.empty()) first_map = file;
        if (material_map.empty() && current == material) material_map = file;
      }
    }
    const std::string& map = material_map.empty() ? first_map : material_map;
    if (map.empty()) return {};
    return (path.parent_path() / map).lexically_normal().string();
  }
  return {};
}

}  // namespace

Expected<Mesh> readObjFromMemory(std::string_view text, std::string_view name, const MeshReadOptions& options,
                                 const std::string& base_dir) {
  ObjParser parser(name, options);
  FLEXI_RETURN_IF_ERROR(parser.parse(text));
  Mesh mesh = parser.buildMesh();
  if (!base_dir.empty() && !parser.materialLibraries().empty())
    mesh.texture_path = findDiffuseTexture(base_dir, parser.materialLibraries(), parser.firstMaterial());
  return mesh;
}

}  // namespace flexi
