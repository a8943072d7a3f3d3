#include "core/io/draco_reader.h"

#include <draco/compression/decode.h>

#include <algorithm>
#include <string>

namespace flexi {

namespace {

constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();

const draco::PointAttribute* findAttribute(const draco::Mesh& mesh, draco::GeometryAttribute::Type type, int id) {
  if (id < 0) return mesh.GetNamedAttribute(type);
  const draco::PointAttribute* a = mesh.GetAttributeByUniqueId(static_cast<uint32_t>(id));
  return a != nullptr && a->attribute_type() == type ? a : nullptr;
}

// Copies `columns` components of `attribute` for every point into the rows of `out`.
template <typename Matrix>
bool copyPerPoint(const draco::Mesh& mesh, const draco::PointAttribute& attribute, int columns, Matrix* out) {
  // Numeric storage only: reading DT_BOOL bytes that are neither 0 nor 1 as bool is undefined.
  if (attribute.data_type() < draco::DT_INT8 || attribute.data_type() > draco::DT_FLOAT64) return false;
  out->resize(mesh.num_points(), columns);
  double value[4];
  for (draco::PointIndex p(0); p < mesh.num_points(); ++p) {
    const draco::AttributeValueIndex avi = attribute.mapped_index(p);
    if (avi.value() >= attribute.size() || !attribute.ConvertValue<double>(avi, static_cast<int8_t>(columns), value))
      return false;
    for (int k = 0; k < columns; ++k) (*out)(p.value(), k) = value[k];
  }
  return true;
}

}  // namespace

Expected<Mesh> readDracoFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options,
                                   const DracoAttributeIds& ids, bool flip_v) {
  const std::string n(name);
  if (bytes.empty()) return parseError(n + ": empty Draco data");
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  const auto type = draco::Decoder::GetEncodedGeometryType(&buffer);
  if (!type.ok()) return parseError(n + ": not Draco data (" + type.status().error_msg_string() + ")");
  if (type.value() == draco::POINT_CLOUD) return parseError(n + ": the Draco data is a point cloud, not a mesh");
  if (type.value() != draco::TRIANGULAR_MESH) return parseError(n + ": the Draco data holds no triangle mesh");

  buffer.Init(bytes.data(), bytes.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
  if (!decoded.ok()) return parseError(n + ": Draco decoding failed: " + decoded.status().error_msg_string());
  const draco::Mesh& dm = *decoded.value();

  const int64_t num_points = dm.num_points();
  const int64_t num_faces = dm.num_faces();
  if (num_points > std::min(options.max_vertices, kInt32Max))
    return resourceExhausted(n + ": " + std::to_string(num_points) + " vertices, more than the limit of " +
                             std::to_string(std::min(options.max_vertices, kInt32Max)) +
                             " (MeshReadOptions::max_vertices)");
  if (num_faces > std::min(options.max_faces, kInt32Max))
    return resourceExhausted(n + ": " + std::to_string(num_faces) + " faces, more than the limit of " +
                             std::to_string(std::min(options.max_faces, kInt32Max)) + " (MeshReadOptions::max_faces)");
  if (num_faces == 0)
    return parseError(n + ": the Draco mesh has no faces (" + std::to_string(num_points) + " points)");

  const draco::PointAttribute* position = findAttribute(dm, draco::GeometryAttribute::POSITION, ids.position);
  if (position == nullptr)
    return parseError(n + ": the Draco mesh has no POSITION attribute" +
                      (ids.position >= 0 ? " with id " + std::to_string(ids.position) : std::string()));
  if (position->num_components() != 3)
    return parseError(n + ": the Draco POSITION attribute has " + std::to_string(position->num_components()) +
                      " components, expected 3");

  Mesh mesh;
  if (!copyPerPoint(dm, *position, 3, &mesh.positions)) return parseError(n + ": unreadable Draco POSITION values");
  mesh.faces.resize(num_faces, 3);
  for (draco::FaceIndex f(0); f < dm.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const uint32_t p = dm.face(f)[k].value();
      if (p >= dm.num_points())
        return parseError(n + ": Draco face " + std::to_string(f.value()) + " refers to point " + std::to_string(p) +
                          " of " + std::to_string(num_points));
      mesh.faces(f.value(), k) = static_cast<int32_t>(p);
    }

  if (const auto* normal = findAttribute(dm, draco::GeometryAttribute::NORMAL, ids.normal)) {
    if (!copyPerPoint(dm, *normal, 3, &mesh.normals)) return parseError(n + ": unreadable Draco NORMAL values");
    mesh.face_normals = mesh.faces;
  } else if (ids.normal >= 0) {
    return parseError(n + ": the Draco mesh has no NORMAL attribute with id " + std::to_string(ids.normal));
  }
  if (const auto* texcoord = findAttribute(dm, draco::GeometryAttribute::TEX_COORD, ids.texcoord)) {
    if (!copyPerPoint(dm, *texcoord, 2, &mesh.uvs)) return parseError(n + ": unreadable Draco TEX_COORD values");
    if (flip_v) mesh.uvs.col(1) = (1.0 - mesh.uvs.col(1).array()).matrix();
    mesh.face_uvs = mesh.faces;
  } else if (ids.texcoord >= 0) {
    return parseError(n + ": the Draco mesh has no TEX_COORD attribute with id " + std::to_string(ids.texcoord));
  }
  return mesh;
}

}  // namespace flexi
