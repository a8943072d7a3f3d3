#pragma once
// glTF 2.0 reader (.gltf JSON and .glb binary) on top of tinygltf, with Draco-compressed
// primitives (KHR_draco_mesh_compression) decoded by core/io/draco_reader.

#include <string>
#include <string_view>

#include "core/io/mesh_reader.h"

namespace flexi {

/// Parses glTF 2.0 (JSON when `bytes` does not start with the "glTF" magic, GLB otherwise) into
/// one Mesh. Prefer readMesh / readMeshFromMemory, which also run validateMesh(); this function
/// already guarantees every index is in range.
///
/// The nodes of the default scene (all scenes when there is none; all root nodes when there are no
/// scenes) are walked, and every primitive of mode TRIANGLES, TRIANGLE_STRIP or TRIANGLE_FAN of
/// every mesh node is appended, with the node's world transform (matrix or TRS) applied to
/// positions and, through the normal matrix and renormalised, to normals; a transform that mirrors
/// reverses the winding so faces stay counter-clockwise. Points and lines are skipped; skins,
/// morph targets and animations are not applied. Vertices are not welded: primitives appear in
/// traversal order, each with its vertices in accessor order (a mesh used by two nodes appears
/// twice). Non-indexed primitives are fine. POSITION, NORMAL and TEXCOORD_0 may be float or, as
/// KHR_mesh_quantization allows, (normalized) integers.
///
/// UVs and normals are per vertex, so `face_uvs` / `face_normals` equal `faces`. When some
/// triangle primitives have TEXCOORD_0 and others do not, the vertices of the latter get UV (0, 0);
/// normals are kept only when every triangle primitive has NORMAL. `texture_path` is the URI of
/// the base colour image of the first textured primitive when that image is an external file
/// (resolved against `base_dir` when given); embedded images are not decoded and leave it empty.
///
/// External buffers and images are read relative to `base_dir`; with an empty `base_dir` nothing
/// is read from disk and only GLB chunks and data URIs are available. Errors (kParseError, or
/// kUnimplemented for sparse accessors and unsupported required compression extensions) start
/// with `name` and name the mesh, primitive and accessor, e.g.
/// "duck.glb: mesh 0 primitive 0: index 2400 out of range (the primitive has 2399 vertices)".
Expected<Mesh> readGltfFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options = {},
                                  const std::string& base_dir = {});

}  // namespace flexi
