#include "core/atlas/chart_mesh.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <queue>

namespace flexi {

ChartMeshBuilder::ChartMeshBuilder(const WeldedMesh& mesh, const ChartAdjacency& adjacency)
    : mesh_(mesh),
      adj_(adjacency),
      stamp_(static_cast<size_t>(mesh.numFaces()), 0),
      index_(static_cast<size_t>(mesh.numFaces()), 0),
      parent_(static_cast<size_t>(3 * mesh.numFaces()), 0),
      root_stamp_(static_cast<size_t>(3 * mesh.numFaces()), 0),
      root_id_(static_cast<size_t>(3 * mesh.numFaces()), 0) {}

int32_t ChartMeshBuilder::mark(const std::vector<int32_t>& faces) {
  ++current_;
  for (int32_t f : faces) stamp_[f] = current_;
  return current_;
}

int32_t ChartMeshBuilder::find(int32_t x) {
  while (parent_[x] != x) {
    parent_[x] = parent_[parent_[x]];
    x = parent_[x];
  }
  return x;
}

void ChartMeshBuilder::unite(int32_t x, int32_t y) {
  x = find(x);
  y = find(y);
  if (x != y) parent_[std::max(x, y)] = std::min(x, y);
}

ChartMesh ChartMeshBuilder::build(std::vector<int32_t> faces) {
  const int32_t stamp = mark(faces);
  for (int32_t f : faces)
    for (int k = 0; k < 3; ++k) parent_[3 * f + k] = 3 * f + k;
  for (int32_t f : faces)
    for (int k = 0; k < 3; ++k) {
      const int32_t g = adj_.neighbor(f, k);
      if (!inSet(g, stamp)) continue;
      const int32_t a = mesh_.faces(f, k), b = mesh_.faces(f, (k + 1) % 3);
      for (int kk = 0; kk < 3; ++kk) {
        if (mesh_.faces(g, kk) == a) unite(3 * f + k, 3 * g + kk);
        if (mesh_.faces(g, kk) == b) unite(3 * f + (k + 1) % 3, 3 * g + kk);
      }
    }
  ChartMesh out;
  out.tris.resize(static_cast<Eigen::Index>(faces.size()), 3);
  std::vector<int32_t> vertex_of;  // chart vertex -> welded vertex
  for (size_t i = 0; i < faces.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      const int32_t r = find(3 * faces[i] + k);
      if (root_stamp_[r] != stamp) {
        root_stamp_[r] = stamp;
        root_id_[r] = static_cast<int32_t>(vertex_of.size());
        vertex_of.push_back(mesh_.faces(faces[i], k));
      }
      out.tris(static_cast<Eigen::Index>(i), k) = root_id_[r];
    }
  out.positions.resize(static_cast<Eigen::Index>(vertex_of.size()), 3);
  for (size_t v = 0; v < vertex_of.size(); ++v) out.positions.row(v) = mesh_.positions.row(vertex_of[v]);
  out.faces = std::move(faces);
  return out;
}

std::pair<std::vector<int32_t>, std::vector<int32_t>> ChartMeshBuilder::bisect(const std::vector<int32_t>& faces) {
  FLEXI_ASSERT(faces.size() >= 2, "bisect needs two faces");
  const int32_t stamp = mark(faces);
  const size_t n = faces.size();
  for (size_t i = 0; i < n; ++i) index_[faces[i]] = static_cast<int32_t>(i);
  auto centroid = [&](int32_t f) {
    return ((mesh_.positions.row(mesh_.faces(f, 0)) + mesh_.positions.row(mesh_.faces(f, 1)) +
             mesh_.positions.row(mesh_.faces(f, 2))) /
            3.0)
        .eval();
  };
  std::vector<double> dist(n);
  std::vector<int32_t> label(n);
  auto dijkstra = [&](const std::vector<int32_t>& seeds) {
    std::fill(dist.begin(), dist.end(), std::numeric_limits<double>::infinity());
    std::fill(label.begin(), label.end(), 0);
    using Item = std::pair<double, int32_t>;
    std::priority_queue<Item, std::vector<Item>, std::greater<>> queue;
    for (size_t s = 0; s < seeds.size(); ++s) {
      dist[seeds[s]] = 0.0;
      label[seeds[s]] = static_cast<int32_t>(s);
      queue.emplace(0.0, seeds[s]);
    }
    while (!queue.empty()) {
      const auto [d, i] = queue.top();
      queue.pop();
      if (d > dist[i]) continue;
      const int32_t f = faces[i];
      for (int k = 0; k < 3; ++k) {
        const int32_t g = adj_.neighbor(f, k);
        if (!inSet(g, stamp)) continue;
        const int32_t j = index_[g];
        const double nd = d + (centroid(f) - centroid(g)).norm();
        if (nd < dist[j]) {
          dist[j] = nd;
          label[j] = label[i];
          queue.emplace(nd, j);
        }
      }
    }
  };
  auto farthest = [&]() {
    int32_t best = 0;
    for (size_t i = 0; i < n; ++i)
      if (dist[i] > dist[best] && std::isfinite(dist[i])) best = static_cast<int32_t>(i);
    return best;
  };
  dijkstra({0});
  const int32_t a = farthest();
  dijkstra({a});
  int32_t b = farthest();
  if (b == a) b = a == 0 ? 1 : 0;
  dijkstra({a, b});
  std::pair<std::vector<int32_t>, std::vector<int32_t>> halves;
  for (size_t i = 0; i < n; ++i) (label[i] == 0 ? halves.first : halves.second).push_back(faces[i]);
  return halves;
}

}  // namespace flexi
