#pragma once
// glTF 2.0 reader (.gltf JSON and .glb binary), with Draco-compressed primitives
// (KHR_draco_mesh_compression) decoded by core/io/draco_reader.
//
// The JSON is parsed with nlohmann_json rather than tinygltf: the libdraco.so shipped by Debian
// exports its own, older tinygltf, whose symbols interpose on libtinygltf's and crash, and
// tinygltf built without Draco rejects Draco primitives (their index accessors have no
// bufferView). Parsing here also keeps images undecoded and file access under our control.

#include <string>
#include <string_view>

#include "core/io/mesh_reader.h"

namespace flexi {

/// Parses glTF 2.0 (GLB when `bytes` starts with the "glTF" magic, JSON otherwise) into one Mesh.
/// Prefer readMesh / readMeshFromMemory, which also run validateMesh(); this function already
/// guarantees every index is in range.
///
/// The nodes of the default scene (all scenes when there is no `scene`; all root nodes when there
/// are no scenes) are walked, and every primitive of mode TRIANGLES, TRIANGLE_STRIP or
/// TRIANGLE_FAN of every mesh node is appended, with the node's world transform (matrix or TRS)
/// applied to positions and, through the normal matrix and renormalised, to normals; a transform
/// that mirrors reverses the winding so faces stay counter-clockwise. Points and lines are
/// skipped; skins, morph targets and animations are not applied. Vertices are not welded:
/// primitives appear in traversal order, each with its vertices in accessor order (a mesh used by
/// two nodes appears twice). Non-indexed primitives are fine. POSITION, NORMAL and TEXCOORD_0 may
/// be float or, as KHR_mesh_quantization allows, (normalized) integers.
///
/// UVs and normals are per vertex, so `face_uvs` / `face_normals` equal `faces`. When some
/// triangle primitives have TEXCOORD_0 and others do not, the vertices of the latter get UV (0, 0);
/// normals are kept only when every triangle primitive has NORMAL. `texture_path` is the URI of
/// the base colour image of the first textured primitive when that image is an external file
/// (percent-decoded, resolved against `base_dir` when given); embedded images are never decoded
/// and leave it empty.
///
/// Buffers come from the GLB BIN chunk, data URIs, or external files relative to `base_dir`
/// (regular files only, of which byteLength bytes are read); with an empty `base_dir` nothing is
/// read from disk. Errors start with `name` and give the JSON path, e.g. "duck.glb:
/// meshes[0].primitives[0]: index 2400 out of range (the primitive has 2399 vertices)". Sparse
/// accessors, glTF 1.0 and required meshopt compression are kUnimplemented.
///
/// Hostile input. Every accessor count is checked against the bytes behind it and against what
/// MeshReadOptions leaves room for before anything is allocated; an accessor without bufferView
/// (zeros by the spec) that claims more bytes than the whole input is kParseError. The node tree
/// is walked with an explicit stack (any depth). Walking the scenes may take one node or primitive
/// visit per input byte plus one per vertex and triangle read; more (scenes or nodes reusing
/// subtrees that hold no geometry) is kResourceExhausted.
Expected<Mesh> readGltfFromMemory(std::string_view bytes, std::string_view name, const MeshReadOptions& options = {},
                                  const std::string& base_dir = {});

}  // namespace flexi
