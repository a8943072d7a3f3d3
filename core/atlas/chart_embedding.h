#pragma once
// Whether a chart's parametrization is an embedding: no folded face and no self-overlap. For a
// map without folds, the number of times a point of the plane is covered is the sum of the
// winding numbers of the boundary loops around it. So the map is an embedding exactly when the
// loops are disjoint simple curves (no two boundary edges cross or touch, other than consecutive
// ones at their common vertex) and exactly one of them runs counter-clockwise: the outer one,
// the others being holes. A second counter-clockwise loop is a hole turned inside out, as around
// a boundary vertex whose faces add up to more than 2π next to a small hole, and covers its
// neighbourhood twice without any crossing.

#include <cstdint>

#include "core/mesh/mesh.h"

namespace flexi {

struct ChartEmbeddingCheck {
  int32_t flipped_faces = 0;       // faces whose (u, v) triangle is not counter-clockwise (signed area <= 0)
  bool boundary_crossing = false;  // two non-consecutive boundary edges cross or touch
  int32_t outer_loops = 0;         // boundary loops with positive signed area (counter-clockwise)
  bool isEmbedding() const { return flipped_faces == 0 && !boundary_crossing && outer_loops == 1; }
};

/// Checks the parametrization `uv` (#V by 2, v up: faces are expected counter-clockwise) of the
/// chart `faces` (#F by 3 into uv). The boundary is made of the edges used by exactly one face.
/// Touching counts as crossing, so coincident boundary vertices are reported too, and so is a
/// vertex where two boundary loops meet (more than one boundary edge leaving it). A chart without
/// boundary (closed) has no outer loop and is never an embedding. Indices must be valid.
/// O(F log F) (sorting the edges; uniform-grid broad phase for the crossings).
ChartEmbeddingCheck checkChartEmbedding(const TexCoords& uv, const Triangles& faces);

}  // namespace flexi
