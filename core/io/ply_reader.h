#pragma once
// Stanford PLY parser (ascii, binary_little_endian, binary_big_endian; format version 1.0).

#include <string_view>

#include "core/io/mesh_reader.h"

namespace flexi {

/// Parses PLY bytes into a Mesh. Prefer readMesh / readMeshFromMemory, which also run
/// validateMesh(); this function already guarantees every index is in range and every
/// coordinate is finite.
///
/// Element `vertex` must have scalar properties x, y, z of any PLY scalar type (char uchar short
/// ushort int uint float double, or int8 uint8 int16 uint16 int32 uint32 float32 float64); nx ny
/// nz become per-corner normals and the first complete pair of s t / u v / texture_u texture_v /
/// texture_s texture_t per-corner UVs stored as (u, 1 - v) (PLY writers use OBJ's bottom-left
/// origin); with either, the corner tables equal `faces`. Element `face` needs a list property
/// vertex_indices (or vertex_index) of integer count and index types; polygons are triangulated
/// (triangulatePolygon) and `source_face` maps triangles to PLY faces (left empty when every face
/// is a triangle). Other properties and elements, lists included, are skipped; elements may come
/// in any order.
///
/// Header counts are checked against `options` and, for binary bodies, against the bytes that
/// follow the header before anything is allocated. Errors name the header line
/// ("mesh.ply:4: unknown property type 'float17'"), the body byte offset for binary bodies
/// ("mesh.ply: unexpected end of data at byte offset 4096 in vertex 12 of 40") or the line for
/// ascii bodies, and the face index for bad faces ("mesh.ply: face 7 has 2 vertices; a face needs
/// at least 3").
Expected<Mesh> readPlyFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options = {});

}  // namespace flexi
