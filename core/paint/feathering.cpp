#include "core/paint/feathering.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>

namespace flexi {

FeatherSolver::FeatherSolver(const Mesh& mesh) : FeatherSolver(mesh, computeTopology(mesh)) {}

FeatherSolver::FeatherSolver(const Mesh& mesh, std::shared_ptr<const MeshTopology> topology)
    : topology_(std::move(topology)),
      diagonal_(std::max(boundingBoxDiagonal(mesh.positions, mesh.faces), 1e-300)) {}

std::vector<float> FeatherSolver::weights(const std::vector<uint8_t>& covered, const FeatherOptions& options) {
  const WeldedMesh& welded_ = topology_->welded;
  const VertexAdjacency& adjacency_ = topology_->adjacency;
  const int32_t nw = welded_.numVertices();
  const double inf = std::numeric_limits<double>::infinity();
  distance_.assign(static_cast<size_t>(nw), inf);
  using Item = std::pair<double, int32_t>;
  std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
  for (size_t v = 0; v < covered.size() && v < welded_.to_welded.size(); ++v) {
    const int32_t w = index(welded_.to_welded[v]);
    if (!covered[v] && distance_[w] != 0.0) {
      distance_[w] = 0.0;
      queue.push({0.0, w});
    }
  }
  while (!queue.empty()) {
    const auto [d, v] = queue.top();
    queue.pop();
    if (d > distance_[v]) continue;
    for (int32_t e = adjacency_.offsets[v]; e < adjacency_.offsets[v + 1]; ++e) {
      const int32_t u = adjacency_.neighbors[e];
      const double nd = d + (welded_.positions.row(u) - welded_.positions.row(v)).norm();
      if (nd < distance_[u]) {
        distance_[u] = nd;
        queue.push({nd, u});
      }
    }
  }
  const double radius = std::max(options.radius * diagonal_, 1e-300);
  const double floor = std::clamp(options.floor, 1e-6, 1.0);
  std::vector<float> out(covered.size(), 1.0f);
  for (size_t v = 0; v < covered.size() && v < welded_.to_welded.size(); ++v) {
    const double x = std::min(1.0, distance_[index(welded_.to_welded[v])] / radius);
    const double s = x * x * (3.0 - 2.0 * x);
    out[v] = static_cast<float>(floor + (1.0 - floor) * s);
  }
  return out;
}

}  // namespace flexi
