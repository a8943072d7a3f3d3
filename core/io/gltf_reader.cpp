#include "core/io/gltf_reader.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/common/json_parse.h"
#include "core/io/draco_reader.h"

namespace flexi {

namespace {

using Json = nlohmann::json;

constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();
constexpr uint32_t kChunkJson = 0x4E4F534A;  // "JSON"
constexpr uint32_t kChunkBin = 0x004E4942;   // "BIN\0"

enum ComponentType : int { kByte = 5120, kUnsignedByte, kShort, kUnsignedShort, kInt, kUnsignedInt, kFloat };
enum Mode : int { kPoints = 0, kTriangles = 4, kTriangleStrip = 5, kTriangleFan = 6 };

uint32_t loadLe32(const char* p) {
  const auto* b = reinterpret_cast<const unsigned char*>(p);
  return uint32_t{b[0]} | uint32_t{b[1]} << 8 | uint32_t{b[2]} << 16 | uint32_t{b[3]} << 24;
}

std::string percentDecode(std::string_view uri) {
  auto hex = [](char c) {
    return std::isdigit(static_cast<unsigned char>(c)) ? c - '0' : (std::tolower(c) - 'a' + 10);
  };
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] == '%' && i + 2 < uri.size() && std::isxdigit(static_cast<unsigned char>(uri[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(uri[i + 2]))) {
      out += static_cast<char>(hex(uri[i + 1]) * 16 + hex(uri[i + 2]));
      i += 2;
    } else {
      out += uri[i];
    }
  }
  return out;
}

// Standard base64 with optional '=' padding; false on any other character.
bool base64Decode(std::string_view in, std::string* out) {
  while (!in.empty() && in.back() == '=') in.remove_suffix(1);
  out->clear();
  out->reserve(in.size() * 3 / 4);
  uint32_t bits = 0;
  int count = 0;
  for (char c : in) {
    int v;
    if (c >= 'A' && c <= 'Z')
      v = c - 'A';
    else if (c >= 'a' && c <= 'z')
      v = c - 'a' + 26;
    else if (c >= '0' && c <= '9')
      v = c - '0' + 52;
    else if (c == '+')
      v = 62;
    else if (c == '/')
      v = 63;
    else
      return false;
    bits = (bits << 6) | static_cast<uint32_t>(v);
    if (++count == 4) {
      out->push_back(static_cast<char>(bits >> 16));
      out->push_back(static_cast<char>(bits >> 8));
      out->push_back(static_cast<char>(bits));
      bits = 0;
      count = 0;
    }
  }
  if (count == 1) return false;
  if (count == 2) out->push_back(static_cast<char>(bits >> 4));
  if (count == 3) {
    out->push_back(static_cast<char>(bits >> 10));
    out->push_back(static_cast<char>(bits >> 2));
  }
  return true;
}

size_t componentSize(int64_t type) {
  switch (type) {
    case kByte:
    case kUnsignedByte:
      return 1;
    case kShort:
    case kUnsignedShort:
      return 2;
    case kInt:
    case kUnsignedInt:
    case kFloat:
      return 4;
    default:
      return 0;
  }
}

// One component as a double, mapped to [-1, 1] / [0, 1] when `normalized` (glTF 2.0 §3.11).
double loadComponent(const char* p, int64_t type, bool normalized) {
  auto as = [p]<typename T>(T v) {
    std::memcpy(&v, p, sizeof v);
    return v;
  };
  switch (type) {
    case kByte:
      return normalized ? std::max(as(int8_t{}) / 127.0, -1.0) : as(int8_t{});
    case kUnsignedByte:
      return normalized ? as(uint8_t{}) / 255.0 : as(uint8_t{});
    case kShort:
      return normalized ? std::max(as(int16_t{}) / 32767.0, -1.0) : as(int16_t{});
    case kUnsignedShort:
      return normalized ? as(uint16_t{}) / 65535.0 : as(uint16_t{});
    case kInt:
      return as(int32_t{});
    case kUnsignedInt:
      return normalized ? as(uint32_t{}) / 4294967295.0 : as(uint32_t{});
    case kFloat:
      return as(float{});
    default:
      return 0.0;
  }
}

int componentsOfType(const std::string& type) {
  static const std::pair<const char*, int> kTypes[] = {{"SCALAR", 1}, {"VEC2", 2}, {"VEC3", 3}, {"VEC4", 4},
                                                       {"MAT2", 4},   {"MAT3", 9}, {"MAT4", 16}};
  for (const auto& [name, n] : kTypes)
    if (type == name) return n;
  return 0;
}

// Member `key` of `o`, or null when `o` is not an object or has no such member.
const Json* child(const Json& o, const char* key) {
  if (!o.is_object()) return nullptr;
  const auto it = o.find(key);
  return it == o.end() ? nullptr : &*it;
}

std::string at(const char* array, int64_t i) { return std::string(array) + "[" + std::to_string(i) + "]"; }

// Geometry of one primitive before transformation, local vertex indices.
struct Primitive {
  std::vector<double> positions, normals, uvs;  // 3 / 3 / 2 per vertex (normals, uvs may be empty)
  std::vector<int64_t> triangles;               // 3 per triangle
};

class GltfParser {
 public:
  GltfParser(std::string_view name, const MeshReadOptions& options, const std::string& base_dir)
      : name_(name),
        base_dir_(base_dir),
        options_(options),
        max_vertices_(std::min(options.max_vertices, kInt32Max)),
        max_faces_(std::min(options.max_faces, kInt32Max)) {}

  Expected<Mesh> parse(std::string_view bytes);

 private:
  Status fail(const std::string& what) const { return parseError(name_ + ": " + what); }
  Status splitGlb(std::string_view bytes, std::string_view* json);

  // Typed JSON members of object `o` at `path`. Absent optional members keep their default.
  Status integer(const Json& o, const char* key, const std::string& path, bool required, int64_t* out) const;
  Status numbers(const Json& o, const char* key, const std::string& path, size_t n, std::vector<double>* out) const;
  Status element(const char* array, int64_t index, const std::string& referrer, const Json** out) const;

  Status buffer(int64_t index, const std::string& referrer, std::string_view* out);
  Status bufferView(int64_t index, const std::string& referrer, std::string_view* bytes, int64_t* stride);
  Status readAccessor(int64_t index, int components, uint64_t max_count, const std::string& referrer,
                      std::vector<double>* out);
  Status readPrimitive(const Json& primitive, int64_t mode, const std::string& path, Primitive* out);
  Status readDracoPrimitive(const Json& primitive, const Json& extension, const std::string& path, Primitive* out);
  Status localTransform(const Json& node, const std::string& path, Eigen::Matrix4d* local) const;
  Status visitNode(int64_t index, const Eigen::Matrix4d& parent, Eigen::Matrix4d* world);
  Status addSceneTree(int64_t root);
  Status addPrimitive(const Json& primitive, const std::string& path, const Eigen::Matrix4d& world);
  Status countVisit();
  void noteTexture(const Json& primitive);

  std::string name_, base_dir_;
  MeshReadOptions options_;
  int64_t max_vertices_, max_faces_;
  uint64_t input_size_ = 0;  // bytes of the glTF / GLB input (not counting external buffers)
  Json root_;
  std::string_view bin_chunk_;
  bool has_bin_chunk_ = false;
  std::vector<std::string> buffer_storage_;
  std::vector<std::string_view> buffers_;
  std::vector<char> buffer_loaded_;

  // Scene walk: per node, the number (from 1) of the last scene that reached it, so that the
  // "reached twice" check needs no per-scene allocation; and the nodes, primitives and scenes
  // visited so far (see countVisit).
  std::vector<uint64_t> node_scene_;
  uint64_t scene_number_ = 0;
  uint64_t visits_ = 0;

  std::vector<double> positions_, normals_, uvs_;  // flat, per vertex
  std::vector<int32_t> faces_;
  bool any_uvs_ = false, all_normals_ = true, texture_chosen_ = false;
  std::string texture_path_;
};

Status GltfParser::splitGlb(std::string_view bytes, std::string_view* json) {
  if (bytes.size() < 20) return fail("GLB file of " + std::to_string(bytes.size()) + " bytes is too short");
  const uint32_t version = loadLe32(bytes.data() + 4);
  if (version != 2) return unimplemented(name_ + ": GLB version " + std::to_string(version) + " is not supported");
  const uint64_t length = loadLe32(bytes.data() + 8);
  if (length > bytes.size() || length < 20)
    return fail("GLB header declares " + std::to_string(length) + " bytes, but the file has " +
                std::to_string(bytes.size()));
  bytes = bytes.substr(0, length);
  for (size_t offset = 12, chunk = 0; offset < bytes.size(); ++chunk) {
    if (bytes.size() - offset < 8) return fail("GLB chunk " + std::to_string(chunk) + " header is truncated");
    const uint64_t chunk_length = loadLe32(bytes.data() + offset);
    const uint32_t type = loadLe32(bytes.data() + offset + 4);
    offset += 8;
    if (chunk_length > bytes.size() - offset)
      return fail("GLB chunk " + std::to_string(chunk) + " of " + std::to_string(chunk_length) +
                  " bytes extends past the end of the file (byte offset " + std::to_string(offset) + ")");
    const std::string_view data = bytes.substr(offset, chunk_length);
    if (chunk == 0 && type != kChunkJson) return fail("the first GLB chunk is not JSON");
    if (chunk == 0) *json = data;
    if (chunk == 1 && type == kChunkBin) {
      bin_chunk_ = data;
      has_bin_chunk_ = true;
    }
    offset += chunk_length;
  }
  return Status::ok();
}

Status GltfParser::integer(const Json& o, const char* key, const std::string& path, bool required, int64_t* out) const {
  const auto it = o.find(key);
  if (it == o.end()) return required ? fail(path + "." + key + " is missing") : Status::ok();
  if (!it->is_number_integer() || (it->is_number_unsigned() && it->get<uint64_t>() > INT64_MAX) ||
      it->get<int64_t>() < 0)
    return fail(path + "." + key + " must be a non-negative integer");
  *out = it->get<int64_t>();
  return Status::ok();
}

Status GltfParser::numbers(const Json& o, const char* key, const std::string& path, size_t n,
                           std::vector<double>* out) const {
  out->clear();
  const auto it = o.find(key);
  if (it == o.end()) return Status::ok();
  if (!it->is_array() || it->size() != n)
    return fail(path + "." + key + " must be an array of " + std::to_string(n) + " numbers");
  for (const Json& v : *it) {
    if (!v.is_number()) return fail(path + "." + key + " must be an array of " + std::to_string(n) + " numbers");
    out->push_back(v.get<double>());
  }
  return Status::ok();
}

Status GltfParser::element(const char* array, int64_t index, const std::string& referrer, const Json** out) const {
  const auto it = root_.find(array);
  const size_t size = it != root_.end() && it->is_array() ? it->size() : 0;
  if (index < 0 || static_cast<uint64_t>(index) >= size)
    return fail(referrer + " refers to " + at(array, index) + ", but the file has " + std::to_string(size));
  *out = &(*it)[static_cast<size_t>(index)];
  if (!(*out)->is_object()) return fail(at(array, index) + " is not an object");
  return Status::ok();
}

Status GltfParser::buffer(int64_t index, const std::string& referrer, std::string_view* out) {
  const Json* b;
  FLEXI_RETURN_IF_ERROR(element("buffers", index, referrer, &b));
  const size_t i = static_cast<size_t>(index);
  if (buffers_.empty()) {
    const size_t n = child(root_, "buffers")->size();
    buffer_storage_.resize(n);
    buffers_.resize(n);
    buffer_loaded_.assign(n, 0);
  }
  if (buffer_loaded_[i]) {
    *out = buffers_[i];
    return Status::ok();
  }
  const std::string path = at("buffers", index);
  int64_t byte_length = 0;
  FLEXI_RETURN_IF_ERROR(integer(*b, "byteLength", path, true, &byte_length));
  const auto uri = b->find("uri");
  std::string_view data;
  if (uri == b->end()) {
    if (index != 0 || !has_bin_chunk_) return fail(path + " has no uri and there is no GLB BIN chunk");
    data = bin_chunk_;
  } else if (!uri->is_string()) {
    return fail(path + ".uri is not a string");
  } else if (const std::string& u = uri->get_ref<const std::string&>(); u.starts_with("data:")) {
    const size_t comma = u.find(',');
    if (comma == std::string::npos || std::string_view(u).substr(0, comma).ends_with(";base64") == false)
      return fail(path + ".uri is a data URI that is not base64");
    if (!base64Decode(std::string_view(u).substr(comma + 1), &buffer_storage_[i]))
      return fail(path + ".uri has invalid base64 data");
    data = buffer_storage_[i];
  } else {
    if (base_dir_.empty())
      return fail(path + ".uri refers to the external file '" + u + "', which in-memory input cannot read");
    const std::filesystem::path file = std::filesystem::path(base_dir_) / percentDecode(u);
    // Only byteLength bytes are read, and only once the file is known to hold them: the file
    // could be far larger than the buffer, or a device or FIFO that never ends (/dev/zero).
    std::error_code ec;
    const bool regular = std::filesystem::is_regular_file(file, ec);
    const uintmax_t file_size = regular ? std::filesystem::file_size(file, ec) : 0;
    if (!regular || ec) return ioError(name_ + ": cannot read " + path + " file '" + file.string() + "'");
    if (file_size < static_cast<uint64_t>(byte_length))
      return fail(path + " file '" + file.string() + "' has " + std::to_string(file_size) +
                  " bytes, fewer than its byteLength " + std::to_string(byte_length));
    std::ifstream in(file, std::ios::binary);
    std::string& storage = buffer_storage_[i];
    storage.resize(static_cast<size_t>(byte_length));
    in.read(storage.data(), static_cast<std::streamsize>(byte_length));
    if (!in || in.gcount() != static_cast<std::streamsize>(byte_length))
      return ioError(name_ + ": cannot read " + path + " file '" + file.string() + "'");
    data = storage;
  }
  if (data.size() < static_cast<uint64_t>(byte_length))
    return fail(path + " has " + std::to_string(data.size()) + " bytes, fewer than its byteLength " +
                std::to_string(byte_length));
  buffers_[i] = data.substr(0, static_cast<size_t>(byte_length));
  buffer_loaded_[i] = 1;
  *out = buffers_[i];
  return Status::ok();
}

Status GltfParser::bufferView(int64_t index, const std::string& referrer, std::string_view* bytes, int64_t* stride) {
  const Json* v;
  FLEXI_RETURN_IF_ERROR(element("bufferViews", index, referrer, &v));
  const std::string path = at("bufferViews", index);
  int64_t buffer_index = -1, offset = 0, length = 0;
  *stride = 0;
  FLEXI_RETURN_IF_ERROR(integer(*v, "buffer", path, true, &buffer_index));
  FLEXI_RETURN_IF_ERROR(integer(*v, "byteOffset", path, false, &offset));
  FLEXI_RETURN_IF_ERROR(integer(*v, "byteLength", path, true, &length));
  FLEXI_RETURN_IF_ERROR(integer(*v, "byteStride", path, false, stride));
  std::string_view data;
  FLEXI_RETURN_IF_ERROR(buffer(buffer_index, path, &data));
  if (static_cast<uint64_t>(offset) > data.size() || static_cast<uint64_t>(length) > data.size() - offset)
    return fail(path + " (bytes " + std::to_string(offset) + " + " + std::to_string(length) +
                ") extends past the end of " + at("buffers", buffer_index) + " (" + std::to_string(data.size()) +
                " bytes)");
  *bytes = data.substr(static_cast<size_t>(offset), static_cast<size_t>(length));
  return Status::ok();
}

Status GltfParser::readAccessor(int64_t index, int components, uint64_t max_count, const std::string& referrer,
                                std::vector<double>* out) {
  const Json* a;
  FLEXI_RETURN_IF_ERROR(element("accessors", index, referrer, &a));
  const std::string path = at("accessors", index);
  int64_t view = -1, offset = 0, component_type = 0, count = 0;
  FLEXI_RETURN_IF_ERROR(integer(*a, "bufferView", path, false, &view));
  FLEXI_RETURN_IF_ERROR(integer(*a, "byteOffset", path, false, &offset));
  FLEXI_RETURN_IF_ERROR(integer(*a, "componentType", path, true, &component_type));
  FLEXI_RETURN_IF_ERROR(integer(*a, "count", path, true, &count));
  const auto type = a->find("type");
  const int type_components = type != a->end() && type->is_string() ? componentsOfType(type->get<std::string>()) : 0;
  if (type_components == 0) return fail(path + ".type is missing or not SCALAR, VEC2, ..., MAT4");
  if (type_components != components)
    return fail(referrer + ": " + path + " has " + std::to_string(type_components) +
                " components per element, expected " + std::to_string(components));
  const size_t component_size = componentSize(component_type);
  if (component_size == 0) return fail(path + ".componentType " + std::to_string(component_type) + " is invalid");
  const auto normalized_it = a->find("normalized");
  const bool normalized = normalized_it != a->end() && normalized_it->is_boolean() && normalized_it->get<bool>();
  if (a->contains("sparse")) return unimplemented(name_ + ": " + path + " is sparse, which is not supported");
  if (static_cast<uint64_t>(count) > max_count)
    return resourceExhausted(name_ + ": " + path + " has " + std::to_string(count) +
                             " elements, more than the limit of " + std::to_string(max_count) + " (MeshReadOptions)");
  const size_t n = static_cast<size_t>(count);
  // The count is only a claim: it is checked against the bytes behind it before anything is
  // allocated, so that a file of a few hundred bytes cannot make us zero-fill gigabytes.
  const size_t element_size = component_size * static_cast<size_t>(components);
  if (view < 0) {
    // No bufferView: all zeros (glTF 2.0 §3.6.2.3), a placeholder for sparse substitution or an
    // extension (Draco primitives never read their accessors). No such data exists in the file;
    // zeros beyond the size of the whole input can only be a lie about the count.
    if (static_cast<uint64_t>(count) * element_size > input_size_)
      return fail(path + " has no bufferView but claims " + std::to_string(count) + " elements (" +
                  std::to_string(static_cast<uint64_t>(count) * element_size) + " bytes), more than the whole " +
                  std::to_string(input_size_) + "-byte input could hold");
    out->assign(n * static_cast<size_t>(components), 0.0);
    return Status::ok();
  }
  std::string_view bytes;
  int64_t stride = 0;
  FLEXI_RETURN_IF_ERROR(bufferView(view, path, &bytes, &stride));
  const size_t step = stride != 0 ? static_cast<size_t>(stride) : element_size;
  if (step < element_size)
    return fail(at("bufferViews", view) + ".byteStride " + std::to_string(step) + " is smaller than the elements of " +
                path);
  if (n > 0 && (static_cast<uint64_t>(offset) > bytes.size() || bytes.size() - offset < element_size ||
                (n - 1) > (bytes.size() - offset - element_size) / step))
    return fail(path + " (" + std::to_string(n) + " elements from byte " + std::to_string(offset) +
                ") extends past the end of " + at("bufferViews", view) + " (" + std::to_string(bytes.size()) +
                " bytes)");
  out->assign(n * static_cast<size_t>(components), 0.0);
  for (size_t i = 0; i < n; ++i) {
    const char* e = bytes.data() + offset + i * step;
    for (int k = 0; k < components; ++k)
      (*out)[i * static_cast<size_t>(components) + static_cast<size_t>(k)] =
          loadComponent(e + static_cast<size_t>(k) * component_size, component_type, normalized);
  }
  return Status::ok();
}

Status GltfParser::readDracoPrimitive(const Json& primitive, const Json& extension, const std::string& path,
                                      Primitive* out) {
  const std::string ext_path = path + ".extensions.KHR_draco_mesh_compression";
  if (!extension.is_object()) return fail(ext_path + " is not an object");
  int64_t view = -1;
  FLEXI_RETURN_IF_ERROR(integer(extension, "bufferView", ext_path, true, &view));
  const auto attributes = extension.find("attributes");
  if (attributes == extension.end() || !attributes->is_object()) return fail(ext_path + ".attributes is missing");
  auto id = [&](const char* key, bool wanted, int* value) {
    *value = -1;
    if (!wanted) return Status::ok();
    int64_t v = -1;
    FLEXI_RETURN_IF_ERROR(integer(*attributes, key, ext_path + ".attributes", false, &v));
    *value = v > INT32_MAX ? -1 : static_cast<int>(v);
    return Status::ok();
  };
  const Json& semantic = *child(primitive, "attributes");  // checked by addPrimitive
  DracoAttributeIds ids;
  FLEXI_RETURN_IF_ERROR(id("POSITION", true, &ids.position));
  FLEXI_RETURN_IF_ERROR(id("NORMAL", semantic.contains("NORMAL"), &ids.normal));
  FLEXI_RETURN_IF_ERROR(id("TEXCOORD_0", semantic.contains("TEXCOORD_0"), &ids.texcoord));
  if (ids.position < 0) return fail(ext_path + ".attributes has no POSITION");
  std::string_view bytes;
  int64_t stride;
  FLEXI_RETURN_IF_ERROR(bufferView(view, ext_path, &bytes, &stride));
  MeshReadOptions limits = options_;
  limits.max_vertices = max_vertices_ - static_cast<int64_t>(positions_.size() / 3);
  limits.max_faces = max_faces_ - static_cast<int64_t>(faces_.size() / 3);
  FLEXI_ASSIGN_OR_RETURN(const Mesh decoded, readDracoFromMemory(bytes, name_ + ": " + path, limits, ids, false));
  auto flatten = [](const auto& matrix, std::vector<double>* v) {
    v->resize(static_cast<size_t>(matrix.size()));
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(v->data(), matrix.rows(),
                                                                                       matrix.cols()) = matrix;
  };
  flatten(decoded.positions, &out->positions);
  if (decoded.hasNormals()) flatten(decoded.normals, &out->normals);
  if (decoded.hasUVs()) flatten(decoded.uvs, &out->uvs);
  out->triangles.assign(decoded.faces.data(), decoded.faces.data() + decoded.faces.size());
  return Status::ok();
}

Status GltfParser::readPrimitive(const Json& primitive, int64_t mode, const std::string& path, Primitive* out) {
  const auto attributes = primitive.find("attributes");
  if (attributes == primitive.end() || !attributes->is_object()) return fail(path + ".attributes is missing");
  int64_t position = -1, normal = -1, texcoord = -1, indices = -1;
  FLEXI_RETURN_IF_ERROR(integer(*attributes, "POSITION", path + ".attributes", false, &position));
  FLEXI_RETURN_IF_ERROR(integer(*attributes, "NORMAL", path + ".attributes", false, &normal));
  FLEXI_RETURN_IF_ERROR(integer(*attributes, "TEXCOORD_0", path + ".attributes", false, &texcoord));
  FLEXI_RETURN_IF_ERROR(integer(primitive, "indices", path, false, &indices));
  if (position < 0) return fail(path + " has no POSITION attribute");
  const uint64_t room = static_cast<uint64_t>(max_vertices_) - positions_.size() / 3;
  FLEXI_RETURN_IF_ERROR(readAccessor(position, 3, room, path + ".attributes.POSITION", &out->positions));
  const size_t n = out->positions.size() / 3;
  if (normal >= 0) FLEXI_RETURN_IF_ERROR(readAccessor(normal, 3, n, path + ".attributes.NORMAL", &out->normals));
  if (texcoord >= 0) FLEXI_RETURN_IF_ERROR(readAccessor(texcoord, 2, n, path + ".attributes.TEXCOORD_0", &out->uvs));
  if (out->normals.size() != 3 * n && normal >= 0) return fail(path + ": NORMAL and POSITION counts differ");
  if (out->uvs.size() != 2 * n && texcoord >= 0) return fail(path + ": TEXCOORD_0 and POSITION counts differ");

  std::vector<double> index;
  if (indices >= 0) {
    const Json* a;
    FLEXI_RETURN_IF_ERROR(element("accessors", indices, path + ".indices", &a));
    const Json* type = child(*a, "componentType");
    const int64_t t = type != nullptr && type->is_number_integer() ? type->get<int64_t>() : 0;
    if (t != kUnsignedByte && t != kUnsignedShort && t != kUnsignedInt)
      return fail(path + ".indices: " + at("accessors", indices) + " must have unsigned byte, short or int components");
    // More indices than 3 per remaining triangle (+ 2 for a strip or fan) cannot all be kept.
    const uint64_t room_faces = static_cast<uint64_t>(max_faces_) - faces_.size() / 3;
    FLEXI_RETURN_IF_ERROR(readAccessor(indices, 1, 3 * room_faces + 2, path + ".indices", &index));
  } else {
    index.resize(n);
    for (size_t i = 0; i < n; ++i) index[i] = static_cast<double>(i);
  }
  const size_t m = index.size();
  auto v = [&](size_t i) { return static_cast<int64_t>(index[i]); };
  std::vector<int64_t>& t = out->triangles;
  if (mode == kTriangles) {
    for (size_t i = 0; i + 2 < m; i += 3) t.insert(t.end(), {v(i), v(i + 1), v(i + 2)});
  } else if (mode == kTriangleStrip) {
    for (size_t i = 0; i + 2 < m; ++i) t.insert(t.end(), {v(i), v(i + 1 + i % 2), v(i + 2 - i % 2)});
  } else {
    for (size_t i = 1; i + 1 < m; ++i) t.insert(t.end(), {v(i), v(i + 1), v(0)});
  }
  for (int64_t i : t)
    if (i >= static_cast<int64_t>(n))
      return fail(path + ": index " + std::to_string(i) + " out of range (the primitive has " + std::to_string(n) +
                  " vertices)");
  return Status::ok();
}

void GltfParser::noteTexture(const Json& primitive) {
  if (texture_chosen_) return;
  texture_chosen_ = true;
  // Best effort: a malformed material only means there is no texture path.
  const Json* material;
  const Json* texture;
  const Json* image;
  int64_t m = -1, t = -1, s = -1;
  if (!integer(primitive, "material", "", false, &m) || !element("materials", m, "", &material)) return;
  const Json* pbr = child(*material, "pbrMetallicRoughness");
  const Json* info = pbr ? child(*pbr, "baseColorTexture") : nullptr;
  if (info == nullptr || !integer(*info, "index", "", false, &t) || !element("textures", t, "", &texture)) return;
  if (!integer(*texture, "source", "", false, &s) || !element("images", s, "", &image)) return;
  const auto uri = image->find("uri");
  if (uri == image->end() || !uri->is_string()) return;
  const std::string& u = uri->get_ref<const std::string&>();
  if (u.empty() || u.starts_with("data:")) return;
  const std::string file = percentDecode(u);
  texture_path_ = base_dir_.empty() ? file : (std::filesystem::path(base_dir_) / file).lexically_normal().string();
}

Status GltfParser::addPrimitive(const Json& primitive, const std::string& path, const Eigen::Matrix4d& world) {
  if (!primitive.is_object()) return fail(path + " is not an object");
  int64_t mode = kTriangles;
  FLEXI_RETURN_IF_ERROR(integer(primitive, "mode", path, false, &mode));
  if (mode != kTriangles && mode != kTriangleStrip && mode != kTriangleFan) return Status::ok();
  Primitive p;
  const Json* draco = nullptr;
  if (const auto ext = primitive.find("extensions"); ext != primitive.end() && ext->is_object())
    if (const auto d = ext->find("KHR_draco_mesh_compression"); d != ext->end()) draco = &*d;
  if (draco != nullptr) {
    if (mode != kTriangles) return fail(path + ": a Draco-compressed primitive must have mode TRIANGLES");
    if (const Json* attributes = child(primitive, "attributes"); attributes == nullptr || !attributes->is_object())
      return fail(path + ".attributes is missing");
    FLEXI_RETURN_IF_ERROR(readDracoPrimitive(primitive, *draco, path, &p));
  } else {
    FLEXI_RETURN_IF_ERROR(readPrimitive(primitive, mode, path, &p));
  }

  const size_t n = p.positions.size() / 3;
  if (static_cast<int64_t>(positions_.size() / 3 + n) > max_vertices_)
    return resourceExhausted(name_ + ": more than " + std::to_string(max_vertices_) +
                             " vertices (MeshReadOptions::max_vertices)");
  if (static_cast<int64_t>(faces_.size() / 3 + p.triangles.size() / 3) > max_faces_)
    return resourceExhausted(name_ + ": more than " + std::to_string(max_faces_) +
                             " triangles (MeshReadOptions::max_faces)");

  const Eigen::Matrix3d linear = world.topLeftCorner<3, 3>();
  const Eigen::Vector3d translation = world.topRightCorner<3, 1>();
  const Eigen::Matrix3d normal_matrix = linear.inverse().transpose();
  const bool mirrored = linear.determinant() < 0;
  const int32_t first = static_cast<int32_t>(positions_.size() / 3);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d x =
        linear * Eigen::Vector3d(p.positions[3 * i], p.positions[3 * i + 1], p.positions[3 * i + 2]) + translation;
    positions_.insert(positions_.end(), {x.x(), x.y(), x.z()});
  }
  if (!p.normals.empty() && all_normals_) {
    for (size_t i = 0; i < n; ++i) {
      Eigen::Vector3d v = normal_matrix * Eigen::Vector3d(p.normals[3 * i], p.normals[3 * i + 1], p.normals[3 * i + 2]);
      if (v.norm() > 0) v.normalize();
      normals_.insert(normals_.end(), {v.x(), v.y(), v.z()});
    }
  } else {
    all_normals_ = false;
    normals_.clear();
  }
  if (!p.uvs.empty()) {
    if (!any_uvs_) uvs_.assign(2 * static_cast<size_t>(first), 0.0);  // earlier primitives had none
    any_uvs_ = true;
    uvs_.insert(uvs_.end(), p.uvs.begin(), p.uvs.end());
    noteTexture(primitive);
  } else if (any_uvs_) {
    uvs_.insert(uvs_.end(), 2 * n, 0.0);
  }
  for (size_t t = 0; t + 2 < p.triangles.size(); t += 3) {
    const int32_t a = first + static_cast<int32_t>(p.triangles[t]);
    const int32_t b = first + static_cast<int32_t>(p.triangles[t + 1]);
    const int32_t c = first + static_cast<int32_t>(p.triangles[t + 2]);
    faces_.insert(faces_.end(), {a, mirrored ? c : b, mirrored ? b : c});
  }
  return Status::ok();
}

// Walking the scenes costs time for every node and primitive reached, also where nothing is added
// (a node without a mesh, a primitive of points or without vertices), and scenes or nodes sharing
// subtrees multiply the walk: 20,000 scenes listing one node with 20,000 children are 4e8 visits
// (242 s) from 450 KB. Visits are allowed one per byte of input plus one per vertex and triangle read
// (those are paid for by the output, which MeshReadOptions bounds); a single scene walks every node
// once, and every node and primitive takes several bytes, so real files never get near.
Status GltfParser::countVisit() {
  const uint64_t allowed = input_size_ + positions_.size() / 3 + faces_.size() / 3;
  if (++visits_ <= allowed) return Status::ok();
  return resourceExhausted(name_ + ": the scenes reach nodes and primitives more than " + std::to_string(allowed) +
                           " times (one per input byte plus one per vertex and triangle read): the file reuses node "
                           "trees or meshes that hold no geometry");
}

Status GltfParser::localTransform(const Json& node, const std::string& path, Eigen::Matrix4d* local) const {
  *local = Eigen::Matrix4d::Identity();
  std::vector<double> matrix, translation, rotation, scale;
  FLEXI_RETURN_IF_ERROR(numbers(node, "matrix", path, 16, &matrix));
  FLEXI_RETURN_IF_ERROR(numbers(node, "translation", path, 3, &translation));
  FLEXI_RETURN_IF_ERROR(numbers(node, "rotation", path, 4, &rotation));
  FLEXI_RETURN_IF_ERROR(numbers(node, "scale", path, 3, &scale));
  if (!matrix.empty()) {
    *local = Eigen::Map<const Eigen::Matrix4d>(matrix.data());  // column-major, like glTF
    return Status::ok();
  }
  if (!scale.empty()) local->topLeftCorner<3, 3>() = Eigen::Vector3d(scale[0], scale[1], scale[2]).asDiagonal();
  if (!rotation.empty()) {
    const Eigen::Quaterniond q(rotation[3], rotation[0], rotation[1], rotation[2]);
    local->topLeftCorner<3, 3>() = q.normalized().toRotationMatrix() * local->topLeftCorner<3, 3>();
  }
  if (!translation.empty())
    local->topRightCorner<3, 1>() = Eigen::Vector3d(translation[0], translation[1], translation[2]);
  return Status::ok();
}

// One node on its own: the "reached twice" check, its world transform and its primitives.
Status GltfParser::visitNode(int64_t index, const Eigen::Matrix4d& parent, Eigen::Matrix4d* world) {
  const Json* node;
  FLEXI_RETURN_IF_ERROR(element("nodes", index, "the scene", &node));
  const std::string path = at("nodes", index);
  uint64_t& seen = node_scene_[static_cast<size_t>(index)];
  if (seen == scene_number_) return fail(path + " is reached twice (glTF nodes must form trees)");
  seen = scene_number_;
  FLEXI_RETURN_IF_ERROR(countVisit());

  Eigen::Matrix4d local;
  FLEXI_RETURN_IF_ERROR(localTransform(*node, path, &local));
  *world = parent * local;

  int64_t mesh_index = -1;
  FLEXI_RETURN_IF_ERROR(integer(*node, "mesh", path, false, &mesh_index));
  if (mesh_index >= 0) {
    const Json* mesh;
    FLEXI_RETURN_IF_ERROR(element("meshes", mesh_index, path, &mesh));
    const auto primitives = mesh->find("primitives");
    if (primitives == mesh->end() || !primitives->is_array())
      return fail(at("meshes", mesh_index) + ".primitives is missing");
    for (size_t p = 0; p < primitives->size(); ++p) {
      FLEXI_RETURN_IF_ERROR(countVisit());
      FLEXI_RETURN_IF_ERROR(
          addPrimitive((*primitives)[p], at("meshes", mesh_index) + ".primitives[" + std::to_string(p) + "]", *world));
    }
  }
  if (const auto children = node->find("children"); children != node->end() && !children->is_array())
    return fail(path + ".children is not an array");
  return Status::ok();
}

// The tree under `root`, depth-first in pre-order (a node's primitives, then each child's subtree in
// order). An explicit stack, not recursion: the depth is the file's to choose (a chain of 200,000
// nodes, each the only child of the previous one, overflowed the call stack).
Status GltfParser::addSceneTree(int64_t root) {
  struct Frame {
    Eigen::Matrix4d world;
    const Json* children;  // the node's "children" array, or null
    size_t next;           // the child to walk next
    int64_t node;
  };
  std::vector<Frame> stack;
  auto push = [&](int64_t index, const Eigen::Matrix4d& parent) {
    Eigen::Matrix4d world;
    FLEXI_RETURN_IF_ERROR(visitNode(index, parent, &world));
    const Json* children = child((*child(root_, "nodes"))[static_cast<size_t>(index)], "children");
    if (children != nullptr && !children->empty()) stack.push_back({world, children, 0, index});
    return Status::ok();
  };
  FLEXI_RETURN_IF_ERROR(push(root, Eigen::Matrix4d::Identity()));
  while (!stack.empty()) {
    Frame& top = stack.back();
    if (top.next == top.children->size()) {
      stack.pop_back();
      continue;
    }
    const Json& c = (*top.children)[top.next++];
    if (!c.is_number_integer()) return fail(at("nodes", top.node) + ".children must hold node indices");
    const Eigen::Matrix4d parent = top.world;  // `top` dangles once push() grows the stack
    FLEXI_RETURN_IF_ERROR(push(c.get<int64_t>(), parent));
  }
  return Status::ok();
}

Expected<Mesh> GltfParser::parse(std::string_view bytes) {
  input_size_ = bytes.size();
  std::string_view json = bytes;
  if (bytes.starts_with("glTF")) FLEXI_RETURN_IF_ERROR(splitGlb(bytes, &json));
  // Depth-limited (an `extras` nested 100,000 deep must not recurse anything to death later);
  // duplicate keys keep nlohmann's last-one-wins, as exporters have been seen to write them.
  JsonParseOptions jo;
  jo.reject_duplicate_keys = false;
  auto parsed = parseJson(json, jo);
  if (!parsed) return fail("invalid JSON: " + parsed.status().message());
  root_ = std::move(parsed).value();
  if (!root_.is_object()) return fail("the glTF JSON is not an object");
  const Json* asset = child(root_, "asset");
  const Json* version = asset ? child(*asset, "version") : nullptr;
  if (version == nullptr || !version->is_string()) return fail("asset.version is missing (not a glTF 2.0 file)");
  if (!version->get_ref<const std::string&>().starts_with("2."))
    return unimplemented(name_ + ": glTF version " + version->get<std::string>() + " is not supported");
  if (const auto required = root_.find("extensionsRequired"); required != root_.end() && required->is_array())
    for (const Json& ext : *required)
      if (ext == "EXT_meshopt_compression" || ext == "KHR_meshopt_compression")
        return unimplemented(name_ + ": required extension " + ext.get<std::string>() + " is not supported");

  static const Json kEmpty = Json::array();
  const Json* nodes_member = child(root_, "nodes");
  const Json& nodes = nodes_member && nodes_member->is_array() ? *nodes_member : kEmpty;
  const size_t num_nodes = nodes.size();
  const Json* scenes_member = child(root_, "scenes");
  const Json& scenes = scenes_member && scenes_member->is_array() ? *scenes_member : kEmpty;
  std::vector<const Json*> roots;  // node index arrays to walk, one per scene
  int64_t scene = -1;
  FLEXI_RETURN_IF_ERROR(integer(root_, "scene", "", false, &scene));
  if (!scenes.empty()) {
    for (size_t s = 0; s < scenes.size(); ++s) {
      if (scene >= 0 && static_cast<size_t>(scene) != s) continue;
      if (!scenes[s].is_object()) return fail(at("scenes", static_cast<int64_t>(s)) + " is not an object");
      roots.push_back(child(scenes[s], "nodes"));  // null: a scene without nodes
    }
    if (roots.empty()) return fail("scene " + std::to_string(scene) + " does not exist");
  }
  Json all_roots = Json::array();
  if (roots.empty()) {  // no scenes: every node that is no other node's child
    std::vector<char> is_child(num_nodes, 0);
    for (const Json& node : nodes)
      if (const Json* children = child(node, "children"); children != nullptr && children->is_array())
        for (const Json& c : *children)
          if (c.is_number_unsigned() && c.get<uint64_t>() < num_nodes) is_child[c.get<size_t>()] = 1;
    for (size_t i = 0; i < num_nodes; ++i)
      if (!is_child[i]) all_roots.push_back(i);
    roots.push_back(&all_roots);
  }
  node_scene_.assign(num_nodes, 0);
  for (const Json* list : roots) {
    ++scene_number_;  // a new scene: every node may be reached once more
    FLEXI_RETURN_IF_ERROR(countVisit());
    if (list == nullptr) continue;
    if (!list->is_array()) return fail("scene nodes must be an array");
    for (const Json& r : *list) {
      if (!r.is_number_integer()) return fail("scene nodes must be node indices");
      FLEXI_RETURN_IF_ERROR(addSceneTree(r.get<int64_t>()));
    }
  }
  if (faces_.empty())
    return fail("no triangles (the scene has " + std::to_string(positions_.size() / 3) +
                " vertices in triangle primitives)");

  Mesh mesh;
  const Eigen::Index num_vertices = static_cast<Eigen::Index>(positions_.size() / 3);
  mesh.positions = Eigen::Map<const Positions>(positions_.data(), num_vertices, 3);
  mesh.faces = Eigen::Map<const Triangles>(faces_.data(), static_cast<Eigen::Index>(faces_.size() / 3), 3);
  if (all_normals_) {
    mesh.normals = Eigen::Map<const Normals>(normals_.data(), num_vertices, 3);
    mesh.face_normals = mesh.faces;
  }
  if (any_uvs_) {
    mesh.uvs = Eigen::Map<const TexCoords>(uvs_.data(), num_vertices, 2);
    mesh.face_uvs = mesh.faces;
  }
  mesh.texture_path = texture_path_;
  return mesh;
}

}  // namespace

Expected<Mesh> readGltfFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options,
                                  const std::string& base_dir) {
  if (bytes.empty()) return parseError(std::string(name) + ": empty glTF data");
  return GltfParser(name, options, base_dir).parse(bytes);
}

}  // namespace flexi
