#pragma once
// The position-welded view of a mesh: vertices with bit-identical positions become one node, so
// connectivity is over positions (glTF and OBJ files split vertices at UV and normal seams).

#include <vector>

#include "core/mesh/mesh.h"
#include "core/mesh/surface_point.h"

namespace flexi {

struct WeldedMesh {
  Positions positions;               // #W by 3 unique positions, in order of first appearance
  Triangles faces;                   // #F by 3 into positions (same face order as the input)
  std::vector<int32_t> to_welded;    // #V: input vertex -> welded vertex
  std::vector<int32_t> from_welded;  // #W: welded vertex -> its first input vertex

  int32_t numVertices() const { return static_cast<int32_t>(positions.rows()); }
  int32_t numFaces() const { return static_cast<int32_t>(faces.rows()); }
  /// The same surface point expressed on the welded vertices.
  SurfacePoint toWelded(const SurfacePoint& p) const {
    if (p.isVertex()) return SurfacePoint::atVertex(to_welded[p.vertex]);
    return p;
  }
};

/// Welds vertices whose three coordinates are equal (+0.0 == -0.0). O(V) expected time.
WeldedMesh weldByPosition(const Mesh& mesh);

}  // namespace flexi
