#pragma once
// Wavefront OBJ parser (own implementation, for exact line-numbered errors and speed).

#include <string>
#include <string_view>

#include "core/io/mesh_reader.h"

namespace flexi {

/// Parses OBJ text into a Mesh. Prefer readMesh / readMeshFromMemory, which also run
/// validateMesh(); this function already guarantees every index is in range.
///
/// Statements: `v x y z [w | r g b]` (extra values ignored), `vt u [v [w]]` (stored as
/// (u, 1 - v): OBJ's origin is bottom-left, the Mesh's top-left), `vn x y z`, `f` with corners
/// `v`, `v/vt`, `v//vn` or `v/vt/vn`, 1-based or negative (relative to the end so far) indices.
/// Polygons are triangulated (triangulatePolygon) and `source_face` maps triangles to the OBJ
/// face number (0-based, in file order); it is left empty when every face is a triangle.
/// `mtllib`: the first library that exists under `base_dir` is read for `map_Kd` (that of the
/// first `usemtl` material if it has one, else the first in the library), and
/// `texture_path` becomes that path resolved against the .mtl's directory. A missing library is
/// not an error. With an empty `base_dir` mtllib is ignored and nothing is read from disk.
/// Ignored: comments, `o`, `g`, `s`, `usemtl` (except as above), `l`, `p`, `vp`, free-form
/// statements, unknown keywords. A line ending in `\` continues on the next line.
///
/// Corners without `vt` in a file where other corners have one all refer to one extra UV row
/// (0, 0) appended after the file's UVs, so the UV table stays complete; with no `vt` reference
/// at all there are no UVs. Normals are kept only when every corner has a `vn`.
///
/// Errors (kParseError, or kResourceExhausted for `options` limits) read
/// "<name>:<line>: <what>", e.g. "mesh.obj:12: face index 57 out of range (file has 40
/// vertices so far)", "mesh.obj:3: vertex coordinate 'nan' is not a finite number",
/// "mesh.obj:7: face needs at least 3 vertices, found 2". Index 0 is an error.
Expected<Mesh> readObjFromMemory(std::string_view text, std::string_view name, const MeshReadOptions& options = {},
                                 const std::string& base_dir = {});

}  // namespace flexi
