#pragma once
// Whether a chart's parametrization is an embedding: no folded face and no self-overlap. For a
// map without folds, overlaps show on the boundary: two boundary edges of a chart that cross or
// touch (other than consecutive ones at their common vertex) mean the chart covers part of the
// plane twice.

#include <cstdint>

#include "core/mesh/mesh.h"

namespace flexi {

struct ChartEmbeddingCheck {
  int32_t flipped_faces = 0;       // faces whose (u, v) triangle is not counter-clockwise (signed area <= 0)
  bool boundary_crossing = false;  // two non-consecutive boundary edges cross or touch
  bool isEmbedding() const { return flipped_faces == 0 && !boundary_crossing; }
};

/// Checks the parametrization `uv` (#V by 2, v up: faces are expected counter-clockwise) of the
/// chart `faces` (#F by 3 into uv). The boundary is made of the edges used by exactly one face.
/// Touching counts as crossing, so coincident boundary vertices are reported too. Indices must be
/// valid. O(B log B) for B boundary edges (uniform-grid broad phase).
ChartEmbeddingCheck checkChartEmbedding(const TexCoords& uv, const Triangles& faces);

}  // namespace flexi
