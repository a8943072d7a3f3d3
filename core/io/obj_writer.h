#pragma once
// Writes a Mesh as Wavefront OBJ (positions, per-corner UVs and normals when present).

#include <string>

#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

/// UVs are written in OBJ's bottom-left convention (vt v = 1 - Mesh v), so readObj round-trips.
/// Coordinates are written with 17 significant digits (exact round trip of doubles).
Status writeObj(const Mesh& mesh, const std::string& path);

}  // namespace flexi
