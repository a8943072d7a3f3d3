#include "core/io/draco_reader.h"

#include <draco/compression/config/compression_shared.h>
#include <draco/compression/decode.h>
#include <draco/compression/point_cloud/point_cloud_decoder.h>
#include <draco/core/varint_decoding.h>
#include <draco/metadata/geometry_metadata.h>
#include <draco/metadata/metadata_decoder.h>

#include <algorithm>
#include <string>

namespace flexi {

namespace {

constexpr int64_t kInt32Max = std::numeric_limits<int32_t>::max();

// The most faces an edgebreaker mesh may declare per byte of Draco data that follows its counts.
// The most compressible mesh we could make, a regular 1000 x 1000 grid at draco_encoder -cl 10
// (valence traversal, every residual zero), has 39 faces per byte of the whole file; real scans
// and models have a few bytes per face. 256 leaves a wide margin and still caps what a small lying
// file can cost at about 18 KB of decoder memory per byte.
constexpr uint64_t kMaxEdgebreakerFacesPerByte = 256;

// The connectivity counts at the start of a Draco mesh, before the data they describe.
struct DeclaredCounts {
  uint64_t faces = 0;
  uint64_t vertices = 0;  // sequential: the points; edgebreaker: the encoded vertices
  bool edgebreaker = false;
  uint64_t bytes_after = 0;  // bytes of data after the counts
};

// Reads the counts exactly as Draco 1.5's decoder does (header, optional metadata, for edgebreaker
// the traversal type, then the counts, whose encoding depends on the bitstream version). Needed
// because Draco allocates from them before it reads what they describe: the edgebreaker decoder
// sizes its corner table from num_faces, so 58 bytes declaring 90 million faces cost 2.2 GB and
// 1.5 s before failing, and 1.4 billion faces more than 13 GB and a minute. (The sequential decoder checks its
// own counts against the remaining bytes.) False where the bytes end first, or the encoding method
// is unknown: Draco's decoder, reading the same fields in the same order, would fail there too.
bool readDeclaredCounts(std::string_view bytes, DeclaredCounts* out) {
  draco::DecoderBuffer buffer;
  buffer.Init(bytes.data(), bytes.size());
  draco::DracoHeader header;
  if (!draco::PointCloudDecoder::DecodeHeader(&buffer, &header).ok()) return false;
  const uint16_t version = DRACO_BITSTREAM_VERSION(header.version_major, header.version_minor);
  buffer.set_bitstream_version(version);
  if (version >= DRACO_BITSTREAM_VERSION(1, 3) && (header.flags & METADATA_FLAG_MASK)) {
    draco::GeometryMetadata metadata;  // bounded by the bytes it is decoded from
    draco::MetadataDecoder metadata_decoder;
    if (!metadata_decoder.DecodeGeometryMetadata(&buffer, &metadata)) return false;
  }
  // Fixed 32-bit counts in old bitstreams, varints in newer ones.
  auto count = [&](bool fixed, uint32_t* value) {
    return fixed ? buffer.Decode(value) : draco::DecodeVarint(value, &buffer);
  };
  uint32_t faces = 0, vertices = 0;
  if (header.encoder_method == draco::MESH_SEQUENTIAL_ENCODING) {
    const bool fixed = version < DRACO_BITSTREAM_VERSION(2, 2);
    if (!count(fixed, &faces) || !count(fixed, &vertices)) return false;
  } else if (header.encoder_method == draco::MESH_EDGEBREAKER_ENCODING) {
    uint8_t traversal_type, attribute_data;
    uint32_t new_vertices, symbols, split_symbols;
    const bool fixed = version < DRACO_BITSTREAM_VERSION(2, 0);
    if (!buffer.Decode(&traversal_type)) return false;
    if (version < DRACO_BITSTREAM_VERSION(2, 2) && !count(fixed, &new_vertices)) return false;
    if (!count(fixed, &vertices) || !count(fixed, &faces) || !buffer.Decode(&attribute_data) ||
        !count(fixed, &symbols) || !count(fixed, &split_symbols))
      return false;
    out->edgebreaker = true;
  } else {
    return false;
  }
  out->faces = faces;
  out->vertices = vertices;
  out->bytes_after = static_cast<uint64_t>(buffer.remaining_size());
  return true;
}

// Refuses counts beyond the limits, or (edgebreaker) beyond what the bytes can describe, before
// Draco allocates from them.
Status checkDeclaredCounts(std::string_view bytes, const std::string& name, const MeshReadOptions& options) {
  DeclaredCounts declared;
  if (!readDeclaredCounts(bytes, &declared))
    return parseError(name + ": Draco decoding failed: the header or the connectivity counts are truncated or invalid");
  const int64_t max_vertices = std::min(options.max_vertices, kInt32Max);
  const int64_t max_faces = std::min(options.max_faces, kInt32Max);
  // Worded like the checks after decoding, which stay (a mesh may have more points than encoded
  // vertices, where attribute seams split them).
  if (declared.vertices > static_cast<uint64_t>(max_vertices))
    return resourceExhausted(name + ": " + std::to_string(declared.vertices) + " vertices, more than the limit of " +
                             std::to_string(max_vertices) +
                             " (MeshReadOptions::max_vertices), declared in the Draco header");
  if (declared.faces > static_cast<uint64_t>(max_faces))
    return resourceExhausted(name + ": " + std::to_string(declared.faces) + " faces, more than the limit of " +
                             std::to_string(max_faces) + " (MeshReadOptions::max_faces), declared in the Draco header");
  if (declared.edgebreaker && declared.faces > kMaxEdgebreakerFacesPerByte * declared.bytes_after)
    return resourceExhausted(name + ": the Draco header declares " + std::to_string(declared.faces) + " faces in " +
                             std::to_string(declared.bytes_after) + " bytes of data, more than " +
                             std::to_string(kMaxEdgebreakerFacesPerByte) +
                             " per byte (refused as a decompression bomb)");
  return Status::ok();
}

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

  FLEXI_RETURN_IF_ERROR(checkDeclaredCounts(bytes, n, options));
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
