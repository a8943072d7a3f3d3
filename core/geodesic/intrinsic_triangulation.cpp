#include "core/geodesic/intrinsic_triangulation.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <numeric>
#include <string>

namespace flexi {

namespace {

Status validateInput(const Positions& V, const Triangles& F) {
  if (V.rows() == 0) return invalidArgument("mesh has no vertices");
  if (F.rows() == 0) return invalidArgument("mesh has no faces");
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (!V.row(v).allFinite()) return invalidArgument("vertex " + std::to_string(v) + " has a non-finite coordinate");
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (F(f, k) < 0 || F(f, k) >= V.rows())
        return invalidArgument("vertex index of face " + std::to_string(f) + " corner " + std::to_string(k) + " is " +
                               std::to_string(F(f, k)) + ", outside [0, " + std::to_string(V.rows()) + ")");
  return Status::ok();
}

int32_t findRoot(std::vector<int32_t>& parent, int32_t x) {
  while (parent[static_cast<size_t>(x)] != x) {
    parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
    x = parent[static_cast<size_t>(x)];
  }
  return x;
}

}  // namespace

double triangleAreaFromLengths(double a, double b, double c) {
  // Kahan, "Miscalculating Area and Angles of a Needle-like Triangle": sort a >= b >= c and keep
  // the parentheses; accurate to a few ulps even for needles.
  if (a < b) std::swap(a, b);
  if (a < c) std::swap(a, c);
  if (b < c) std::swap(b, c);
  const double q = (c - (a - b));
  if (!(q > 0.0) || !(c > 0.0)) return 0.0;
  const double p = (a + (b + c)) * q * (c + (a - b)) * (a + (b - c));
  return p > 0.0 ? 0.25 * std::sqrt(p) : 0.0;
}

double IntrinsicTriangulation::area(int32_t f) const {
  const size_t h = 3 * static_cast<size_t>(f);
  return triangleAreaFromLengths(length_[h], length_[h + 1], length_[h + 2]);
}

double IntrinsicTriangulation::cotOpposite(int32_t h) const {
  const double a = length(h), b = length(next(h)), c = length(prev(h));
  // A face with no area cannot be produced (mollification margin, convex flips); the floor only
  // keeps a rounding accident finite.
  const double A = std::max(triangleAreaFromLengths(a, b, c), 1e-300);
  return (b * b + c * c - a * a) / (4.0 * A);
}

Expected<IntrinsicTriangulation> IntrinsicTriangulation::create(const Positions& V, const Triangles& F,
                                                                const IntrinsicTriangulationOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  FLEXI_RETURN_IF_ERROR(validateInput(V, F));
  if (!(options.mollify_factor >= 0.0) || !std::isfinite(options.mollify_factor))
    return invalidArgument("mollify_factor must be finite and >= 0");
  if (!(options.delaunay_tolerance >= 0.0) || !std::isfinite(options.delaunay_tolerance))
    return invalidArgument("delaunay_tolerance must be finite and >= 0");
  if (!(options.max_flips_per_edge >= 0.0)) return invalidArgument("max_flips_per_edge must be >= 0");

  IntrinsicTriangulation T;
  IntrinsicTriangulationStats& st = T.stats_;
  const int32_t nv = static_cast<int32_t>(V.rows());
  T.num_vertices_ = nv;

  // 1. Faces that span a triangle.
  std::vector<int32_t> faces;  // input face indices kept
  faces.reserve(static_cast<size_t>(F.rows()));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    if (F(f, 0) == F(f, 1) || F(f, 1) == F(f, 2) || F(f, 2) == F(f, 0))
      ++st.dropped_faces;
    else
      faces.push_back(static_cast<int32_t>(f));
  }
  if (faces.empty())
    return failedPrecondition("all " + std::to_string(F.rows()) + " faces have a repeated vertex index");
  const int32_t nf = static_cast<int32_t>(faces.size());
  const size_t nh = 3 * static_cast<size_t>(nf);
  auto corner = [&](size_t ih) { return F(faces[ih / 3], static_cast<Eigen::Index>(ih % 3)); };
  auto tip = [&](size_t ih) { return F(faces[ih / 3], static_cast<Eigen::Index>((ih + 1) % 3)); };

  // Undirected edges: input halfedges grouped by (lo, hi) = (min, max) vertex — a counting sort on
  // lo, then a sort of each (short) bucket on hi.
  std::vector<int32_t> lo(nh), hi(nh);
  for (size_t ih = 0; ih < nh; ++ih) {
    lo[ih] = std::min(corner(ih), tip(ih));
    hi[ih] = std::max(corner(ih), tip(ih));
  }
  std::vector<int32_t> bucket_start(static_cast<size_t>(nv) + 1, 0);
  for (size_t ih = 0; ih < nh; ++ih) ++bucket_start[static_cast<size_t>(lo[ih]) + 1];
  std::partial_sum(bucket_start.begin(), bucket_start.end(), bucket_start.begin());
  std::vector<int32_t> by_edge(nh);
  {
    std::vector<int32_t> fill(bucket_start.begin(), bucket_start.end() - 1);
    for (size_t ih = 0; ih < nh; ++ih)
      by_edge[static_cast<size_t>(fill[static_cast<size_t>(lo[ih])]++)] = static_cast<int32_t>(ih);
  }
  for (int32_t v = 0; v < nv; ++v)
    std::sort(by_edge.begin() + bucket_start[v], by_edge.begin() + bucket_start[v + 1], [&](int32_t a, int32_t b) {
      return hi[static_cast<size_t>(a)] != hi[static_cast<size_t>(b)]
                 ? hi[static_cast<size_t>(a)] < hi[static_cast<size_t>(b)]
                 : a < b;
    });
  // Edge e holds by_edge[edge_start[e] .. edge_start[e + 1]).
  std::vector<int32_t> edge_start;
  edge_start.reserve(nh / 2 + 2);
  std::vector<int32_t> edge_of(nh);
  for (size_t p = 0; p < nh; ++p) {
    const size_t ih = static_cast<size_t>(by_edge[p]);
    const size_t prev = p > 0 ? static_cast<size_t>(by_edge[p - 1]) : 0;
    if (p == 0 || lo[ih] != lo[prev] || hi[ih] != hi[prev]) edge_start.push_back(static_cast<int32_t>(p));
    edge_of[ih] = static_cast<int32_t>(edge_start.size()) - 1;
  }
  const int32_t ne = static_cast<int32_t>(edge_start.size());
  edge_start.push_back(static_cast<int32_t>(nh));

  // 2. Lengths, and the mean edge length over the faces (each face its three edges).
  std::vector<double> edge_len(static_cast<size_t>(ne));
  for (int32_t e = 0; e < ne; ++e) {
    const size_t ih = static_cast<size_t>(by_edge[static_cast<size_t>(edge_start[e])]);
    edge_len[static_cast<size_t>(e)] = (V.row(corner(ih)) - V.row(tip(ih))).norm();
  }
  double sum = 0.0;
  for (size_t ih = 0; ih < nh; ++ih) sum += edge_len[static_cast<size_t>(edge_of[ih])];
  T.mean_input_edge_ = sum / static_cast<double>(nh);

  // 3. Mollification.
  if (!(T.mean_input_edge_ > 0.0) || !std::isfinite(T.mean_input_edge_))
    return failedPrecondition("every edge of the mesh has zero length");
  const double eps = options.mollify_factor * T.mean_input_edge_;
  double delta = 0.0;
  for (int32_t q = 0; q < nf; ++q) {
    const double l[3] = {edge_len[static_cast<size_t>(edge_of[3 * q])],
                         edge_len[static_cast<size_t>(edge_of[3 * q + 1])],
                         edge_len[static_cast<size_t>(edge_of[3 * q + 2])]};
    for (int k = 0; k < 3; ++k) {
      const double margin = l[(k + 1) % 3] + l[(k + 2) % 3] - l[k];
      if (options.mollify_factor > 0.0) delta = std::max(delta, eps - margin);
    }
  }
  st.mollify_delta = delta;

  // 4. Face components through edges; which need the tufted cover.
  std::vector<int32_t> parent(static_cast<size_t>(nf));
  std::iota(parent.begin(), parent.end(), 0);
  for (int32_t e = 0; e < ne; ++e)
    for (int32_t p = edge_start[e] + 1; p < edge_start[e + 1]; ++p) {
      const int32_t a = findRoot(parent, by_edge[static_cast<size_t>(p) - 1] / 3);
      const int32_t b = findRoot(parent, by_edge[static_cast<size_t>(p)] / 3);
      if (a != b) parent[static_cast<size_t>(std::max(a, b))] = std::min(a, b);
    }
  std::vector<uint8_t> needs_cover(static_cast<size_t>(nf), 0);  // indexed by root
  for (int32_t e = 0; e < ne; ++e) {
    const int32_t count = edge_start[e + 1] - edge_start[e];
    const int32_t h0 = by_edge[static_cast<size_t>(edge_start[e])];
    bool manifold = false;
    if (count == 1) {
      ++st.boundary_edges;
    } else if (count > 2) {
      ++st.nonmanifold_edges;
    } else if (corner(static_cast<size_t>(h0)) ==
               corner(static_cast<size_t>(by_edge[static_cast<size_t>(edge_start[e]) + 1]))) {
      ++st.misoriented_edges;
    } else {
      manifold = true;
    }
    if (!manifold) needs_cover[static_cast<size_t>(findRoot(parent, h0 / 3))] = 1;
  }
  for (int32_t q = 0; q < nf; ++q)
    if (findRoot(parent, q) == q) {
      ++st.components;
      if (needs_cover[static_cast<size_t>(q)]) ++st.tufted_components;
    }

  // Cover faces: one per face of a plain component, a front and a back per face of a tufted one.
  // Back face corners are (c0, c2, c1), so the reverse of input halfedge k sits at back slot 2 − k.
  std::vector<int32_t> front(static_cast<size_t>(nf)), back(static_cast<size_t>(nf), -1);
  int32_t ncover = 0;
  for (int32_t q = 0; q < nf; ++q) {
    front[static_cast<size_t>(q)] = ncover++;
    if (needs_cover[static_cast<size_t>(findRoot(parent, q))]) back[static_cast<size_t>(q)] = ncover++;
  }
  const size_t nch = 3 * static_cast<size_t>(ncover);
  T.vertex_.resize(nch);
  T.twin_.assign(nch, -1);
  T.length_.resize(nch);
  T.tufted_.assign(static_cast<size_t>(ncover), 0);
  for (int32_t q = 0; q < nf; ++q) {
    const int32_t f = faces[static_cast<size_t>(q)];
    const size_t fr = 3 * static_cast<size_t>(front[static_cast<size_t>(q)]);
    for (int k = 0; k < 3; ++k) {
      T.vertex_[fr + k] = F(f, k);
      T.length_[fr + k] = edge_len[static_cast<size_t>(edge_of[3 * static_cast<size_t>(q) + k])] + delta;
    }
    if (back[static_cast<size_t>(q)] >= 0) {
      const size_t bk = 3 * static_cast<size_t>(back[static_cast<size_t>(q)]);
      T.vertex_[bk] = F(f, 0);
      T.vertex_[bk + 1] = F(f, 2);
      T.vertex_[bk + 2] = F(f, 1);
      for (int k = 0; k < 3; ++k) T.length_[bk + (2 - k)] = T.length_[fr + k];
      T.tufted_[static_cast<size_t>(front[static_cast<size_t>(q)])] = 1;
      T.tufted_[static_cast<size_t>(back[static_cast<size_t>(q)])] = 1;
    }
  }
  auto frontHalfedge = [&](int32_t ih) { return 3 * front[static_cast<size_t>(ih / 3)] + ih % 3; };
  auto backHalfedge = [&](int32_t ih) { return 3 * back[static_cast<size_t>(ih / 3)] + (2 - ih % 3); };

  // Gluing.
  struct Incident {
    double angle;
    int32_t plus;   // the cover halfedge running i → j (the side facing increasing angle)
    int32_t minus;  // the cover halfedge running j → i
  };
  std::vector<Incident> around;
  for (int32_t e = 0; e < ne; ++e) {
    const int32_t b = edge_start[e], count = edge_start[e + 1] - b;
    const int32_t h0 = by_edge[static_cast<size_t>(b)];
    if (back[static_cast<size_t>(h0 / 3)] < 0) {  // plain component: an oriented manifold pair
      const int32_t h1 = by_edge[static_cast<size_t>(b) + 1];
      T.twin_[static_cast<size_t>(frontHalfedge(h0))] = frontHalfedge(h1);
      T.twin_[static_cast<size_t>(frontHalfedge(h1))] = frontHalfedge(h0);
      continue;
    }
    const int32_t i = lo[static_cast<size_t>(h0)], j = hi[static_cast<size_t>(h0)];
    const Eigen::Vector3d pi = V.row(i).transpose();
    const Eigen::Vector3d d = V.row(j).transpose() - pi;
    // A basis of the plane orthogonal to the edge (the angular sort only matters for three or
    // more faces; with two or one every order glues the same way).
    Eigen::Vector3d u = d.unitOrthogonal(), w = d.normalized().cross(u);
    around.clear();
    for (int32_t p = b; p < b + count; ++p) {
      const int32_t ih = by_edge[static_cast<size_t>(p)];
      const int32_t opposite = F(faces[static_cast<size_t>(ih / 3)], (ih % 3 + 2) % 3);
      const Eigen::Vector3d r = V.row(opposite).transpose() - pi;
      const double angle = count > 2 ? std::atan2(r.dot(w), r.dot(u)) : 0.0;
      const bool forward = corner(static_cast<size_t>(ih)) == i;
      around.push_back(
          {angle, forward ? frontHalfedge(ih) : backHalfedge(ih), forward ? backHalfedge(ih) : frontHalfedge(ih)});
    }
    std::stable_sort(around.begin(), around.end(),
                     [](const Incident& x, const Incident& y) { return x.angle < y.angle; });
    for (int32_t a = 0; a < count; ++a) {
      const int32_t plus = around[static_cast<size_t>(a)].plus;
      const int32_t minus = around[static_cast<size_t>((a + 1) % count)].minus;
      T.twin_[static_cast<size_t>(plus)] = minus;
      T.twin_[static_cast<size_t>(minus)] = plus;
    }
  }
  for (size_t h = 0; h < nch; ++h) FLEXI_ASSERT(T.twin_[h] >= 0, "intrinsic triangulation: an unglued halfedge");
  for (int32_t q = 0; q < nf; ++q)
    if (!(T.area(front[static_cast<size_t>(q)]) > 0.0))  // without mollification, or if rounding swallowed δ
      return failedPrecondition(
          "face " + std::to_string(faces[static_cast<size_t>(q)]) + " has no area" +
          (options.mollify_factor > 0.0 ? " after mollification" : " and mollification is disabled"));

  // 5. Delaunay flips, first-in first-out from every edge (Fisher et al. 2007, Algorithm 1).
  // pending[h]: an entry for slot h is queued. An edge may move to other slots when a
  // neighbouring edge flips; queued entries test whatever edge occupies their slot, and every
  // moved edge is queued again, so no edge is missed.
  std::vector<uint8_t> pending(nch, 0);
  std::deque<int32_t> queue;
  for (size_t h = 0; h < nch; ++h)
    if (static_cast<int32_t>(h) < T.twin_[h]) {
      queue.push_back(static_cast<int32_t>(h));
      pending[h] = 1;
    }
  const double max_flips = options.max_flips_per_edge * static_cast<double>(nch / 2);
  auto push = [&](int32_t h) {
    if (pending[static_cast<size_t>(h)] || pending[static_cast<size_t>(T.twin_[static_cast<size_t>(h)])]) return;
    pending[static_cast<size_t>(h)] = 1;
    queue.push_back(h);
  };
  const double tol = options.delaunay_tolerance;
  while (!queue.empty()) {
    const int32_t a0 = queue.front();
    queue.pop_front();
    pending[static_cast<size_t>(a0)] = 0;
    const int32_t b0 = T.twin(a0);
    if (a0 / 3 == b0 / 3) continue;  // both sides on one face: not flippable (and not needed)
    const double ca = T.cotOpposite(a0), cb = T.cotOpposite(b0);
    if (!(ca + cb < -tol * (1.0 + std::abs(ca) + std::abs(cb)))) continue;
    if (static_cast<double>(st.flips) >= max_flips) {
      st.flip_limit_hit = true;
      break;
    }
    const int32_t a1 = next(a0), a2 = next(a1), b1 = next(b0), b2 = next(b1);
    const int32_t vi = T.vertex(a0), vj = T.vertex(a1), vk = T.vertex(a2), vl = T.vertex(b2);
    const double lij = T.length(a0), ljk = T.length(a1), lki = T.length(a2), lil = T.length(b1), llj = T.length(b2);
    // Planar layout: i at the origin, j on +x, k above, l below; the new edge is |k − l|.
    const double Aa = triangleAreaFromLengths(lij, ljk, lki), Ab = triangleAreaFromLengths(lij, lil, llj);
    const double xk = (lij * lij + lki * lki - ljk * ljk) / (2.0 * lij), yk = 2.0 * Aa / lij;
    const double xl = (lij * lij + lil * lil - llj * llj) / (2.0 * lij), yl = 2.0 * Ab / lij;
    const double lkl = std::hypot(xk - xl, yk + yl);
    if (!std::isfinite(lkl) || !(lkl > 0.0) || !(triangleAreaFromLengths(lkl, llj, ljk) > 0.0) ||
        !(triangleAreaFromLengths(lkl, lki, lil) > 0.0))
      continue;  // rounding left no room for a valid flip; the edge stays
    // Old slot → new slot of the four outer halfedges: a1 → a2, a2 → b1, b1 → b2, b2 → a1.
    auto moved = [&](int32_t h) {
      if (h == a1) return a2;
      if (h == a2) return b1;
      if (h == b1) return b2;
      if (h == b2) return a1;
      return h;
    };
    const int32_t ta1 = moved(T.twin(a1)), ta2 = moved(T.twin(a2)), tb1 = moved(T.twin(b1)), tb2 = moved(T.twin(b2));
    // A' = (k, l, j), B' = (l, k, i).
    T.vertex_[static_cast<size_t>(a0)] = vk;
    T.vertex_[static_cast<size_t>(a1)] = vl;
    T.vertex_[static_cast<size_t>(a2)] = vj;
    T.vertex_[static_cast<size_t>(b0)] = vl;
    T.vertex_[static_cast<size_t>(b1)] = vk;
    T.vertex_[static_cast<size_t>(b2)] = vi;
    T.length_[static_cast<size_t>(a0)] = lkl;
    T.length_[static_cast<size_t>(b0)] = lkl;
    T.length_[static_cast<size_t>(a1)] = llj;
    T.length_[static_cast<size_t>(a2)] = ljk;
    T.length_[static_cast<size_t>(b1)] = lki;
    T.length_[static_cast<size_t>(b2)] = lil;
    const std::pair<int32_t, int32_t> glue[4] = {{a2, ta1}, {b1, ta2}, {b2, tb1}, {a1, tb2}};
    for (const auto& [h, t] : glue) {
      T.twin_[static_cast<size_t>(h)] = t;
      T.twin_[static_cast<size_t>(t)] = h;
    }
    ++st.flips;
    for (const int32_t h : {a1, a2, b1, b2}) push(h);
  }
  st.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return T;
}

}  // namespace flexi
