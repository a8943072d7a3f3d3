#pragma once
// Vertex splitting for formats with one index per vertex (glTF, Draco): every distinct combination
// of per-corner attribute indices that faces use becomes one output vertex.

#include <cstdint>
#include <vector>

#include "core/mesh/mesh.h"

namespace flexi {

/// Output vertices of splitVertices(). Output vertex s takes its position from input row
/// `position[s]`, its UV from `uv[s]` and, when normals were split too, its normal from
/// `normal[s]`.
struct VertexSplit {
  std::vector<int32_t> position;  // #S: index into the input positions
  std::vector<int32_t> uv;        // #S: index into the input UVs
  std::vector<int32_t> normal;    // #S: index into the input normals, or empty when not split by normal
  Triangles faces;                // #F by 3 into the output vertices, same face and corner order as the input

  int32_t numVertices() const { return static_cast<int32_t>(position.size()); }
};

/// One output vertex per distinct (position index, uv index[, normal index]) triple used by a face
/// corner, numbered in order of first use (face by face, corner by corner), so a mesh whose tables
/// already agree keeps its vertex order minus unreferenced vertices. Indices are compared, not
/// values: two input positions with equal coordinates stay two vertices.
///
/// `faces`, `face_uvs` and (when not null) `face_normals` are #F by 3 with non-negative indices,
/// `faces` below `num_positions` (callers validate; a violation is a bug and throws InvariantError).
/// O(F · k) time for k the largest number of output vertices that share one position (k is 1 to
/// 4 in practice), O(V + S) memory, no hashing.
VertexSplit splitVertices(const Triangles& faces, int32_t num_positions, const Triangles& face_uvs,
                          const Triangles* face_normals = nullptr);

}  // namespace flexi
