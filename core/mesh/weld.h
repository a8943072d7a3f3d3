#pragma once
// The position-welded view of a mesh: vertices with bit-identical positions become one node, so
// connectivity is over positions (glTF and OBJ files split vertices at UV and normal seams).

#include <vector>

#include "core/mesh/mesh.h"
#include "core/mesh/surface_point.h"

namespace flexi {

/// The two vertex index spaces as distinct types (Draco's typed indices are the anchor), so that a
/// signature says which one it takes and passing one for the other does not compile:
///   InputVertex   a row of Mesh::positions, as the file lists it (every per-vertex output of the
///                 engine, SurfacePoint::vertex of a constraint, is indexed so);
///   WeldedVertex  a row of WeldedMesh::positions (connectivity, geodesics and BFS orders run there).
enum class InputVertex : int32_t {};
enum class WeldedVertex : int32_t {};
inline constexpr InputVertex kNoInputVertex{-1};
inline constexpr WeldedVertex kNoWeldedVertex{-1};
/// The plain index, for tables and Eigen rows.
inline constexpr int32_t index(InputVertex v) { return static_cast<int32_t>(v); }
inline constexpr int32_t index(WeldedVertex v) { return static_cast<int32_t>(v); }

struct WeldedMesh {
  Positions positions;                    // #W by 3 unique positions, in order of first appearance
  Triangles faces;                        // #F by 3 into positions (same face order as the input)
  std::vector<WeldedVertex> to_welded;    // #V, by input vertex: its welded vertex
  std::vector<InputVertex> from_welded;   // #W, by welded vertex: its first input vertex

  int32_t numVertices() const { return static_cast<int32_t>(positions.rows()); }
  int32_t numFaces() const { return static_cast<int32_t>(faces.rows()); }
  WeldedVertex weldedOf(InputVertex v) const { return to_welded[static_cast<size_t>(index(v))]; }
  InputVertex firstInputOf(WeldedVertex w) const { return from_welded[static_cast<size_t>(index(w))]; }
  /// The same surface point expressed on the welded vertices.
  SurfacePoint toWelded(const SurfacePoint& p) const {
    if (p.isVertex()) return SurfacePoint::atVertex(index(to_welded[p.vertex]));
    return p;
  }
};

/// Welds vertices whose three coordinates are equal (+0.0 == -0.0). O(V) expected time.
WeldedMesh weldByPosition(const Mesh& mesh);

}  // namespace flexi
