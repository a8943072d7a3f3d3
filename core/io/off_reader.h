#pragma once
// Object File Format (OFF) parser.

#include <string_view>

#include "core/io/mesh_reader.h"

namespace flexi {

/// Parses ASCII OFF text into a Mesh. Prefer readMesh / readMeshFromMemory, which also run
/// validateMesh(); this function already guarantees every index is in range.
///
/// Header keyword OFF, COFF, NOFF, CNOFF, STOFF, ... (colours, normals and texture coordinates
/// after the three coordinates of a vertex, and colours after a face's indices, are ignored), then
/// "#vertices #faces [#edges]" on the same line or the next. `#` starts a comment; blank lines are
/// skipped. A vertex is one line starting with x y z, a face one line "n i_1 ... i_n" with 0-based
/// indices; polygons are triangulated (triangulatePolygon) with `source_face` mapping triangles to
/// faces (left empty when every face is a triangle). 4OFF, nOFF and binary OFF are kUnimplemented.
///
/// Errors read "<name>:<line>: <what>", e.g. "man.off:2: the file declares 0 faces".
Expected<Mesh> readOffFromMemory(std::string_view text, std::string_view name, const MeshReadOptions& options = {});

}  // namespace flexi
