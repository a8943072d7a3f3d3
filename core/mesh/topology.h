#pragma once
// Vertex adjacency and connected components of a triangle mesh, and the topology of a mesh
// computed once for every stage that needs it.

#include <memory>
#include <vector>

#include "core/mesh/mesh.h"
#include "core/mesh/weld.h"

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

/// The connectivity of one mesh, derived once and shared read-only (hence across threads) by every
/// stage that needs it: the atlas (UV islands, charts), the mapping solver (heat method, BFS
/// order), smooth normals and feathering, each of which used to weld the mesh again (six welds
/// per server session). Stages take it as std::shared_ptr<const MeshTopology> next to the mesh,
/// as geometry-central's require*() caches a quantity derived from a mesh; their mesh-only forms
/// compute it themselves.
struct MeshTopology {
  WeldedMesh welded;          // the position-welded view (core/mesh/weld.h)
  VertexAdjacency adjacency;  // over the welded vertices
};

/// Welds `mesh` and builds the adjacency: O(V + F). Precondition: validateMesh(mesh) is OK.
std::shared_ptr<const MeshTopology> computeTopology(const Mesh& mesh);

}  // namespace flexi
