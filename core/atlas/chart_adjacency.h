#pragma once
// The face graph a texture chart may grow over: which faces have an area to parametrize, and which
// edges two faces can share inside one chart. An edge links its two faces only when it is
// manifold (exactly two non-degenerate faces use it) and consistently oriented (they traverse it
// in opposite directions). Every other edge, non-manifold edges and the edges of duplicated faces
// included, is a chart boundary; connected components are never linked to each other.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/mesh/mesh.h"

namespace flexi {

/// A face is degenerate when twice its area is at most this fraction of its longest edge squared
/// (the sine of its smallest angle is below ~1e-12, or two of its corners coincide): such a face
/// has no plane of its own to parametrize.
inline constexpr double kDegenerateFaceRelativeArea = 1e-12;

struct ChartAdjacency {
  /// #F by 3: the face across edge k of face f (edge k joins corners k and (k + 1) % 3), or -1
  /// when that edge is a chart boundary. Symmetric: if neighbor(f, k) = g then g links back to f.
  Triangles neighbor;
  /// #F: 1 for degenerate faces (see kDegenerateFaceRelativeArea), which have no links.
  std::vector<uint8_t> degenerate;
};

/// Builds the chart graph of a position-welded mesh (`faces` #F by 3 into `positions` #V by 3,
/// indices valid). O(F + V) time and memory: edges are bucketed by their lower vertex, no hashing.
ChartAdjacency buildChartAdjacency(const Positions& positions, const Triangles& faces);

/// Whether face (a, b, c) is degenerate by the rule above.
bool isDegenerateFace(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace flexi
