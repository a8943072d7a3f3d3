#pragma once
// Helpers for the core/io tests: temp files, fixtures, and writers that turn a Mesh into the bytes
// of each supported format (binary fixtures are generated here rather than checked in).

#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <draco/metadata/geometry_metadata.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "core/io/mesh_reader.h"
#include "core/mesh/mesh.h"
#include "tests/core/io/memory_cap_util.h"

namespace flexi::test {

/// A fresh, empty directory for one test.
inline std::filesystem::path tempDir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("flexi_io_" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline void writeFile(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

inline std::string readFileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline std::string fixturePath(const std::string& name) {
  return std::string(FLEXI_TEST_FIXTURES_DIR) + "/core/io/fixtures/" + name;
}

inline std::string sharedMeshPath(const std::string& relative) {
  return std::string(FLEXI_SHARED_DATA_DIR) + "/meshes/" + relative;
}

/// The unit cube [0,1]^3: 8 vertices, 12 counter-clockwise (outward) triangles.
/// Expects the status message to contain `substring`.
inline void expectMessage(const Status& s, const std::string& substring) {
  EXPECT_NE(s.message().find(substring), std::string::npos) << "message: " << s.message();
}

/// Reads a fixture that must fail and returns its error.
inline Status fixtureError(const std::string& name) {
  const Expected<Mesh> m = readMesh(fixturePath(name));
  EXPECT_FALSE(m.hasValue()) << name << " should not load";
  return m.status();
}

inline Mesh makeCube() {
  Mesh m;
  m.positions.resize(8, 3);
  m.positions << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1;
  m.faces.resize(12, 3);
  m.faces << 0, 2, 1, 0, 3, 2,  // z = 0
      4, 5, 6, 4, 6, 7,         // z = 1
      0, 1, 5, 0, 5, 4,         // y = 0
      2, 3, 7, 2, 7, 6,         // y = 1
      0, 4, 7, 0, 7, 3,         // x = 0
      1, 2, 6, 1, 6, 5;         // x = 1
  return m;
}

/// `mesh` with per-vertex UVs (u = x, v = y / 2) and normals (the normalised position minus the
/// centre), so the corner tables equal the faces.
inline Mesh withVertexAttributes(Mesh m) {
  m.uvs.resize(m.numVertices(), 2);
  m.normals.resize(m.numVertices(), 3);
  for (int32_t v = 0; v < m.numVertices(); ++v) {
    m.uvs.row(v) << m.positions(v, 0), m.positions(v, 1) / 2;
    m.normals.row(v) = (m.positions.row(v).array() - 0.5).matrix().normalized();
  }
  m.face_uvs = m.faces;
  m.face_normals = m.faces;
  return m;
}

inline std::string num(double x) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.17g", x);
  return buf;
}

inline std::string toObj(const Mesh& m) {
  std::string s = "# cube\n";
  for (int32_t v = 0; v < m.numVertices(); ++v)
    s += "v " + num(m.positions(v, 0)) + " " + num(m.positions(v, 1)) + " " + num(m.positions(v, 2)) + "\n";
  for (int32_t f = 0; f < m.numFaces(); ++f)
    s += "f " + std::to_string(m.faces(f, 0) + 1) + " " + std::to_string(m.faces(f, 1) + 1) + " " +
         std::to_string(m.faces(f, 2) + 1) + "\n";
  return s;
}

inline std::string toOff(const Mesh& m) {
  std::string s = "OFF\n" + std::to_string(m.numVertices()) + " " + std::to_string(m.numFaces()) + " 0\n";
  for (int32_t v = 0; v < m.numVertices(); ++v)
    s += num(m.positions(v, 0)) + " " + num(m.positions(v, 1)) + " " + num(m.positions(v, 2)) + "\n";
  for (int32_t f = 0; f < m.numFaces(); ++f)
    s += "3 " + std::to_string(m.faces(f, 0)) + " " + std::to_string(m.faces(f, 1)) + " " +
         std::to_string(m.faces(f, 2)) + "\n";
  return s;
}

enum class PlyEncoding { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

/// PLY with double x y z (plus s t and nx ny nz when the mesh has per-vertex attributes) and a
/// uchar/int vertex_indices list, plus an unknown vertex property and an extra element with a list
/// to exercise skipping.
inline std::string toPly(const Mesh& m, PlyEncoding encoding) {
  const bool attributes = m.hasUVs() && m.face_uvs == m.faces && m.hasNormals() && m.face_normals == m.faces;
  const char* format = encoding == PlyEncoding::kAscii                ? "ascii"
                       : encoding == PlyEncoding::kBinaryLittleEndian ? "binary_little_endian"
                                                                      : "binary_big_endian";
  std::string s = std::string("ply\nformat ") + format + " 1.0\ncomment written by io_test_util.h\n";
  s += "element vertex " + std::to_string(m.numVertices()) + "\n";
  s += "property double x\nproperty double y\nproperty double z\nproperty ushort quality\n";
  if (attributes) s += "property float nx\nproperty float ny\nproperty float nz\nproperty float s\nproperty float t\n";
  s += "element face " + std::to_string(m.numFaces()) + "\nproperty list uchar int vertex_indices\n";
  s += "element note 1\nproperty list int short codes\nproperty uint8 flag\nend_header\n";
  auto put = [&](auto value) {
    if (encoding == PlyEncoding::kAscii) {
      s += (std::is_floating_point_v<decltype(value)> ? num(static_cast<double>(value)) : std::to_string(value)) + " ";
      return;
    }
    char b[sizeof value];
    std::memcpy(b, &value, sizeof value);
    if (encoding == PlyEncoding::kBinaryBigEndian) std::reverse(b, b + sizeof value);
    s.append(b, sizeof value);
  };
  auto endLine = [&] {
    if (encoding == PlyEncoding::kAscii) s += "\n";
  };
  for (int32_t v = 0; v < m.numVertices(); ++v) {
    for (int k = 0; k < 3; ++k) put(m.positions(v, k));
    put(static_cast<uint16_t>(v));
    if (attributes) {
      for (int k = 0; k < 3; ++k) put(static_cast<float>(m.normals(v, k)));
      put(static_cast<float>(m.uvs(v, 0)));
      put(static_cast<float>(1.0 - m.uvs(v, 1)));
    }
    endLine();
  }
  for (int32_t f = 0; f < m.numFaces(); ++f) {
    put(static_cast<uint8_t>(3));
    for (int k = 0; k < 3; ++k) put(static_cast<int32_t>(m.faces(f, k)));
    endLine();
  }
  put(static_cast<int32_t>(2));
  put(static_cast<int16_t>(-7));
  put(static_cast<int16_t>(9));
  put(static_cast<uint8_t>(1));
  endLine();
  return s;
}

/// A glTF document under construction: the JSON and the bytes of its only buffer.
struct GltfDoc {
  nlohmann::json json;
  std::string bin;

  /// Appends `size` bytes (4-byte aligned) as a new bufferView; returns its index.
  int addView(const void* data, size_t size) {
    bin.resize((bin.size() + 3) / 4 * 4, '\0');
    const size_t offset = bin.size();
    bin.append(static_cast<const char*>(data), size);
    json["bufferViews"].push_back({{"buffer", 0}, {"byteOffset", offset}, {"byteLength", size}});
    return static_cast<int>(json["bufferViews"].size() - 1);
  }
  /// Adds an accessor (view < 0: none); returns its index.
  int addAccessor(int view, int component_type, const char* type, size_t count, bool normalized = false) {
    nlohmann::json a = {{"componentType", component_type}, {"type", type}, {"count", count}};
    if (view >= 0) a["bufferView"] = view;
    if (normalized) a["normalized"] = true;
    json["accessors"].push_back(a);
    return static_cast<int>(json["accessors"].size() - 1);
  }
};

/// `m` as one primitive (float positions, uint32 indices, and NORMAL / TEXCOORD_0 when the mesh
/// has per-vertex attributes) of mesh 0, used by node 0 of scene 0. Accessors: 0 POSITION, then
/// NORMAL and TEXCOORD_0 when present, then the indices.
inline GltfDoc toGltfDoc(const Mesh& m) {
  GltfDoc doc;
  doc.json = {
      {"asset", {{"version", "2.0"}}}, {"scene", 0}, {"scenes", {{{"nodes", {0}}}}}, {"nodes", {{{"mesh", 0}}}}};
  auto floats = [](const auto& matrix) {
    std::vector<float> out;
    for (Eigen::Index r = 0; r < matrix.rows(); ++r)
      for (Eigen::Index c = 0; c < matrix.cols(); ++c) out.push_back(static_cast<float>(matrix(r, c)));
    return out;
  };
  const size_t n = static_cast<size_t>(m.numVertices());
  nlohmann::json attributes;
  const std::vector<float> p = floats(m.positions);
  attributes["POSITION"] = doc.addAccessor(doc.addView(p.data(), 4 * p.size()), 5126, "VEC3", n);
  doc.json["accessors"][0]["min"] = {m.positions.col(0).minCoeff(), m.positions.col(1).minCoeff(),
                                     m.positions.col(2).minCoeff()};
  doc.json["accessors"][0]["max"] = {m.positions.col(0).maxCoeff(), m.positions.col(1).maxCoeff(),
                                     m.positions.col(2).maxCoeff()};
  if (m.hasNormals() && m.face_normals == m.faces) {
    const std::vector<float> v = floats(m.normals);
    attributes["NORMAL"] = doc.addAccessor(doc.addView(v.data(), 4 * v.size()), 5126, "VEC3", n);
  }
  if (m.hasUVs() && m.face_uvs == m.faces) {
    const std::vector<float> v = floats(m.uvs);
    attributes["TEXCOORD_0"] = doc.addAccessor(doc.addView(v.data(), 4 * v.size()), 5126, "VEC2", n);
  }
  std::vector<uint32_t> indices;
  for (int32_t f = 0; f < m.numFaces(); ++f)
    for (int k = 0; k < 3; ++k) indices.push_back(static_cast<uint32_t>(m.faces(f, k)));
  const int index_accessor =
      doc.addAccessor(doc.addView(indices.data(), 4 * indices.size()), 5125, "SCALAR", indices.size());
  doc.json["meshes"] = {{{"primitives", {{{"attributes", attributes}, {"indices", index_accessor}, {"mode", 4}}}}}};
  return doc;
}

inline std::string base64(std::string_view bytes) {
  static const char* kAlphabet = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < bytes.size(); i += 3) {
    uint32_t v = static_cast<uint8_t>(bytes[i]) << 16;
    if (i + 1 < bytes.size()) v |= static_cast<uint8_t>(bytes[i + 1]) << 8;
    if (i + 2 < bytes.size()) v |= static_cast<uint8_t>(bytes[i + 2]);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? kAlphabet[(v >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? kAlphabet[v & 63] : '=';
  }
  return out;
}

/// The document as GLB: the buffer becomes the BIN chunk.
inline std::string toGlbBytes(const GltfDoc& doc) {
  nlohmann::json json = doc.json;
  json["buffers"] = {{{"byteLength", doc.bin.size()}}};
  std::string text = json.dump();
  text.resize((text.size() + 3) / 4 * 4, ' ');
  std::string bin = doc.bin;
  bin.resize((bin.size() + 3) / 4 * 4, '\0');
  auto u32 = [](uint32_t v) { return std::string(reinterpret_cast<const char*>(&v), 4); };
  return "glTF" + u32(2) + u32(static_cast<uint32_t>(12 + 8 + text.size() + 8 + bin.size())) +
         u32(static_cast<uint32_t>(text.size())) + "JSON" + text + u32(static_cast<uint32_t>(bin.size())) +
         std::string("BIN\0", 4) + bin;
}

/// The document as .gltf JSON with the buffer in a data URI (or at `uri` when given).
inline std::string toGltfJson(const GltfDoc& doc, const std::string& uri = {}) {
  nlohmann::json json = doc.json;
  json["buffers"] = {{{"byteLength", doc.bin.size()},
                      {"uri", uri.empty() ? "data:application/octet-stream;base64," + base64(doc.bin) : uri}}};
  return json.dump(2);
}

inline std::string toGlb(const Mesh& m) { return toGlbBytes(toGltfDoc(m)); }

/// Draco bytes of `m` (with `method`, unquantised float
/// positions, per-vertex TEX_COORD stored with OBJ's bottom-left origin and NORMAL when the mesh
/// has per-vertex attributes). Attribute unique ids: position 0, texcoord 1, normal 2. `traversal`
/// (a draco::MeshEdgebreakerConnectivityEncodingMethod, when not -1) forces the edgebreaker
/// traversal, which Draco otherwise picks by speed and size (standard below 1000 points);
/// `with_metadata` adds geometry and attribute metadata (which comes before the counts).
inline std::string toDrcWith(const Mesh& m, draco::MeshEncoderMethod method, int traversal = -1,
                             bool with_metadata = false) {
  draco::Mesh dm;
  const int n = m.numVertices();
  dm.set_num_points(static_cast<uint32_t>(n));
  auto addAttribute = [&](draco::GeometryAttribute::Type type, int components, auto value) {
    draco::GeometryAttribute ga;
    ga.Init(type, nullptr, static_cast<uint8_t>(components), draco::DT_FLOAT32, false,
            static_cast<int64_t>(sizeof(float) * static_cast<size_t>(components)), 0);
    const int id = dm.AddAttribute(ga, true, static_cast<uint32_t>(n));
    for (int v = 0; v < n; ++v) {
      float x[3];
      for (int k = 0; k < components; ++k) x[k] = static_cast<float>(value(v, k));
      dm.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(static_cast<uint32_t>(v)), x);
    }
  };
  addAttribute(draco::GeometryAttribute::POSITION, 3, [&](int v, int k) { return m.positions(v, k); });
  const bool attributes = m.hasUVs() && m.face_uvs == m.faces && m.hasNormals() && m.face_normals == m.faces;
  if (attributes) {
    addAttribute(draco::GeometryAttribute::TEX_COORD, 2,
                 [&](int v, int k) { return k == 0 ? m.uvs(v, 0) : 1.0 - m.uvs(v, 1); });
    addAttribute(draco::GeometryAttribute::NORMAL, 3, [&](int v, int k) { return m.normals(v, k); });
  }
  for (int32_t f = 0; f < m.numFaces(); ++f)
    dm.AddFace({draco::PointIndex(static_cast<uint32_t>(m.faces(f, 0))),
                draco::PointIndex(static_cast<uint32_t>(m.faces(f, 1))),
                draco::PointIndex(static_cast<uint32_t>(m.faces(f, 2)))});
  if (with_metadata) {
    auto metadata = std::make_unique<draco::GeometryMetadata>();
    metadata->AddEntryString("name", "cube");
    auto sub = std::make_unique<draco::Metadata>();
    sub->AddEntryInt("level", 2);
    metadata->AddSubMetadata("detail", std::move(sub));
    auto attribute_metadata = std::make_unique<draco::AttributeMetadata>();  // of unique id 0, POSITION
    attribute_metadata->AddEntryString("unit", "metre");
    metadata->AddAttributeMetadata(std::move(attribute_metadata));
    dm.AddMetadata(std::move(metadata));
  }
  draco::Encoder encoder;
  encoder.SetEncodingMethod(method);
  if (traversal >= 0) encoder.options().SetGlobalInt("edgebreaker_method", traversal);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &buffer);
  EXPECT_TRUE(status.ok()) << status.error_msg_string();
  return std::string(buffer.data(), buffer.size());
}

/// toDrcWith, sequential encoding.
inline std::string toDrc(const Mesh& m) { return toDrcWith(m, draco::MESH_SEQUENTIAL_ENCODING); }

/// Draco varint (LEB128: 7 bits a byte, least significant first).
inline std::string dracoVarint(uint64_t v) {
  std::string out;
  do {
    const uint8_t low = v & 0x7f;
    v >>= 7;
    out += static_cast<char>(v ? low | 0x80 : low);
  } while (v);
  return out;
}

/// The start of a Draco 2.2 edgebreaker mesh (standard traversal) declaring `vertices` and
/// `faces` (and as many symbols as faces, no split symbols), followed by 32 zero bytes instead of
/// the connectivity data: what a file lying about its counts looks like to the decoder.
inline std::string dracoEdgebreakerClaiming(uint32_t vertices, uint32_t faces) {
  return std::string("DRACO\x02\x02\x01\x01\0\0\0", 12) + dracoVarint(vertices) + dracoVarint(faces) +
         std::string(1, '\0') + dracoVarint(faces) + dracoVarint(0) + std::string(32, '\0');
}

}  // namespace flexi::test
