#include "core/mesh/topology.h"

#include <algorithm>

namespace flexi {

VertexAdjacency vertexAdjacency(int32_t num_vertices, const Triangles& faces) {
  std::vector<int32_t> count(static_cast<size_t>(num_vertices) + 1, 0);
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) count[faces(f, k) + 1] += 2;
  VertexAdjacency adj;
  adj.offsets.assign(count.size(), 0);
  for (size_t i = 1; i < count.size(); ++i) adj.offsets[i] = adj.offsets[i - 1] + count[i];
  std::vector<int32_t> fill(adj.offsets.begin(), adj.offsets.end() - 1);
  std::vector<int32_t> raw(static_cast<size_t>(adj.offsets.back()));
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = faces(f, k);
      raw[fill[a]++] = faces(f, (k + 1) % 3);
      raw[fill[a]++] = faces(f, (k + 2) % 3);
    }
  // Sort, deduplicate and drop self loops (degenerate faces with repeated indices), compacting.
  adj.neighbors.reserve(raw.size() / 2);
  std::vector<int32_t> offsets(adj.offsets.size(), 0);
  for (int32_t v = 0; v < num_vertices; ++v) {
    auto b = raw.begin() + adj.offsets[v], e = raw.begin() + adj.offsets[v + 1];
    std::sort(b, e);
    e = std::unique(b, e);
    for (auto it = b; it != e; ++it)
      if (*it != v) adj.neighbors.push_back(*it);
    offsets[v + 1] = static_cast<int32_t>(adj.neighbors.size());
  }
  adj.offsets = std::move(offsets);
  return adj;
}

Components connectedComponents(const VertexAdjacency& adjacency) {
  const int32_t n = static_cast<int32_t>(adjacency.offsets.size()) - 1;
  Components c;
  c.label.assign(static_cast<size_t>(n), -1);
  std::vector<int32_t> stack;
  for (int32_t s = 0; s < n; ++s) {
    if (c.label[s] >= 0) continue;
    c.label[s] = c.count;
    stack.push_back(s);
    while (!stack.empty()) {
      const int32_t v = stack.back();
      stack.pop_back();
      for (int32_t i = adjacency.offsets[v]; i < adjacency.offsets[v + 1]; ++i) {
        const int32_t u = adjacency.neighbors[i];
        if (c.label[u] < 0) {
          c.label[u] = c.count;
          stack.push_back(u);
        }
      }
    }
    ++c.count;
  }
  return c;
}

std::shared_ptr<const MeshTopology> computeTopology(const Mesh& mesh) {
  auto t = std::make_shared<MeshTopology>();
  t->welded = weldByPosition(mesh);
  t->adjacency = vertexAdjacency(t->welded.numVertices(), t->welded.faces);
  return t;
}

}  // namespace flexi
