#pragma once
// Draco (.drc) decoding, also used for glTF primitives with KHR_draco_mesh_compression.

#include <string_view>

#include "core/io/mesh_reader.h"

namespace flexi {

/// Which Draco attributes to read: -1 takes the first attribute of that kind (a .drc file);
/// otherwise the attribute with that unique id (the ids of a glTF KHR_draco_mesh_compression
/// `attributes` map).
struct DracoAttributeIds {
  int position = -1;  // POSITION (required)
  int normal = -1;    // NORMAL (optional)
  int texcoord = -1;  // TEX_COORD (optional)
};

/// Decodes a Draco-compressed triangle mesh. Prefer readMesh / readMeshFromMemory, which also run
/// validateMesh(); this function already guarantees every index is in range.
///
/// Vertices are Draco's points in Draco's order (one per distinct attribute combination, so seams
/// stay split); UVs and normals are per point, so `face_uvs` / `face_normals` equal `faces`.
/// UVs are stored as (u, 1 - v) when `flip_v` is set: .drc files converted from OBJ or PLY keep
/// the bottom-left origin, while Draco data inside glTF already uses the top-left one.
/// A point cloud, a mesh without faces or without a 3-component position attribute, and a missing
/// attribute id are errors (kParseError, message starting with `name`).
///
/// The face and vertex counts the Draco data declares are read and checked before Draco decodes
/// it (Draco allocates from them first): beyond MeshReadOptions, or for edgebreaker data more than
/// 256 faces per byte that follows them, is kResourceExhausted.
Expected<Mesh> readDracoFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options = {},
                                   const DracoAttributeIds& ids = {}, bool flip_v = true);

}  // namespace flexi
