#pragma once
// Feathering of overlapping stickers (paper Fig. 11, 13): a sticker's blend weight grows with the
// distance, along the surface, from the boundary of the region it covers, so where two stickers
// overlap each fades out towards its own coverage edge and the seam is smooth. Weights are per
// vertex (interpolated over faces by the renderer), hence continuous across atlas chart seams.

#include <cstdint>
#include <memory>
#include <vector>

#include "core/mesh/mesh.h"
#include "core/mesh/topology.h"
#include "core/mesh/weld.h"

namespace flexi {

struct FeatherOptions {
  double radius = 0.05;  // distance over which the weight ramps up, as a fraction of the bbox diagonal
                         // (0: no ramp, every covered vertex weighs 1 and stickers average equally)
  double floor = 1e-3;   // weight at the coverage boundary (> 0 so a texel only one sticker covers keeps it)
};

/// Keeps the position-welded edge graph of a mesh for repeated weight computations.
class FeatherSolver {
 public:
  explicit FeatherSolver(const Mesh& mesh);
  /// On the mesh's topology, already computed (computeTopology(mesh); shared, not copied).
  FeatherSolver(const Mesh& mesh, std::shared_ptr<const MeshTopology> topology);

  /// Per input vertex: floor + (1 - floor) · smoothstep(d / (radius · diagonal)), d the shortest
  /// edge-path distance to a vertex that is not covered (`covered`: #V flags, input order).
  /// 1 everywhere when every vertex is covered.
  std::vector<float> weights(const std::vector<uint8_t>& covered, const FeatherOptions& options = {});

 private:
  std::shared_ptr<const MeshTopology> topology_;  // the welded edge graph
  double diagonal_ = 1.0;
  std::vector<double> distance_;  // scratch, per welded vertex
};

}  // namespace flexi
