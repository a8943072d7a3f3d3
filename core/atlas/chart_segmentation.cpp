#include "core/atlas/chart_segmentation.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <queue>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

namespace flexi {

namespace {

double angleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.dot(b), -1.0, 1.0));
}

// A cone of directions: every normal of a chart is within `angle` of `axis` (unit).
struct Cone {
  Eigen::Vector3d axis = Eigen::Vector3d::Zero();
  double angle = 0.0;  // radians
};

// The smallest cone containing both (exact for circular cones).
Cone coneUnion(const Cone& a, const Cone& b) {
  const double phi = angleBetween(a.axis, b.axis);
  if (phi + b.angle <= a.angle) return a;
  if (phi + a.angle <= b.angle) return b;
  Cone u;
  u.angle = 0.5 * (phi + a.angle + b.angle);
  const Eigen::Vector3d perp = b.axis - a.axis.dot(b.axis) * a.axis;
  if (!(perp.norm() > 1e-12) || u.angle >= std::numbers::pi / 2) {
    u.axis = a.axis;
    u.angle = std::max(u.angle, phi + b.angle);  // conservative when the axes are (anti)parallel
    return u;
  }
  const double r = u.angle - a.angle;  // rotate a's axis towards b's by r
  u.axis = (std::cos(r) * a.axis + std::sin(r) * perp.normalized()).normalized();
  return u;
}

struct ChartInfo {
  Cone cone;
  double area = 0.0;
  std::unordered_map<int32_t, double> shared;  // neighbouring chart -> shared boundary length
};

struct Candidate {
  double cost;
  int32_t face;
  int32_t chart;
  bool operator>(const Candidate& o) const { return cost > o.cost; }
};

// A binary min-heap on a reused vector.
class CandidateHeap {
 public:
  void push(const Candidate& c) {
    items_.push_back(c);
    std::push_heap(items_.begin(), items_.end(), std::greater<>());
  }
  Candidate pop() {
    std::pop_heap(items_.begin(), items_.end(), std::greater<>());
    const Candidate c = items_.back();
    items_.pop_back();
    return c;
  }
  bool empty() const { return items_.empty(); }
  void clear() { items_.clear(); }

 private:
  std::vector<Candidate> items_;
};

class Segmenter {
 public:
  Segmenter(const Positions& positions, const Triangles& faces, const ChartAdjacency& adjacency,
            const ChartSegmentationOptions& options)
      : adj_(adjacency), options_(options) {
    const Eigen::Index nf = faces.rows();
    normal_.resize(nf);
    area_.assign(static_cast<size_t>(nf), 0.0);
    edge_.assign(static_cast<size_t>(3 * nf), 0.0);
    perimeter_.assign(static_cast<size_t>(nf), 0.0);
    for (Eigen::Index f = 0; f < nf; ++f) {
      const Eigen::Vector3d p[3] = {positions.row(faces(f, 0)).transpose(), positions.row(faces(f, 1)).transpose(),
                                    positions.row(faces(f, 2)).transpose()};
      const Eigen::Vector3d cross = (p[1] - p[0]).cross(p[2] - p[0]);
      area_[f] = 0.5 * cross.norm();
      normal_[f] = adj_.degenerate[f] ? Eigen::Vector3d::Zero() : Eigen::Vector3d(cross.normalized());
      for (int k = 0; k < 3; ++k) {
        edge_[3 * f + k] = (p[(k + 1) % 3] - p[k]).norm();
        perimeter_[f] += edge_[3 * f + k];
      }
    }
    cos_max_ = std::cos(options.max_cone_angle_deg * std::numbers::pi / 180.0);
    cos_notch_ =
        std::cos(std::max(options.max_cone_angle_deg, options.small_chart_cone_deg) * std::numbers::pi / 180.0);
    chart_.assign(static_cast<size_t>(nf), -1);
  }

  Status run(ChartSegmentation& out) {
    const ProgressRange progress(&options_.progress, 0.0f, 1.0f);
    const float steps = 1.0f + static_cast<float>(options_.relaxation_iterations);
    int32_t count = growRemaining(0);
    FLEXI_RETURN_IF_ERROR(progress.check(1.0f / steps));
    for (int it = 0; it < options_.relaxation_iterations; ++it) {
      std::vector<int32_t> seeds;
      std::vector<Eigen::Vector3d> proxies;
      centres(count, seeds, proxies);
      std::fill(chart_.begin(), chart_.end(), -1);
      count = growTogether(seeds, proxies);
      count = growRemaining(count);
      FLEXI_RETURN_IF_ERROR(progress.check((2.0f + static_cast<float>(it)) / steps));
    }
    count = merge(count);
    out.chart.resize(static_cast<Eigen::Index>(chart_.size()));
    for (size_t f = 0; f < chart_.size(); ++f) out.chart[static_cast<Eigen::Index>(f)] = chart_[f];
    out.num_charts = count;
    return Status::ok();
  }

 private:
  // Growth cost of face g for chart c with mean normal `mean` (unit).
  double cost(int32_t g, int32_t c, const Eigen::Vector3d& mean) const {
    double shared = 0.0;
    for (int k = 0; k < 3; ++k) {
      const int32_t h = adj_.neighbor(g, k);
      if (h >= 0 && chart_[h] == c) shared += edge_[3 * g + k];
    }
    const double boundary = perimeter_[g] > 0.0 ? (perimeter_[g] - 2.0 * shared) / perimeter_[g] : 0.0;
    return (1.0 - normal_[g].dot(mean)) + options_.compactness_weight * boundary;
  }

  // Whether face g may join chart c of mean normal `mean`: within the cone, or within the wider
  // small-chart cone when two or three of its edges border the chart. Such a notch left out would
  // make the chart wrap around a vertex by more than 2π where the surface is noisy, which no
  // flattening can lay out without overlap.
  bool admissible(int32_t g, int32_t c, const Eigen::Vector3d& mean) const {
    const double d = normal_[g].dot(mean);
    if (d >= cos_max_) return true;
    if (d < cos_notch_) return false;
    int shared = 0;
    for (int k = 0; k < 3; ++k) {
      const int32_t h = adj_.neighbor(g, k);
      shared += h >= 0 && chart_[h] == c ? 1 : 0;
    }
    return shared >= 2;
  }

  void pushNeighbors(int32_t f, int32_t c, const Eigen::Vector3d& mean) {
    for (int k = 0; k < 3; ++k) {
      const int32_t g = adj_.neighbor(f, k);
      if (g >= 0 && chart_[g] < 0) heap_.push({cost(g, c, mean), g, c});
    }
  }

  // One chart at a time from every still unassigned face in index order; the mean normal follows
  // the chart as it grows (costs are re-evaluated when popped). Returns the new chart count.
  int32_t growRemaining(int32_t count) {
    const int32_t nf = static_cast<int32_t>(chart_.size());
    for (int32_t seed = 0; seed < nf; ++seed) {
      if (chart_[seed] >= 0 || adj_.degenerate[seed]) continue;
      const int32_t c = count++;
      chart_[seed] = c;
      Eigen::Vector3d sum = area_[seed] * normal_[seed];
      heap_.clear();
      pushNeighbors(seed, c, normal_[seed]);
      while (!heap_.empty()) {
        const Candidate cand = heap_.pop();
        if (chart_[cand.face] >= 0) continue;
        const Eigen::Vector3d mean = sum.normalized();
        if (!admissible(cand.face, c, mean)) continue;  // reconsidered if a neighbour joins later
        const double now = cost(cand.face, c, mean);
        if (now > cand.cost + 1e-12) {
          heap_.push({now, cand.face, c});
          continue;
        }
        chart_[cand.face] = c;
        sum += area_[cand.face] * normal_[cand.face];
        pushNeighbors(cand.face, c, sum.normalized());
      }
    }
    return count;
  }

  // All charts at once from their seeds with fixed proxy normals (a Lloyd step). A stale queued
  // cost only overestimates (the shared perimeter grows), and a fresh entry is queued whenever a
  // neighbour joins, so no re-evaluation is needed. Returns the chart count (= seeds).
  int32_t growTogether(const std::vector<int32_t>& seeds, const std::vector<Eigen::Vector3d>& proxies) {
    heap_.clear();
    const int32_t count = static_cast<int32_t>(seeds.size());
    for (int32_t c = 0; c < count; ++c) chart_[seeds[c]] = c;
    for (int32_t c = 0; c < count; ++c) pushNeighbors(seeds[c], c, proxies[c]);
    while (!heap_.empty()) {
      const Candidate cand = heap_.pop();
      if (chart_[cand.face] >= 0) continue;
      if (!admissible(cand.face, cand.chart, proxies[cand.chart])) continue;
      chart_[cand.face] = cand.chart;
      pushNeighbors(cand.face, cand.chart, proxies[cand.chart]);
    }
    return count;
  }

  // Greedy merging, smallest chart (by area) first, into the neighbour sharing the longest
  // boundary whose union keeps all normals in a cone of max_cone_angle_deg, or of
  // small_chart_cone_deg when the chart is at most small_chart_area_ratio of that neighbour's area.
  // Growth leaves such charts behind: fragments between charts whose proxies a noisy normal
  // misses, and neighbours that one seed could have grown. A fragment stretched by a wider cone
  // costs little; its gutter costs as much as a large chart's perimeter.
  // Returns the new chart count; charts are relabelled 0.. in order of their lowest face.
  int32_t merge(int32_t count) {
    const int32_t nf = static_cast<int32_t>(chart_.size());
    std::vector<ChartInfo> info(static_cast<size_t>(count));
    for (int32_t f = 0; f < nf; ++f) {
      const int32_t c = chart_[f];
      if (c < 0) continue;
      info[c].cone.axis += area_[f] * normal_[f];
      info[c].area += area_[f];
    }
    for (ChartInfo& ci : info) ci.cone.axis.normalize();
    for (int32_t f = 0; f < nf; ++f) {
      const int32_t c = chart_[f];
      if (c < 0) continue;
      info[c].cone.angle = std::max(info[c].cone.angle, angleBetween(normal_[f], info[c].cone.axis));
      for (int k = 0; k < 3; ++k) {
        const int32_t g = adj_.neighbor(f, k);
        if (g >= 0 && chart_[g] != c) info[c].shared[chart_[g]] += edge_[3 * f + k];
      }
    }
    const double big_limit = options_.max_cone_angle_deg * std::numbers::pi / 180.0;
    const double small_limit = std::max(big_limit, options_.small_chart_cone_deg * std::numbers::pi / 180.0);
    std::vector<int32_t> parent(static_cast<size_t>(count));
    for (int32_t c = 0; c < count; ++c) parent[c] = c;
    using Entry = std::pair<double, int32_t>;  // (area, chart)
    std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
    for (int32_t c = 0; c < count; ++c) queue.emplace(info[c].area, c);
    while (!queue.empty()) {
      const auto [area, a] = queue.top();
      queue.pop();
      if (parent[a] != a || info[a].area != area) continue;  // merged away, or a stale entry
      int32_t best = -1;
      double best_length = -1.0;
      Cone best_cone;
      for (const auto& [b, length] : info[a].shared) {
        if (length <= best_length) continue;
        const Cone u = coneUnion(info[a].cone, info[b].cone);
        const bool small = area <= options_.small_chart_area_ratio * info[b].area;
        if (u.angle > (small ? small_limit : big_limit)) continue;
        best = b;
        best_length = length;
        best_cone = u;
      }
      if (best < 0) continue;
      // a joins best: union of the neighbour tables, with a's neighbours pointing to best.
      ChartInfo& into = info[best];
      for (const auto& [n, length] : info[a].shared) {
        if (n == best) continue;
        into.shared[n] += length;
        auto& other = info[n].shared;
        other.erase(a);
        other[best] += length;
      }
      into.shared.erase(a);
      into.cone = best_cone;
      into.area += info[a].area;
      info[a].shared.clear();
      parent[a] = best;
      queue.emplace(into.area, best);
    }
    std::vector<int32_t> label(static_cast<size_t>(count), -1);
    int32_t next = 0;
    for (int32_t f = 0; f < nf; ++f) {
      if (chart_[f] < 0) continue;
      int32_t r = chart_[f];
      while (parent[r] != r) r = parent[r];
      if (label[r] < 0) label[r] = next++;
      chart_[f] = label[r];
    }
    return next;
  }

  // Per chart: the area-weighted mean normal, and the face farthest (in face steps) from the
  // chart's boundary, ties going to the face whose normal is closest to the mean.
  void centres(int32_t count, std::vector<int32_t>& seeds, std::vector<Eigen::Vector3d>& proxies) const {
    const int32_t nf = static_cast<int32_t>(chart_.size());
    std::vector<Eigen::Vector3d> sum(static_cast<size_t>(count), Eigen::Vector3d::Zero());
    for (int32_t f = 0; f < nf; ++f)
      if (chart_[f] >= 0) sum[chart_[f]] += area_[f] * normal_[f];
    proxies.resize(static_cast<size_t>(count));
    for (int32_t c = 0; c < count; ++c) proxies[c] = sum[c].normalized();

    // Multi-source BFS from every chart's boundary faces, staying inside charts.
    std::vector<int32_t> depth(static_cast<size_t>(nf), -1);
    std::vector<int32_t> queue;
    queue.reserve(static_cast<size_t>(nf));
    for (int32_t f = 0; f < nf; ++f) {
      if (chart_[f] < 0) continue;
      for (int k = 0; k < 3; ++k) {
        const int32_t g = adj_.neighbor(f, k);
        if (g < 0 || chart_[g] != chart_[f]) {
          depth[f] = 0;
          queue.push_back(f);
          break;
        }
      }
    }
    for (size_t head = 0; head < queue.size(); ++head) {
      const int32_t f = queue[head];
      for (int k = 0; k < 3; ++k) {
        const int32_t g = adj_.neighbor(f, k);
        if (g >= 0 && depth[g] < 0 && chart_[g] == chart_[f]) {
          depth[g] = depth[f] + 1;
          queue.push_back(g);
        }
      }
    }
    seeds.assign(static_cast<size_t>(count), -1);
    std::vector<double> best_dot(static_cast<size_t>(count), -2.0);
    for (int32_t f = 0; f < nf; ++f) {
      const int32_t c = chart_[f];
      if (c < 0) continue;
      const int32_t s = seeds[c];
      const double d = normal_[f].dot(proxies[c]);
      if (s < 0 || depth[f] > depth[s] || (depth[f] == depth[s] && d > best_dot[c])) {
        seeds[c] = f;
        best_dot[c] = d;
      }
    }
  }

  const ChartAdjacency& adj_;
  const ChartSegmentationOptions& options_;
  std::vector<Eigen::Vector3d> normal_;
  std::vector<double> area_, edge_, perimeter_;
  double cos_max_ = 0.0, cos_notch_ = 0.0;
  std::vector<int32_t> chart_;
  CandidateHeap heap_;
};

}  // namespace

Expected<ChartSegmentation> segmentCharts(const Positions& positions, const Triangles& faces,
                                          const ChartAdjacency& adjacency, const ChartSegmentationOptions& options) {
  if (!(options.max_cone_angle_deg > 0.0 && options.max_cone_angle_deg < 90.0))
    return invalidArgument("max_cone_angle_deg must be in (0, 90), got " + std::to_string(options.max_cone_angle_deg));
  if (options.relaxation_iterations < 0 || options.relaxation_iterations > 100)
    return invalidArgument("relaxation_iterations must be in [0, 100], got " +
                           std::to_string(options.relaxation_iterations));
  if (!(options.compactness_weight >= 0.0 && std::isfinite(options.compactness_weight)))
    return invalidArgument("compactness_weight must be finite and >= 0");
  if (!(options.small_chart_area_ratio >= 0.0 && options.small_chart_area_ratio <= 1.0))
    return invalidArgument("small_chart_area_ratio must be in [0, 1]");
  if (!(options.small_chart_cone_deg >= options.max_cone_angle_deg && options.small_chart_cone_deg < 90.0))
    return invalidArgument("small_chart_cone_deg must be in [max_cone_angle_deg, 90), got " +
                           std::to_string(options.small_chart_cone_deg));
  if (adjacency.neighbor.rows() != faces.rows() || adjacency.degenerate.size() != static_cast<size_t>(faces.rows()))
    return invalidArgument("chart adjacency does not match the faces");
  ChartSegmentation out;
  Segmenter segmenter(positions, faces, adjacency, options);
  FLEXI_RETURN_IF_ERROR(segmenter.run(out));
  return out;
}

}  // namespace flexi
