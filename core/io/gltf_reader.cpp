#include "core/io/gltf_reader.h"

#include <tiny_gltf.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <climits>
#include <cmath>
#include <filesystem>
#include <vector>

#include "core/io/draco_reader.h"

namespace flexi {

namespace {

constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();

// Images are not needed for geometry: accept them undecoded (also saves the decoding time).
bool skipImage(tinygltf::Image*, const int, std::string*, std::string*, int, int, const unsigned char*, int, void*) {
  return true;
}

// File system for in-memory input: nothing exists, nothing is read.
bool noFileExists(const std::string&, void*) { return false; }
std::string keepPath(const std::string& path, void*) { return path; }
bool noReadFile(std::vector<unsigned char>*, std::string* err, const std::string& path, void*) {
  if (err) *err += "external file '" + path + "' is not available for in-memory input\n";
  return false;
}
bool noWriteFile(std::string*, const std::string&, const std::vector<unsigned char>&, void*) { return false; }

std::string percentDecode(const std::string& uri) {
  std::string out;
  for (size_t i = 0; i < uri.size(); ++i) {
    if (uri[i] == '%' && i + 2 < uri.size() && std::isxdigit(static_cast<unsigned char>(uri[i + 1])) &&
        std::isxdigit(static_cast<unsigned char>(uri[i + 2]))) {
      out += static_cast<char>(std::stoi(uri.substr(i + 1, 2), nullptr, 16));
      i += 2;
    } else {
      out += uri[i];
    }
  }
  return out;
}

size_t componentSize(int component_type) {
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return 1;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return 2;
    case TINYGLTF_COMPONENT_TYPE_INT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT:
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return 4;
    case TINYGLTF_COMPONENT_TYPE_DOUBLE: return 8;
    default: return 0;
  }
}

// One component at `p` as a double, mapped to [-1, 1] / [0, 1] when `normalized` (glTF 2.0 §3.11).
double loadComponent(const unsigned char* p, int component_type, bool normalized) {
  auto as = [p]<typename T>(T) {
    T v;
    std::memcpy(&v, p, sizeof v);
    return v;
  };
  switch (component_type) {
    case TINYGLTF_COMPONENT_TYPE_BYTE: {
      const double v = as(int8_t{});
      return normalized ? std::max(v / 127.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: return normalized ? as(uint8_t{}) / 255.0 : as(uint8_t{});
    case TINYGLTF_COMPONENT_TYPE_SHORT: {
      const double v = as(int16_t{});
      return normalized ? std::max(v / 32767.0, -1.0) : v;
    }
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: return normalized ? as(uint16_t{}) / 65535.0 : as(uint16_t{});
    case TINYGLTF_COMPONENT_TYPE_INT: return as(int32_t{});
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: return normalized ? as(uint32_t{}) / 4294967295.0 : as(uint32_t{});
    case TINYGLTF_COMPONENT_TYPE_FLOAT: return as(float{});
    case TINYGLTF_COMPONENT_TYPE_DOUBLE: return as(double{});
    default: return 0.0;
  }
}

class GltfConverter {
 public:
  GltfConverter(const tinygltf::Model& model, std::string_view name, const MeshReadOptions& options,
                const std::string& base_dir)
      : model_(model),
        name_(name),
        base_dir_(base_dir),
        options_(options),
        max_vertices_(std::min(options.max_vertices, kInt32Max)),
        max_faces_(std::min(options.max_faces, kInt32Max)) {}

  Expected<Mesh> convert();

 private:
  Status error(const std::string& what) const { return parseError(name_ + ": " + what); }
  Status readAccessor(int index, int components, size_t max_count, const std::string& what,
                      std::vector<double>* out) const;
  Status addNode(int node, const Eigen::Matrix4d& parent, std::vector<char>* visited);
  Status addPrimitive(int mesh, int primitive, const Eigen::Matrix4d& world);
  Status addDracoPrimitive(const tinygltf::Primitive& primitive, const std::string& where, const tinygltf::Value& ext,
                           std::vector<double>* positions, std::vector<double>* normals, std::vector<double>* uvs,
                           std::vector<int64_t>* triangles) const;
  void noteTexture(const tinygltf::Primitive& primitive);

  const tinygltf::Model& model_;
  std::string name_, base_dir_;
  MeshReadOptions options_;
  int64_t max_vertices_, max_faces_;

  std::vector<double> positions_, normals_, uvs_;  // flat, per vertex
  std::vector<int32_t> faces_;
  bool any_uvs_ = false, all_normals_ = true;
  bool texture_chosen_ = false;
  std::string texture_path_;
};

Status GltfConverter::readAccessor(int index, int components, size_t max_count, const std::string& what,
                                   std::vector<double>* out) const {
  const std::string where = what + " accessor " + std::to_string(index);
  if (index < 0 || static_cast<size_t>(index) >= model_.accessors.size())
    return error(where + " does not exist (the file has " + std::to_string(model_.accessors.size()) + " accessors)");
  const tinygltf::Accessor& a = model_.accessors[static_cast<size_t>(index)];
  if (tinygltf::GetNumComponentsInType(static_cast<uint32_t>(a.type)) != components)
    return error(where + " has " + std::to_string(tinygltf::GetNumComponentsInType(static_cast<uint32_t>(a.type))) +
                 " components per element, expected " + std::to_string(components));
  const size_t component_size = componentSize(a.componentType);
  if (component_size == 0) return error(where + " has an invalid component type " + std::to_string(a.componentType));
  if (a.sparse.isSparse) return unimplemented(name_ + ": " + where + " is sparse, which is not supported");
  if (a.count > max_count)
    return resourceExhausted(name_ + ": " + where + " has " + std::to_string(a.count) +
                             " elements, more than the limit of " + std::to_string(max_count) + " (MeshReadOptions)");
  out->assign(a.count * static_cast<size_t>(components), 0.0);
  if (a.bufferView < 0) return Status::ok();  // all zeros (glTF 2.0 §3.6.2.3)
  if (static_cast<size_t>(a.bufferView) >= model_.bufferViews.size())
    return error(where + " refers to bufferView " + std::to_string(a.bufferView) + " of " +
                 std::to_string(model_.bufferViews.size()));
  const tinygltf::BufferView& view = model_.bufferViews[static_cast<size_t>(a.bufferView)];
  if (view.buffer < 0 || static_cast<size_t>(view.buffer) >= model_.buffers.size())
    return error(where + ": bufferView " + std::to_string(a.bufferView) + " refers to buffer " +
                 std::to_string(view.buffer) + " of " + std::to_string(model_.buffers.size()));
  const std::vector<unsigned char>& data = model_.buffers[static_cast<size_t>(view.buffer)].data;
  const size_t element_size = component_size * static_cast<size_t>(components);
  const size_t stride = view.byteStride != 0 ? view.byteStride : element_size;
  if (stride < element_size) return error(where + ": byteStride " + std::to_string(stride) + " is below the element size");
  // Bytes [begin, limit) may be read: the intersection of the view and its buffer.
  const size_t view_end =
      view.byteOffset <= data.size() ? view.byteOffset + std::min(view.byteLength, data.size() - view.byteOffset) : 0;
  const size_t begin = view.byteOffset + a.byteOffset;
  if (a.count > 0 &&
      (begin < view.byteOffset || begin > view_end || view_end - begin < element_size ||
       (a.count - 1) > (view_end - begin - element_size) / stride))
    return error(where + " (" + std::to_string(a.count) + " elements from byte " + std::to_string(begin) +
                 ") extends past the end of its bufferView or buffer");
  for (size_t i = 0; i < a.count; ++i) {
    const unsigned char* element = data.data() + begin + i * stride;
    for (int k = 0; k < components; ++k)
      (*out)[i * static_cast<size_t>(components) + static_cast<size_t>(k)] =
          loadComponent(element + static_cast<size_t>(k) * component_size, a.componentType, a.normalized);
  }
  return Status::ok();
}

Status GltfConverter::addDracoPrimitive(const tinygltf::Primitive& primitive, const std::string& where,
                                        const tinygltf::Value& ext, std::vector<double>* positions,
                                        std::vector<double>* normals, std::vector<double>* uvs,
                                        std::vector<int64_t>* triangles) const {
  const tinygltf::Value& view_value = ext.Get("bufferView");
  const tinygltf::Value& attributes = ext.Get("attributes");
  if (!view_value.IsInt() || !attributes.IsObject())
    return error(where + ": KHR_draco_mesh_compression needs 'bufferView' and 'attributes'");
  const int view_index = view_value.GetNumberAsInt();
  if (view_index < 0 || static_cast<size_t>(view_index) >= model_.bufferViews.size())
    return error(where + ": Draco bufferView " + std::to_string(view_index) + " does not exist");
  const tinygltf::BufferView& view = model_.bufferViews[static_cast<size_t>(view_index)];
  if (view.buffer < 0 || static_cast<size_t>(view.buffer) >= model_.buffers.size())
    return error(where + ": Draco bufferView refers to a missing buffer");
  const std::vector<unsigned char>& data = model_.buffers[static_cast<size_t>(view.buffer)].data;
  if (view.byteOffset > data.size() || data.size() - view.byteOffset < view.byteLength)
    return error(where + ": Draco bufferView extends past the end of its buffer");
  auto id = [&](const char* key) {
    const tinygltf::Value& v = attributes.Get(key);
    return v.IsInt() ? v.GetNumberAsInt() : -1;
  };
  DracoAttributeIds ids;
  ids.position = id("POSITION");
  ids.normal = primitive.attributes.count("NORMAL") ? id("NORMAL") : -1;
  ids.texcoord = primitive.attributes.count("TEXCOORD_0") ? id("TEXCOORD_0") : -1;
  if (ids.position < 0) return error(where + ": the Draco extension has no POSITION attribute");
  MeshReadOptions limits = options_;
  limits.max_vertices = max_vertices_ - static_cast<int64_t>(positions_.size() / 3);
  limits.max_faces = max_faces_ - static_cast<int64_t>(faces_.size() / 3);
  const std::string_view bytes(reinterpret_cast<const char*>(data.data()) + view.byteOffset, view.byteLength);
  FLEXI_ASSIGN_OR_RETURN(const Mesh decoded, readDracoFromMemory(bytes, name_ + ": " + where, limits, ids, false));
  auto flatten = [](const auto& matrix, std::vector<double>* out) {
    out->resize(static_cast<size_t>(matrix.size()));
    for (Eigen::Index r = 0; r < matrix.rows(); ++r)
      for (Eigen::Index c = 0; c < matrix.cols(); ++c) (*out)[static_cast<size_t>(r * matrix.cols() + c)] = matrix(r, c);
  };
  flatten(decoded.positions, positions);
  if (decoded.hasNormals()) flatten(decoded.normals, normals);
  if (decoded.hasUVs()) flatten(decoded.uvs, uvs);
  triangles->assign(decoded.faces.data(), decoded.faces.data() + decoded.faces.size());
  return Status::ok();
}

void GltfConverter::noteTexture(const tinygltf::Primitive& primitive) {
  if (texture_chosen_) return;
  texture_chosen_ = true;
  if (primitive.material < 0 || static_cast<size_t>(primitive.material) >= model_.materials.size()) return;
  const int texture = model_.materials[static_cast<size_t>(primitive.material)].pbrMetallicRoughness.baseColorTexture.index;
  if (texture < 0 || static_cast<size_t>(texture) >= model_.textures.size()) return;
  const int image = model_.textures[static_cast<size_t>(texture)].source;
  if (image < 0 || static_cast<size_t>(image) >= model_.images.size()) return;
  const std::string& uri = model_.images[static_cast<size_t>(image)].uri;
  if (uri.empty() || tinygltf::IsDataURI(uri)) return;
  const std::string path = percentDecode(uri);
  texture_path_ = base_dir_.empty() ? path : (std::filesystem::path(base_dir_) / path).lexically_normal().string();
}

Status GltfConverter::addPrimitive(int mesh_index, int primitive_index, const Eigen::Matrix4d& world) {
  const tinygltf::Primitive& primitive =
      model_.meshes[static_cast<size_t>(mesh_index)].primitives[static_cast<size_t>(primitive_index)];
  const int mode = primitive.mode < 0 ? TINYGLTF_MODE_TRIANGLES : primitive.mode;
  if (mode != TINYGLTF_MODE_TRIANGLES && mode != TINYGLTF_MODE_TRIANGLE_STRIP && mode != TINYGLTF_MODE_TRIANGLE_FAN)
    return Status::ok();
  const std::string where = "mesh " + std::to_string(mesh_index) + " primitive " + std::to_string(primitive_index);
  const size_t vertex_room = static_cast<size_t>(max_vertices_) - positions_.size() / 3;

  std::vector<double> positions, normals, uvs;
  std::vector<int64_t> triangles;  // local vertex indices, 3 per triangle
  const auto draco = primitive.extensions.find("KHR_draco_mesh_compression");
  if (draco != primitive.extensions.end()) {
    if (mode != TINYGLTF_MODE_TRIANGLES) return error(where + ": Draco-compressed primitives must be TRIANGLES");
    FLEXI_RETURN_IF_ERROR(addDracoPrimitive(primitive, where, draco->second, &positions, &normals, &uvs, &triangles));
  } else {
    const auto attribute = [&](const char* key) {
      const auto it = primitive.attributes.find(key);
      return it == primitive.attributes.end() ? -1 : it->second;
    };
    const int position = attribute("POSITION");
    if (position < 0) return error(where + " has no POSITION attribute");
    FLEXI_RETURN_IF_ERROR(readAccessor(position, 3, vertex_room, where + " POSITION", &positions));
    const size_t n = positions.size() / 3;
    if (const int a = attribute("NORMAL"); a >= 0) {
      FLEXI_RETURN_IF_ERROR(readAccessor(a, 3, n, where + " NORMAL", &normals));
      if (normals.size() != 3 * n) return error(where + ": NORMAL and POSITION have different counts");
    }
    if (const int a = attribute("TEXCOORD_0"); a >= 0) {
      FLEXI_RETURN_IF_ERROR(readAccessor(a, 2, n, where + " TEXCOORD_0", &uvs));
      if (uvs.size() != 2 * n) return error(where + ": TEXCOORD_0 and POSITION have different counts");
    }
    std::vector<double> index_values;
    if (primitive.indices >= 0) {
      if (static_cast<size_t>(primitive.indices) < model_.accessors.size()) {
        const int type = model_.accessors[static_cast<size_t>(primitive.indices)].componentType;
        if (type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE && type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT &&
            type != TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT)
          return error(where + ": indices must be unsigned byte, short or int (component type " +
                       std::to_string(type) + ")");
      }
      FLEXI_RETURN_IF_ERROR(
          readAccessor(primitive.indices, 1, 3 * static_cast<size_t>(max_faces_) + 2, where + " indices", &index_values));
    } else {
      index_values.resize(n);
      for (size_t i = 0; i < n; ++i) index_values[i] = static_cast<double>(i);
    }
    const size_t m = index_values.size();
    auto at = [&](size_t i) { return static_cast<int64_t>(index_values[i]); };
    if (mode == TINYGLTF_MODE_TRIANGLES) {
      for (size_t i = 0; i + 2 < m; i += 3) triangles.insert(triangles.end(), {at(i), at(i + 1), at(i + 2)});
    } else if (mode == TINYGLTF_MODE_TRIANGLE_STRIP) {
      for (size_t i = 0; i + 2 < m; ++i)
        triangles.insert(triangles.end(), {at(i), at(i + 1 + i % 2), at(i + 2 - i % 2)});
    } else {
      for (size_t i = 1; i + 1 < m; ++i) triangles.insert(triangles.end(), {at(i), at(i + 1), at(0)});
    }
    for (size_t i = 0; i < triangles.size(); ++i)
      if (triangles[i] >= static_cast<int64_t>(n))
        return error(where + ": index " + std::to_string(triangles[i]) + " out of range (the primitive has " +
                     std::to_string(n) + " vertices)");
  }

  const size_t n = positions.size() / 3;
  if (static_cast<int64_t>(positions_.size() / 3 + n) > max_vertices_)
    return resourceExhausted(name_ + ": more than " + std::to_string(max_vertices_) +
                             " vertices (MeshReadOptions::max_vertices)");
  if (static_cast<int64_t>(faces_.size() / 3 + triangles.size() / 3) > max_faces_)
    return resourceExhausted(name_ + ": more than " + std::to_string(max_faces_) +
                             " triangles (MeshReadOptions::max_faces)");

  const Eigen::Matrix3d linear = world.topLeftCorner<3, 3>();
  const Eigen::Matrix3d normal_matrix = linear.inverse().transpose();
  const bool mirrored = linear.determinant() < 0;
  const int32_t first = static_cast<int32_t>(positions_.size() / 3);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = world.topLeftCorner<3, 3>() * Eigen::Vector3d(positions[3 * i], positions[3 * i + 1],
                                                                            positions[3 * i + 2]) +
                              world.topRightCorner<3, 1>();
    positions_.insert(positions_.end(), {p.x(), p.y(), p.z()});
  }
  if (!normals.empty() && all_normals_) {
    for (size_t i = 0; i < n; ++i) {
      Eigen::Vector3d v = normal_matrix * Eigen::Vector3d(normals[3 * i], normals[3 * i + 1], normals[3 * i + 2]);
      if (v.norm() > 0) v.normalize();
      normals_.insert(normals_.end(), {v.x(), v.y(), v.z()});
    }
  } else {
    all_normals_ = false;
    normals_.clear();
  }
  if (!uvs.empty()) {
    if (!any_uvs_) uvs_.assign(2 * static_cast<size_t>(first), 0.0);  // earlier primitives had none
    any_uvs_ = true;
    uvs_.insert(uvs_.end(), uvs.begin(), uvs.end());
    noteTexture(primitive);
  } else if (any_uvs_) {
    uvs_.insert(uvs_.end(), 2 * n, 0.0);
  }
  for (size_t t = 0; t + 2 < triangles.size(); t += 3) {
    const int32_t a = first + static_cast<int32_t>(triangles[t]);
    const int32_t b = first + static_cast<int32_t>(triangles[t + 1]);
    const int32_t c = first + static_cast<int32_t>(triangles[t + 2]);
    faces_.insert(faces_.end(), {a, mirrored ? c : b, mirrored ? b : c});
  }
  return Status::ok();
}

Eigen::Matrix4d localTransform(const tinygltf::Node& node) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (node.matrix.size() == 16) {
    for (int c = 0; c < 4; ++c)
      for (int r = 0; r < 4; ++r) m(r, c) = node.matrix[static_cast<size_t>(4 * c + r)];  // column-major
    return m;
  }
  if (node.scale.size() == 3) m.topLeftCorner<3, 3>() = Eigen::Vector3d(node.scale[0], node.scale[1], node.scale[2]).asDiagonal();
  if (node.rotation.size() == 4) {
    const Eigen::Quaterniond q(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
    m.topLeftCorner<3, 3>() = q.normalized().toRotationMatrix() * m.topLeftCorner<3, 3>();
  }
  if (node.translation.size() == 3) m.topRightCorner<3, 1>() << node.translation[0], node.translation[1], node.translation[2];
  return m;
}

Status GltfConverter::addNode(int node_index, const Eigen::Matrix4d& parent, std::vector<char>* visited) {
  if (node_index < 0 || static_cast<size_t>(node_index) >= model_.nodes.size())
    return error("node " + std::to_string(node_index) + " does not exist (the file has " +
                 std::to_string(model_.nodes.size()) + " nodes)");
  char& seen = (*visited)[static_cast<size_t>(node_index)];
  if (seen) return error("node " + std::to_string(node_index) + " is reached twice (glTF nodes must form trees)");
  seen = 1;
  const tinygltf::Node& node = model_.nodes[static_cast<size_t>(node_index)];
  const Eigen::Matrix4d world = parent * localTransform(node);
  if (node.mesh >= 0) {
    if (static_cast<size_t>(node.mesh) >= model_.meshes.size())
      return error("node " + std::to_string(node_index) + " refers to mesh " + std::to_string(node.mesh) + " of " +
                   std::to_string(model_.meshes.size()));
    const int count = static_cast<int>(model_.meshes[static_cast<size_t>(node.mesh)].primitives.size());
    for (int p = 0; p < count; ++p) FLEXI_RETURN_IF_ERROR(addPrimitive(node.mesh, p, world));
  }
  for (int child : node.children) FLEXI_RETURN_IF_ERROR(addNode(child, world, visited));
  return Status::ok();
}

Expected<Mesh> GltfConverter::convert() {
  for (const std::string& ext : model_.extensionsRequired)
    if (ext == "EXT_meshopt_compression" || ext == "KHR_meshopt_compression")
      return unimplemented(name_ + ": required extension " + ext + " is not supported");

  std::vector<std::vector<int>> scenes;
  if (model_.defaultScene >= 0 && static_cast<size_t>(model_.defaultScene) < model_.scenes.size()) {
    scenes.push_back(model_.scenes[static_cast<size_t>(model_.defaultScene)].nodes);
  } else if (!model_.scenes.empty()) {
    for (const tinygltf::Scene& scene : model_.scenes) scenes.push_back(scene.nodes);
  } else {
    std::vector<char> is_child(model_.nodes.size(), 0);
    for (const tinygltf::Node& node : model_.nodes)
      for (int child : node.children)
        if (child >= 0 && static_cast<size_t>(child) < is_child.size()) is_child[static_cast<size_t>(child)] = 1;
    scenes.emplace_back();
    for (size_t i = 0; i < model_.nodes.size(); ++i)
      if (!is_child[i]) scenes.back().push_back(static_cast<int>(i));
  }
  for (const std::vector<int>& roots : scenes) {
    std::vector<char> visited(model_.nodes.size(), 0);
    for (int root : roots) FLEXI_RETURN_IF_ERROR(addNode(root, Eigen::Matrix4d::Identity(), &visited));
  }
  if (faces_.empty())
    return error("no triangles (the scene has " + std::to_string(positions_.size() / 3) +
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
  const std::string n(name);
  if (bytes.empty()) return parseError(n + ": empty glTF data");
  if (bytes.size() > UINT_MAX) return resourceExhausted(n + ": glTF data over 4 GiB");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(&skipImage, nullptr);
  if (base_dir.empty()) loader.SetFsCallbacks({&noFileExists, &keepPath, &noReadFile, &noWriteFile, nullptr});
  tinygltf::Model model;
  std::string err, warn;
  const bool binary = bytes.size() >= 4 && bytes.substr(0, 4) == "glTF";
  bool ok = false;
  try {
    ok = binary ? loader.LoadBinaryFromMemory(&model, &err, &warn, reinterpret_cast<const unsigned char*>(bytes.data()),
                                              static_cast<unsigned int>(bytes.size()), base_dir)
                : loader.LoadASCIIFromString(&model, &err, &warn, bytes.data(), static_cast<unsigned int>(bytes.size()),
                                             base_dir);
  } catch (const std::exception& e) {
    err = e.what();
  }
  if (!ok) {
    while (!err.empty() && (err.back() == '\n' || err.back() == ' ')) err.pop_back();
    std::replace(err.begin(), err.end(), '\n', ' ');
    return parseError(n + ": " + (err.empty() ? std::string("invalid glTF") : err));
  }
  return GltfConverter(model, name, options, base_dir).convert();
}

}  // namespace flexi
