#pragma once
// Helpers for the core/io tests: temp files, fixtures, and writers that turn a Mesh into the bytes
// of each supported format (binary fixtures are generated here rather than checked in).

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include <cstdio>
#include <cstring>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

#include "core/mesh/mesh.h"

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

/// A glTF model holding `m` as one primitive (float positions, uint32 indices, and NORMAL /
/// TEXCOORD_0 when the mesh has per-vertex attributes) in mesh 0, used by node 0 of scene 0.
inline tinygltf::Model toGltfModel(const Mesh& m) {
  tinygltf::Model model;
  tinygltf::Buffer buffer;
  auto append = [&](const void* data, size_t size) {
    while (buffer.data.size() % 4) buffer.data.push_back(0);
    const size_t offset = buffer.data.size();
    buffer.data.insert(buffer.data.end(), static_cast<const unsigned char*>(data),
                       static_cast<const unsigned char*>(data) + size);
    tinygltf::BufferView view;
    view.buffer = 0;
    view.byteOffset = offset;
    view.byteLength = size;
    model.bufferViews.push_back(view);
    return static_cast<int>(model.bufferViews.size() - 1);
  };
  auto addAccessor = [&](int view, int component_type, int type, size_t count) {
    tinygltf::Accessor a;
    a.bufferView = view;
    a.componentType = component_type;
    a.type = type;
    a.count = count;
    model.accessors.push_back(a);
    return static_cast<int>(model.accessors.size() - 1);
  };
  auto floats = [&](const auto& matrix) {
    std::vector<float> out;
    for (Eigen::Index r = 0; r < matrix.rows(); ++r)
      for (Eigen::Index c = 0; c < matrix.cols(); ++c) out.push_back(static_cast<float>(matrix(r, c)));
    return out;
  };
  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  const std::vector<float> p = floats(m.positions);
  primitive.attributes["POSITION"] = addAccessor(append(p.data(), p.size() * 4), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                 TINYGLTF_TYPE_VEC3, static_cast<size_t>(m.numVertices()));
  model.accessors.back().minValues = {m.positions.col(0).minCoeff(), m.positions.col(1).minCoeff(),
                                      m.positions.col(2).minCoeff()};
  model.accessors.back().maxValues = {m.positions.col(0).maxCoeff(), m.positions.col(1).maxCoeff(),
                                      m.positions.col(2).maxCoeff()};
  if (m.hasNormals() && m.face_normals == m.faces) {
    const std::vector<float> n = floats(m.normals);
    primitive.attributes["NORMAL"] = addAccessor(append(n.data(), n.size() * 4), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                 TINYGLTF_TYPE_VEC3, static_cast<size_t>(m.numVertices()));
  }
  if (m.hasUVs() && m.face_uvs == m.faces) {
    const std::vector<float> t = floats(m.uvs);
    primitive.attributes["TEXCOORD_0"] = addAccessor(append(t.data(), t.size() * 4), TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                     TINYGLTF_TYPE_VEC2, static_cast<size_t>(m.numVertices()));
  }
  std::vector<uint32_t> indices;
  for (int32_t f = 0; f < m.numFaces(); ++f)
    for (int k = 0; k < 3; ++k) indices.push_back(static_cast<uint32_t>(m.faces(f, k)));
  primitive.indices = addAccessor(append(indices.data(), indices.size() * 4), TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                                  TINYGLTF_TYPE_SCALAR, indices.size());
  model.buffers.push_back(buffer);
  tinygltf::Mesh mesh;
  mesh.primitives.push_back(primitive);
  model.meshes.push_back(mesh);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  model.asset.version = "2.0";
  return model;
}

/// GLB (binary: true) or .gltf JSON with the buffer as a data URI (binary: false).
inline std::string gltfBytes(const tinygltf::Model& model, bool binary) {
  tinygltf::TinyGLTF writer;
  std::stringstream out;
  tinygltf::Model copy = model;
  if (!binary)
    for (tinygltf::Buffer& b : copy.buffers) b.uri.clear();  // the writer embeds it as a data URI
  writer.WriteGltfSceneToStream(&copy, out, false, binary);
  return out.str();
}

inline std::string toGlb(const Mesh& m) { return gltfBytes(toGltfModel(m), true); }

/// Draco bytes of `m` (sequential encoding, unquantised float positions, per-vertex TEX_COORD
/// stored with OBJ's bottom-left origin and NORMAL when the mesh has per-vertex attributes).
/// Attribute unique ids: position 0, texcoord 1, normal 2.
inline std::string toDrc(const Mesh& m) {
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
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  draco::EncoderBuffer buffer;
  const draco::Status status = encoder.EncodeMeshToBuffer(dm, &buffer);
  EXPECT_TRUE(status.ok()) << status.error_msg_string();
  return std::string(buffer.data(), buffer.size());
}

}  // namespace flexi::test
