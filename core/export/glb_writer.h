#pragma once
// GLB (binary glTF 2.0) export of a textured mesh, optionally compressed with Draco
// (KHR_draco_mesh_compression).

#include <cstdint>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/export/encoded_image.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct GlbOptions {
  // Compress the primitive with KHR_draco_mesh_compression (listed in extensionsUsed and
  // extensionsRequired: viewers without a Draco decoder refuse the file).
  bool draco = false;
  // Draco POSITION quantization, 1..30 bits: each coordinate is off by at most
  // extent / (2^bits - 1) / 2, extent = the longest side of the positions' bounding box.
  int draco_position_bits = 16;
  // Draco TEXCOORD_0 quantization, 1..30 bits, the same rule over the UVs' bounding box
  // (14 bits on [0, 1]: 3.1e-5, an eighth of a texel of a 4096 px atlas).
  int draco_texcoord_bits = 14;
  // Draco NORMAL quantization on the octahedron, 2..30 bits.
  int draco_normal_bits = 10;
  // Draco encoding and decoding speed, 0 (best compression) .. 10 (fastest; sequential coding).
  int draco_speed = 5;
  // Write NORMAL: the mesh's own normals (renormalised) when it has them, else area-weighted
  // smooth normals over welded positions (core/mesh/smooth_normals.h). Off: viewers shade flat.
  bool normals = true;
  // Write the application-specific attribute _VERTEX_ID: for every output vertex the input vertex
  // (row of mesh.positions) it was split from, as FLOAT scalars (exact below 2^24 vertices; glTF
  // forbids unsigned-int custom attributes). With Draco the mesh is then coded sequentially, so the
  // decoded faces and vertices keep the order written. A client needs both to send a raycast hit
  // back as (face, barycentric) and to draw per-input-vertex data (the mapping T, F) on the mesh.
  bool vertex_ids = false;
  // material.doubleSided: shade back faces too (open scans looked at from inside).
  bool double_sided = false;
  // asset.generator (invalid UTF-8 is replaced by U+FFFD).
  std::string generator = "FlexiStickers";
};

/// Encodes a GLB 2.0 file (the returned bytes): one scene, one node, one mesh with one TRIANGLES
/// primitive, one material (pbrMetallicRoughness: baseColorTexture = `texture` embedded in the BIN
/// chunk, metallic 0, roughness 1, base colour factor 1), one sampler: linear-mipmap-linear /
/// linear filtering and CLAMP_TO_EDGE on both axes, because an atlas is not periodic: repeat
/// would blend the opposite border into charts that touch the edge of the image when a viewer
/// samples coarse mip levels or UVs a hair outside [0, 1].
///
/// Attributes: POSITION, TEXCOORD_0 = the atlas UVs (`uvs` #UV by 2 in glTF convention, v down;
/// `face_uvs` #F by 3 into `uvs`; `mesh.uvs` is ignored), NORMAL when `options.normals`.
/// Vertices are split only where corners disagree: one output vertex per distinct (position
/// index, uv index[, normal index when the mesh has its own normals]) used by a face
/// (core/export/vertex_split.h), numbered in order of first use; unreferenced input vertices are
/// dropped. Faces keep their order and winding.
///
/// Positions keep the input's coordinates and units (no recentring or rescaling) and are rounded
/// to the nearest float32, as glTF stores them: a relative error of at most 2^-24 (6e-8) per
/// coordinate, i.e. 0.06 µm on a 1 m model in metres. Coordinates beyond the float32 range are
/// kInvalidArgument. Indices are UNSIGNED_SHORT below 65536 output vertices, else UNSIGNED_INT.
/// POSITION has min/max (of the float32 values written, or of those Draco decodes). Buffer views
/// are 4-byte aligned and tightly packed; the JSON chunk is padded with spaces, the BIN chunk
/// with zeros; buffers[0].byteLength is the unpadded BIN size.
///
/// With `options.draco` the primitive's geometry is one Draco bufferView: the primitive's
/// attributes and indices point at accessors without bufferView that keep count, type,
/// componentType and min/max, and the extension's `attributes` map names the Draco attribute ids.
/// The encoded data is decoded back at once, and the vertex and face counts must equal what was
/// written; where Draco's edgebreaker coder would change them (it splits non-manifold vertices and
/// may drop degenerate faces) the mesh is coded with Draco's sequential method instead, which
/// keeps every point and face.
///
/// Errors: an empty mesh, tables that do not fit (checkTexturedMeshInput), a bad texture
/// (checkEncodedImage), Draco options out of range: kInvalidArgument with a message saying which;
/// a file over the GLB limit of 4 GiB: kResourceExhausted; a Draco coder failure:
/// kFailedPrecondition. Thread-safe (no shared state).
Expected<std::vector<uint8_t>> writeTexturedGlb(const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs,
                                                const EncodedImage& texture, const GlbOptions& options = {});

/// writeTexturedGlb() then writes the bytes to `path` (kIoError when that fails).
Status writeTexturedGlbFile(const std::string& path, const Mesh& mesh, const TexCoords& uvs, const Triangles& face_uvs,
                            const EncodedImage& texture, const GlbOptions& options = {});

}  // namespace flexi
