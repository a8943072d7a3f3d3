#pragma once
// Reading a triangle mesh from a file or from bytes in memory, whatever its format.
//
// Supported: Wavefront OBJ (+ .mtl map_Kd), PLY (ascii, binary little/big endian), OFF
// (OFF/COFF/NOFF), glTF 2.0 (.gltf with external or data-URI buffers, .glb, with or without
// KHR_draco_mesh_compression) and Draco (.drc). Every result has passed validateMesh().
// All functions are thread-safe (no shared state). Bad input is reported as a Status whose message
// starts with the file name (and line number or byte offset where the format has them), e.g.
// "mesh.obj:12: face index 57 out of range (file has 40 vertices so far)".

#include <cstdint>
#include <string>
#include <string_view>

#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

/// Limits that keep a hostile or broken file from exhausting memory or time. Exceeding one is
/// kResourceExhausted. Counts declared in a header are checked, against these limits and against
/// the bytes that must back them, before anything is allocated from them.
struct MeshReadOptions {
  // Refuse files declaring or containing more vertices than this (also capped at 2^31 - 1).
  int64_t max_vertices = 50'000'000;
  // Refuse files declaring or containing more faces than this, counted both as polygons in the
  // file and as triangles after triangulation (also capped at 2^31 - 1).
  int64_t max_faces = 100'000'000;
  // Refuse polygons with more corners than this; a non-convex polygon costs O(corners^2).
  int32_t max_polygon_corners = 10'000;
};

enum class MeshFormat { kUnknown, kObj, kPly, kOff, kGltf, kGlb, kDraco };

/// "obj", "ply", ... ("unknown" for kUnknown).
const char* toString(MeshFormat format);

/// Format named by a file extension, case-insensitive. Accepts a path or file name ("a/b.OBJ"),
/// an extension with or without its dot (".obj", "obj"). kUnknown when not recognised.
MeshFormat meshFormatFromName(std::string_view name_or_extension);

/// Format recognised from the first bytes: "ply" line, OFF/COFF/NOFF keyword, "glTF" binary
/// magic, "DRACO". kUnknown otherwise (OBJ and JSON glTF have no magic).
MeshFormat meshFormatFromMagic(std::string_view bytes);

/// Reads the mesh at `path`. The format comes from the extension, or from the magic bytes when the
/// extension is not one of .obj .ply .off .gltf .glb .drc. Files next to it (OBJ .mtl, glTF
/// buffers) are resolved relative to its directory. kIoError when the file cannot be read.
/// Regular files are memory-mapped while they are parsed: do not truncate one meanwhile.
Expected<Mesh> readMesh(const std::string& path, const MeshReadOptions& options = {});

/// Parses a mesh from bytes in memory (an upload). `format_hint` is a file name ("upload.obj"), an
/// extension ("obj", ".obj") or empty; when it names no known format the magic bytes decide.
/// A hint that looks like a file name (has characters before its extension) names the input in
/// messages, otherwise it is called "<memory>". Nothing is read from disk: OBJ mtllib is ignored,
/// and glTF buffers must be embedded (GLB chunk or data URI).
Expected<Mesh> readMeshFromMemory(std::string_view bytes, std::string_view format_hint,
                                  const MeshReadOptions& options = {});

}  // namespace flexi
