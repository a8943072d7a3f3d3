#pragma once
// Vertex adjacency and connected components of a triangle mesh.

#include <vector>

#include "core/mesh/mesh.h"

namespace flexi {

/// Vertex–vertex adjacency in compressed-row form: the neighbours of v are
/// `neighbors[offsets[v] .. offsets[v+1])`, sorted, without duplicates or v itself.
struct VertexAdjacency {
  std::vector<int32_t> offsets;    // #V + 1
  std::vector<int32_t> neighbors;  // sum of degrees
  int32_t degree(int32_t v) const { return offsets[v + 1] - offsets[v]; }
};

/// Adjacency over the edges of `faces` (degenerate faces included: they still connect).
VertexAdjacency vertexAdjacency(int32_t num_vertices, const Triangles& faces);

/// Component label per vertex (0..count-1, in order of the lowest vertex of each component).
/// Unreferenced vertices form components of their own.
struct Components {
  std::vector<int32_t> label;  // #V
  int32_t count = 0;
};
Components connectedComponents(const VertexAdjacency& adjacency);

}  // namespace flexi
