#pragma once
// Charts as meshes of their own: the vertices a chart's parametrization needs, split where the
// chart's faces meet only across a chart boundary, and the bisection of a chart that cannot be
// flattened as one piece.

#include <cstdint>
#include <utility>
#include <vector>

#include "core/atlas/chart_adjacency.h"
#include "core/mesh/mesh.h"
#include "core/mesh/weld.h"

namespace flexi {

/// A set of mesh faces with its own vertices. Corners of two faces are one chart vertex when an
/// edge inside the chart (a chart-graph link between two of its faces) joins them, so vertices
/// are split at chart boundaries and at non-manifold points: every chart vertex has one contiguous
/// fan of chart faces, and every boundary vertex exactly two boundary edges.
struct ChartMesh {
  std::vector<int32_t> faces;  // mesh face of each chart face
  Positions positions;         // chart vertex positions, #chart vertices by 3
  Triangles tris;              // #faces by 3 chart vertices; corner k of row i is corner k of faces[i]
};

/// Builds chart meshes over one welded mesh and its chart graph (both must outlive the builder).
/// Keeps O(F) scratch, so calls are O(chart size). Not thread-safe: one builder per thread.
class ChartMeshBuilder {
 public:
  ChartMeshBuilder(const WeldedMesh& mesh, const ChartAdjacency& adjacency);

  /// The chart mesh of `faces` (distinct non-degenerate faces of the mesh).
  ChartMesh build(std::vector<int32_t> faces);

  /// Splits a set of two or more faces, connected through links, into two non-empty connected
  /// halves: the faces nearer (along centroid-to-centroid paths inside the set) to one or the
  /// other of two far-apart faces (the farthest from the farthest from the first face).
  std::pair<std::vector<int32_t>, std::vector<int32_t>> bisect(const std::vector<int32_t>& faces);

 private:
  int32_t mark(const std::vector<int32_t>& faces);
  bool inSet(int32_t f, int32_t stamp) const { return f >= 0 && stamp_[f] == stamp; }
  int32_t find(int32_t x);
  void unite(int32_t x, int32_t y);

  const WeldedMesh& mesh_;
  const ChartAdjacency& adj_;
  std::vector<int32_t> stamp_;  // #F: the set a face was last marked in
  std::vector<int32_t> index_;  // #F: position of a face in the set being bisected
  int32_t current_ = 0;
  std::vector<int32_t> parent_, root_stamp_, root_id_;  // #3F: union-find over corners
};

}  // namespace flexi
