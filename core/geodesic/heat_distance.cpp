#include "core/geodesic/heat_distance.h"

#include <cholmod.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <functional>
#include <limits>
#include <queue>
#include <string>
#include <utility>

#include "core/common/cholmod_common.h"
#include "core/common/huge_pages.h"

namespace flexi {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// The backward-Euler heat kernel decays by roughly e^{-1} per edge length when t = h², so on a
// mesh a thousand edges across the far field is ~1e-430 of the source value: below the double
// range. Scaling the initial heat so that u peaks near 1e250 (instead of ~1/h²) buys 250 decades;
// X = −∇u/|∇u| does not depend on the scale, and the gradient step rescales each face by its
// largest corner value so nothing overflows. The bound keeps every intermediate of the
// triangular solves below ~1e250 · max(√t, 1/√t) for any sane unit.
constexpr double kHeatPeak = 1e250;
// Heat below this is treated as underflowed (it sits just above the subnormal range, where
// doubles lose precision). Beyond about 1,300 edge lengths from the source at t = h² even the
// scaled heat underflows; those vertices are then reached by the Dijkstra relaxation instead.
constexpr double kHeatFloor = 1e-290;

// Fill-reducing ordering: AMD is fast to compute and as good as METIS on small meshes; nested
// dissection (METIS) wins for large ones.
constexpr int32_t kMetisMinVertices = 50000;
constexpr int32_t kSupernodalMinVertices = 20000;

// Symmetric matrix sharing the pattern of `pattern` (compressed column, full storage) as a
// CHOLMOD view using the lower triangle.
cholmod_sparse viewLower(const Eigen::SparseMatrix<double>& pattern, double* values) {
  cholmod_sparse s;
  std::memset(&s, 0, sizeof s);
  s.nrow = static_cast<size_t>(pattern.rows());
  s.ncol = static_cast<size_t>(pattern.cols());
  s.nzmax = static_cast<size_t>(pattern.nonZeros());
  s.p = const_cast<int*>(pattern.outerIndexPtr());
  s.i = const_cast<int*>(pattern.innerIndexPtr());
  s.x = values;
  s.stype = -1;
  s.itype = CHOLMOD_INT;
  s.xtype = CHOLMOD_REAL;
  s.dtype = CHOLMOD_DOUBLE;
  s.sorted = 1;
  s.packed = 1;
  return s;
}

cholmod_dense viewDense(Eigen::MatrixXd& m) {
  cholmod_dense d;
  std::memset(&d, 0, sizeof d);
  d.nrow = static_cast<size_t>(m.rows());
  d.ncol = static_cast<size_t>(m.cols());
  d.nzmax = d.nrow * d.ncol;
  d.d = d.nrow;
  d.x = m.data();
  d.xtype = CHOLMOD_REAL;
  d.dtype = CHOLMOD_DOUBLE;
  return d;
}

// Multi-right-hand-side solves writing into caller-owned memory. Each instance has its own
// cholmod_common and workspace, so concurrent solves share only the read-only factors. The
// workspace Y persists across the calls of one instance (both systems have the same size), and
// X is the caller's matrix, so a distances() call allocates three #V × n buffers in all.
class Solve {
 public:
  Solve() = default;
  Solve(const Solve&) = delete;
  Solve& operator=(const Solve&) = delete;
  ~Solve() {
    if (y_) cholmod_free_dense(&y_, &common_.c);
    if (e_) cholmod_free_dense(&e_, &common_.c);
  }
  /// X = A⁻¹ B with A = factor·factorᵀ. X must already have B's shape.
  void operator()(cholmod_factor* factor, Eigen::MatrixXd& B, Eigen::MatrixXd& X) {
    FLEXI_ASSERT(X.rows() == B.rows() && X.cols() == B.cols(), "solve: X and B differ in shape");
    FLEXI_ASSERT(factor->n == static_cast<size_t>(B.rows()), "solve: B does not match the factor");
    if (B.cols() == 0) return;
    if (!y_ && factor->is_super) {
      // The supernodal solve's workspace is #V × n, like X (CHOLMOD keeps it since the shape
      // matches); allocated here so it can be advised before it is touched.
      y_ = cholmod_allocate_dense(static_cast<size_t>(B.rows()), static_cast<size_t>(B.cols()),
                                  static_cast<size_t>(B.rows()), CHOLMOD_REAL, &common_.c);
      if (y_) adviseHugePages(y_->x, y_->nzmax * sizeof(double));
    }
    cholmod_dense b = viewDense(B);
    cholmod_dense x = viewDense(X);
    cholmod_dense* xp = &x;
    // CHOLMOD writes into X when its shape and type match the system (n × nrhs, leading
    // dimension n, real double), as asserted above; otherwise it would free X and allocate its
    // own, which must never happen to this caller-owned header.
    const int ok = cholmod_solve2(CHOLMOD_A, factor, &b, nullptr, &xp, nullptr, &y_, &e_, &common_.c);
    FLEXI_ASSERT(ok && xp == &x, "CHOLMOD solve failed (status " + std::to_string(common_.c.status) + ")");
  }

 private:
  CholmodCommon common_;
  cholmod_dense* y_ = nullptr;
  cholmod_dense* e_ = nullptr;
};

}  // namespace

struct HeatDistanceSolver::Impl {
  HeatDistanceOptions options;
  Positions positions;
  Triangles faces;
  CotanOperators ops;
  Components components;                  // welded face graph, degenerate faces included
  std::vector<int32_t> heat_label;        // component of the operators' face graph; -1: not live
  std::vector<uint8_t> needs_relaxation;  // per component: holds a vertex the heat cannot reach
  VertexAdjacency adjacency;              // input edge graph (all faces): anchors, relaxation
  std::vector<double> edge_length;        // per adjacency entry: |v − w| · out_scale
  std::vector<uint8_t> zero_rhs;          // Poisson rows whose right-hand side is forced to 0 (pinned, not live)
  double mean_edge = 0.0;
  double time_length = 0.0;
  double time = 0.0;
  double diagonal = 0.0;
  double out_scale = 1.0;   // 1/diagonal when normalizing
  double heat_scale = 1.0;  // initial heat per unit barycentric weight

  mutable CholmodCommon common;  // used only while building and destroying (single-threaded)
  cholmod_factor* heat_factor = nullptr;
  cholmod_factor* poisson_factor = nullptr;

  Impl() = default;
  Impl(const Impl&) = delete;
  Impl& operator=(const Impl&) = delete;
  ~Impl() {
    if (heat_factor) cholmod_free_factor(&heat_factor, &common.c);
    if (poisson_factor) cholmod_free_factor(&poisson_factor, &common.c);
  }

  Eigen::MatrixXd solveColumns(const std::vector<SurfacePoint>& sources,
                               std::vector<DistanceBoundReport>* reports) const;
  void finishColumn(const SurfacePoint& source, const std::vector<int32_t>& underflow, Eigen::Ref<Eigen::VectorXd> phi,
                    DistanceBoundReport* report) const;
  // Dijkstra relaxation d(w) ← min(d(w), d(v) + |vw|) along the input edges, from every vertex
  // that improves a neighbour; vertices with `frozen` set keep their value (may be null).
  void relax(Eigen::Ref<Eigen::VectorXd> d, const std::vector<uint8_t>* frozen) const;
};

namespace {

// The seeds of a source: corners with their barycentric weight and exact in-face distance.
struct Seed {
  int32_t vertex;
  double weight;
  double offset;  // distance from the source point to this vertex, mesh units
};

int seedsOf(const SurfacePoint& p, const Positions& V, const Triangles& F, Seed out[3]) {
  if (p.isVertex()) {
    out[0] = {p.vertex, 1.0, 0.0};
    return 1;
  }
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  double wsum = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double w = std::max(p.bary[k], 0.0);
    x += w * V.row(F(p.face, k)).transpose();
    wsum += w;
  }
  x /= wsum;
  for (int k = 0; k < 3; ++k) {
    const int32_t v = F(p.face, k);
    out[k] = {v, std::max(p.bary[k], 0.0) / wsum, (V.row(v).transpose() - x).norm()};
  }
  return 3;
}

// Σ_f A_f h_f / Σ_f A_f over the faces of the input (h_f: the mean of the face's three edge
// lengths): the edge length seen from a random point of the surface. Falls back to the plain
// mean edge length when no face has area.
double areaWeightedEdge(const Positions& V, const Triangles& F) {
  double num = 0.0, den = 0.0, plain = 0.0;
  int64_t count = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d p0 = V.row(F(f, 0)).transpose(), p1 = V.row(F(f, 1)).transpose(),
                          p2 = V.row(F(f, 2)).transpose();
    const double hf = ((p1 - p0).norm() + (p2 - p1).norm() + (p0 - p2).norm()) / 3.0;
    const double area = 0.5 * (p1 - p0).cross(p2 - p0).norm();
    num += area * hf;
    den += area;
    if (F(f, 0) != F(f, 1) && F(f, 1) != F(f, 2) && F(f, 2) != F(f, 0)) {
      plain += hf;
      ++count;
    }
  }
  if (den > 0.0 && num > 0.0) return num / den;
  return count > 0 ? plain / static_cast<double>(count) : 1.0;
}

}  // namespace

Expected<HeatDistanceSolver> HeatDistanceSolver::create(const Positions& V, const Triangles& F,
                                                        const HeatDistanceOptions& options) {
  if (!(options.time_scale > 0.0) || !std::isfinite(options.time_scale))
    return invalidArgument("time_scale must be finite and > 0");
  if (options.time_step != HeatTimeStep::kAreaWeightedEdge && options.time_step != HeatTimeStep::kMeanEdge)
    return invalidArgument("unknown time_step");
  FLEXI_ASSIGN_OR_RETURN(CotanOperators ops, CotanOperators::create(V, F, options.cotan));

  auto impl = std::make_shared<Impl>();
  impl->options = options;
  impl->positions = V;
  impl->faces = F;
  const int32_t nv = ops.numVertices();
  // Components of the operators' faces, read off the pattern of L (its edge graph plus the
  // diagonal): these are the blocks the linear systems decouple into. The intrinsic
  // triangulation's faces connect what the input's faces without repeated indices connect.
  const Eigen::SparseMatrix<double>& L = ops.laplacian();
  Components heat_components;
  {
    VertexAdjacency pattern;
    pattern.offsets.assign(L.outerIndexPtr(), L.outerIndexPtr() + nv + 1);
    pattern.neighbors.assign(L.innerIndexPtr(), L.innerIndexPtr() + L.nonZeros());  // self loops are harmless
    heat_components = connectedComponents(pattern);
  }
  impl->heat_label.assign(static_cast<size_t>(nv), -1);
  for (int32_t v = 0; v < nv; ++v)
    if (ops.isLive(v)) impl->heat_label[v] = heat_components.label[v];
  // Components of the input's edge graph, all faces included; a component holding a vertex
  // outside every operator face, or two operator components, needs the relaxation.
  impl->adjacency = vertexAdjacency(nv, F);
  impl->components = connectedComponents(impl->adjacency);
  {
    std::vector<int32_t> first_heat(static_cast<size_t>(impl->components.count), -2);
    impl->needs_relaxation.assign(static_cast<size_t>(impl->components.count), 0);
    std::vector<uint8_t> referenced(static_cast<size_t>(nv), 0);
    for (Eigen::Index f = 0; f < F.rows(); ++f)
      for (int k = 0; k < 3; ++k) referenced[static_cast<size_t>(F(f, k))] = 1;
    for (int32_t v = 0; v < nv; ++v) {
      if (!referenced[static_cast<size_t>(v)]) continue;  // a component of its own, at +inf
      const int32_t c = impl->components.label[v];
      const int32_t h = impl->heat_label[v];
      if (h < 0 || (first_heat[c] != -2 && first_heat[c] != h)) impl->needs_relaxation[c] = 1;
      if (first_heat[c] == -2) first_heat[c] = h;
    }
  }

  impl->mean_edge = ops.meanEdgeLength();
  impl->time_length = options.time_step == HeatTimeStep::kMeanEdge ? impl->mean_edge : areaWeightedEdge(V, F);
  impl->time = options.time_scale * impl->time_length * impl->time_length;
  impl->diagonal = boundingBoxDiagonal(V, F);
  impl->out_scale = options.normalize ? 1.0 / impl->diagonal : 1.0;
  impl->heat_scale = kHeatPeak * std::min(impl->time, 1.0);
  impl->edge_length.resize(impl->adjacency.neighbors.size());
  for (int32_t v = 0; v < nv; ++v)
    for (int32_t i = impl->adjacency.offsets[v]; i < impl->adjacency.offsets[v + 1]; ++i)
      impl->edge_length[static_cast<size_t>(i)] =
          (V.row(v) - V.row(impl->adjacency.neighbors[static_cast<size_t>(i)])).norm() * impl->out_scale;

  // Both matrices on the pattern of L. Vertices outside every non-degenerate face have an empty
  // row: give them a unit-scale diagonal (their right-hand sides are always 0).
  const Eigen::VectorXd& M = ops.mass();
  const Eigen::Index nnz = L.nonZeros();
  const int* outer = L.outerIndexPtr();
  const int* inner = L.innerIndexPtr();
  const double* lval = L.valuePtr();
  double diag_mean = 0.0;
  int32_t live_count = 0;
  for (int32_t v = 0; v < nv; ++v)
    if (ops.isLive(v)) {
      for (int p = outer[v]; p < outer[v + 1]; ++p)
        if (inner[p] == v) diag_mean += lval[p];
      ++live_count;
    }
  diag_mean /= live_count;

  std::vector<double> heat_values(static_cast<size_t>(nnz)), poisson_values(static_cast<size_t>(nnz));
  // Pin one vertex per heat component in the Poisson system (L is singular there, its null space
  // being the constants of each component): off-diagonals of its row and column zeroed, its
  // diagonal kept, rhs 0, so φ = 0 there. This is
  // exact — the divergence sums to zero over a component, so the dropped equation holds — and
  // keeps the pattern, unlike deleting the row, so both systems share one symbolic analysis.
  std::vector<uint8_t> pinned(static_cast<size_t>(nv), 0);
  {
    std::vector<uint8_t> seen(static_cast<size_t>(nv), 0);
    for (int32_t v = 0; v < nv; ++v) {
      const int32_t h = impl->heat_label[v];
      if (h >= 0 && !seen[static_cast<size_t>(h)]) {
        seen[static_cast<size_t>(h)] = 1;
        pinned[v] = 1;
      }
    }
  }
  for (int32_t col = 0; col < nv; ++col) {
    for (int p = outer[col]; p < outer[col + 1]; ++p) {
      const int32_t row = inner[p];
      const bool d = row == col;
      if (!ops.isLive(col)) {  // empty row and column
        heat_values[p] = d ? diag_mean * impl->time : 0.0;
        poisson_values[p] = d ? diag_mean : 0.0;
        continue;
      }
      heat_values[p] = impl->time * lval[p] + (d ? M[col] : 0.0);
      if (pinned[col] || pinned[row])
        poisson_values[p] = d ? lval[p] : 0.0;
      else
        poisson_values[p] = lval[p];
    }
  }

  cholmod_common& cc = impl->common.c;
  // Supernodal (BLAS-3) for large meshes; below kSupernodalMinVertices the simplicial factor is
  // faster (24K faces: ~75 against ~105 ms for both factorizations; at 40K faces they tie).
  cc.supernodal = nv < kSupernodalMinVertices ? CHOLMOD_SIMPLICIAL : CHOLMOD_SUPERNODAL;
  cc.final_ll = 1;
  cc.nmethods = 1;
  cc.method[0].ordering = nv < kMetisMinVertices ? CHOLMOD_AMD : CHOLMOD_METIS;
  cholmod_sparse A_heat = viewLower(L, heat_values.data());
  cholmod_sparse A_poisson = viewLower(L, poisson_values.data());
  impl->heat_factor = cholmod_analyze(&A_heat, &cc);
  if (!impl->heat_factor)
    return failedPrecondition("CHOLMOD analysis failed (status " + std::to_string(cc.status) + ")");
  impl->poisson_factor = cholmod_copy_factor(impl->heat_factor, &cc);
  if (!impl->poisson_factor) return resourceExhausted("CHOLMOD could not copy the symbolic factor");
  if (impl->heat_factor->is_super) {
    // Allocate the numeric supernodal storage now (untouched), so it can be advised before the
    // factorization writes it; cholmod_factorize then fills it in place.
    for (cholmod_factor* f : {impl->heat_factor, impl->poisson_factor}) {
      if (!cholmod_change_factor(CHOLMOD_REAL, 1, 1, 1, 1, f, &cc))
        return resourceExhausted("CHOLMOD could not allocate the factor (status " + std::to_string(cc.status) + ")");
      adviseHugePages(f->x, f->xsize * sizeof(double));
    }
  }
  if (!cholmod_factorize(&A_heat, impl->heat_factor, &cc) || impl->heat_factor->minor != static_cast<size_t>(nv))
    return failedPrecondition("heat system M + tL is not positive definite (CHOLMOD status " +
                              std::to_string(cc.status) + ")");
  if (!cholmod_factorize(&A_poisson, impl->poisson_factor, &cc) ||
      impl->poisson_factor->minor != static_cast<size_t>(nv))
    return failedPrecondition("Poisson system is not positive definite (CHOLMOD status " + std::to_string(cc.status) +
                              ")");
  for (int32_t v = 0; v < nv; ++v)
    if (!ops.isLive(v)) pinned[v] = 1;
  impl->zero_rhs = std::move(pinned);
  impl->ops = std::move(ops);
  return HeatDistanceSolver(std::move(impl));
}

Eigen::MatrixXd HeatDistanceSolver::Impl::solveColumns(const std::vector<SurfacePoint>& sources,
                                                       std::vector<DistanceBoundReport>* reports) const {
  const int32_t nv = ops.numVertices();
  const Eigen::Index n = static_cast<Eigen::Index>(sources.size());
  Eigen::MatrixXd B(nv, n);
  adviseHugePages(B.data(), sizeof(double) * static_cast<size_t>(B.size()));
  B.setZero();
  for (Eigen::Index c = 0; c < n; ++c) {
    Seed seeds[3];
    const int ns = seedsOf(sources[static_cast<size_t>(c)], positions, faces, seeds);
    for (int k = 0; k < ns; ++k)
      if (ops.isLive(seeds[k].vertex)) B(seeds[k].vertex, c) += heat_scale * seeds[k].weight;
  }
  Solve solve;
  Eigen::MatrixXd U(nv, n);
  adviseHugePages(U.data(), sizeof(double) * static_cast<size_t>(U.size()));
  solve(heat_factor, B, U);

  // Poisson right-hand side b_i = Σ_f A_f ∇φ_i · X_f with X = −∇u/|∇u|, column by column (the
  // face data of a column pass stays in cache for moderate meshes; the vertex values of one
  // column are contiguous). No per-face field is stored.
  B.setZero();
  const std::vector<CotanOperators::FaceData>& fdata = ops.faceData();
  std::vector<std::vector<int32_t>> underflow(static_cast<size_t>(n));
  for (Eigen::Index c = 0; c < n; ++c) {
    const double* u = U.col(c).data();  // read before U is overwritten by φ below
    double* b = B.col(c).data();
    for (int32_t v = 0; v < nv; ++v)
      if (std::abs(u[v]) < kHeatFloor && ops.isLive(v)) underflow[static_cast<size_t>(c)].push_back(v);
    for (const CotanOperators::FaceData& fd : fdata) {
      const double u0 = u[fd.v[0]], u1 = u[fd.v[1]], u2 = u[fd.v[2]];
      // No reliable direction where the heat underflowed (see kHeatPeak, kHeatFloor).
      if (std::min({std::abs(u0), std::abs(u1), std::abs(u2)}) < kHeatFloor) continue;
      const double m = std::max({std::abs(u0), std::abs(u1), std::abs(u2)});
      const double inv = 1.0 / m;
      const double d0 = (u0 - u2) * inv, d1 = (u1 - u2) * inv;
      const double gx = d0 * fd.grad0[0] + d1 * fd.grad1[0];
      const double gy = d0 * fd.grad0[1] + d1 * fd.grad1[1];
      const double gz = d0 * fd.grad0[2] + d1 * fd.grad1[2];
      const double n2 = gx * gx + gy * gy + gz * gz;
      if (!(n2 > 0.0)) continue;
      const double s = fd.area / std::sqrt(n2);
      const double p0 = s * (fd.grad0[0] * gx + fd.grad0[1] * gy + fd.grad0[2] * gz);
      const double p1 = s * (fd.grad1[0] * gx + fd.grad1[1] * gy + fd.grad1[2] * gz);
      b[fd.v[0]] -= p0;
      b[fd.v[1]] -= p1;
      b[fd.v[2]] += p0 + p1;  // ∇φ_2 = −(∇φ_0 + ∇φ_1)
    }
    for (int32_t v = 0; v < nv; ++v)
      if (zero_rhs[static_cast<size_t>(v)]) b[v] = 0.0;
  }
  // φ overwrites u, which is no longer needed.
  solve(poisson_factor, B, U);
  if (reports) reports->assign(static_cast<size_t>(n), DistanceBoundReport());
  for (Eigen::Index c = 0; c < n; ++c)
    finishColumn(sources[static_cast<size_t>(c)], underflow[static_cast<size_t>(c)], U.col(c),
                 reports ? &(*reports)[static_cast<size_t>(c)] : nullptr);
  return U;
}

void HeatDistanceSolver::Impl::relax(Eigen::Ref<Eigen::VectorXd> d, const std::vector<uint8_t>* frozen) const {
  const int32_t nv = static_cast<int32_t>(d.size());
  const int32_t* offsets = adjacency.offsets.data();
  const int32_t* neighbors = adjacency.neighbors.data();
  const double* len = edge_length.data();
  auto isFrozen = [&](int32_t w) { return frozen && (*frozen)[static_cast<size_t>(w)] != 0; };
  // Seeds: the vertices that improve some neighbour (one pass over the edges). With enforce_bounds
  // that is ~10% of the vertices on a typical column (the raw field grows slightly faster than 1
  // along some edge chains), so the queue stays far smaller than a full Dijkstra's.
  using Item = std::pair<double, int32_t>;
  std::vector<Item> seeds;
  for (int32_t v = 0; v < nv; ++v) {
    const double dv = d[v];
    if (!std::isfinite(dv)) continue;
    for (int32_t i = offsets[v]; i < offsets[v + 1]; ++i) {
      const int32_t w = neighbors[i];
      if (dv + len[i] < d[w] && !isFrozen(w)) {
        seeds.emplace_back(dv, v);
        break;
      }
    }
  }
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue(std::greater<Item>(), std::move(seeds));
  while (!queue.empty()) {
    const auto [dv, v] = queue.top();
    queue.pop();
    if (dv > d[v]) continue;
    for (int32_t i = offsets[v]; i < offsets[v + 1]; ++i) {
      const int32_t w = neighbors[i];
      const double nd = dv + len[i];
      if (nd < d[w] && !isFrozen(w)) {
        d[w] = nd;
        queue.emplace(nd, w);
      }
    }
  }
}

void HeatDistanceSolver::Impl::finishColumn(const SurfacePoint& source, const std::vector<int32_t>& underflow,
                                            Eigen::Ref<Eigen::VectorXd> phi, DistanceBoundReport* report) const {
  const int32_t nv = ops.numVertices();
  Seed seeds[3];
  const int ns = seedsOf(source, positions, faces, seeds);
  const int32_t comp = components.label[static_cast<size_t>(seeds[0].vertex)];
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // the source point, for the straight-line bound
  if (source.isVertex()) {
    p = positions.row(source.vertex).transpose();
  } else {
    for (int k = 0; k < ns; ++k) p += seeds[k].weight * positions.row(seeds[k].vertex).transpose();
  }

  // Which heat components the source put heat into (one, unless the source face is degenerate
  // and straddles components).
  int32_t reached[3];
  int nr = 0;
  for (int k = 0; k < ns; ++k) {
    const int32_t h = heat_label[static_cast<size_t>(seeds[k].vertex)];
    if (h < 0 || !(seeds[k].weight > 0.0)) continue;
    int r = 0;
    while (r < nr && reached[r] != h) ++r;
    if (r == nr) reached[nr++] = h;
  }
  // Anchors: vertices whose exact polyhedral distance r to the source is known — the corners of a
  // source face (r = |v_k − p|, a segment inside the face) and the input one-ring of a source
  // vertex (r = the edge length). No path between two points is shorter than the straight
  // segment, and here the segment lies on the surface, so r is exact.
  struct Anchor {
    int32_t vertex;
    double r;
  };
  Anchor anchors[3];
  const Anchor* anchor_begin = anchors;
  const Anchor* anchor_end = anchors;
  std::vector<Anchor> ring;
  if (source.isVertex()) {
    const int32_t s = source.vertex;
    ring.reserve(static_cast<size_t>(adjacency.offsets[s + 1] - adjacency.offsets[s]));
    for (int32_t i = adjacency.offsets[s]; i < adjacency.offsets[s + 1]; ++i) {
      const int32_t j = adjacency.neighbors[static_cast<size_t>(i)];
      ring.push_back({j, (positions.row(j) - positions.row(s)).norm()});
    }
    anchor_begin = ring.data();
    anchor_end = ring.data() + ring.size();
  } else {
    for (int k = 0; k < ns; ++k) anchors[k] = {seeds[k].vertex, seeds[k].offset};
    anchor_end = anchors + ns;
  }

  // One shift per reached component: the mean of φ − r over its anchors, weighted by r. The heat
  // method rounds the distance cone off within about an edge of the source, so φ there is too
  // small; anchoring to exact values at about one edge, instead of setting φ(source) = 0, lowers
  // the far-field error on the 82K-face sphere from 0.49–0.68% to 0.20–0.46% (vertex sources) and
  // from 0.6–1.2% to 0.2–0.4% (face sources, compared with making the interpolation at p vanish).
  // The weight r makes the anchors nearest the source count least (the rounding is worst there)
  // and makes a face source tend continuously to the vertex source as p approaches a corner: the
  // columns then differ by < 0.01 h, against 0.13–0.17 h with uniform weights.
  double num[3] = {0, 0, 0}, den[3] = {0, 0, 0}, fallback[3] = {0, 0, 0}, fallback_w[3] = {0, 0, 0};
  auto reachedIndex = [&](int32_t v) {
    const int32_t h = heat_label[static_cast<size_t>(v)];
    for (int r = 0; r < nr; ++r)
      if (reached[r] == h) return r;
    return -1;
  };
  for (const Anchor* a = anchor_begin; a != anchor_end; ++a) {
    const int r = reachedIndex(a->vertex);
    if (r < 0) continue;
    num[r] += a->r * (phi[a->vertex] - a->r);
    den[r] += a->r;
  }
  for (int k = 0; k < ns; ++k) {  // only used when every anchor coincides with the source
    const int r = reachedIndex(seeds[k].vertex);
    if (r < 0) continue;
    fallback[r] += seeds[k].weight * (phi[seeds[k].vertex] - seeds[k].offset);
    fallback_w[r] += seeds[k].weight;
  }
  double shift[3];
  for (int r = 0; r < nr; ++r) shift[r] = den[r] > 0.0 ? num[r] / den[r] : fallback[r] / fallback_w[r];

  // Vertices of a reached component where the heat underflowed are left to the relaxation.
  bool underflowed = false;
  for (const int32_t v : underflow)
    if (reachedIndex(v) >= 0) {
      underflowed = true;
      break;
    }
  // fixed: the heat method gave the vertex a value (the relaxation without enforce_bounds only
  // fills the others).
  std::vector<uint8_t> fixed(static_cast<size_t>(nv), 0);
  for (int32_t v = 0; v < nv; ++v) {
    double d = kInf;
    if (components.label[static_cast<size_t>(v)] == comp) {
      const int r = reachedIndex(v);
      if (r >= 0) {
        d = std::max(phi[v] - shift[r], 0.0) * out_scale;
        fixed[static_cast<size_t>(v)] = 1;
      }
    }
    phi[v] = d;
  }
  if (underflowed)
    for (const int32_t v : underflow) {
      phi[v] = kInf;
      fixed[static_cast<size_t>(v)] = 0;
    }
  // The anchors and a source vertex take their exact distances.
  for (const Anchor* a = anchor_begin; a != anchor_end; ++a)
    if (reachedIndex(a->vertex) >= 0) phi[a->vertex] = a->r * out_scale;
  if (source.isVertex()) {
    phi[source.vertex] = 0.0;
    fixed[static_cast<size_t>(source.vertex)] = 1;
  }
  // Seeds the heat did not reach (a dead source vertex or face corner) start at their exact
  // in-face distance.
  for (int k = 0; k < ns; ++k) {
    const int32_t v = seeds[k].vertex;
    if (!fixed[static_cast<size_t>(v)]) phi[v] = std::min(phi[v], seeds[k].offset * out_scale);
  }

  const bool relax_needed = needs_relaxation[static_cast<size_t>(comp)] != 0 || underflowed;
  if (!options.enforce_bounds && !report) {
    if (relax_needed) relax(phi, &fixed);
    return;
  }
  // (a) then (b) (see Bounds in the header) on `bounded`: phi itself with enforce_bounds, a
  // scratch copy when only the report wants it. (b) also fills the vertices the heat did not
  // reach. The report compares the raw values with both.
  Eigen::VectorXd raw, scratch;
  if (report) raw = phi;
  if (!options.enforce_bounds) scratch = phi;
  Eigen::Ref<Eigen::VectorXd> bounded = options.enforce_bounds ? phi : Eigen::Ref<Eigen::VectorXd>(scratch);
  const int32_t skip = source.isVertex() ? source.vertex : -1;
  std::vector<uint8_t> gross;  // per vertex, when reporting
  if (report) gross.assign(static_cast<size_t>(nv), 0);
  for (int32_t v = 0; v < nv; ++v) {
    if (!std::isfinite(bounded[v])) continue;
    const double line = (positions.row(v).transpose() - p).norm() * out_scale;
    if (report && fixed[static_cast<size_t>(v)] && v != skip) {
      ++report->vertices;
      if (bounded[v] < (1.0 - DistanceBoundReport::kStraightLineTolerance) * line) ++report->below_straight_line;
      if (bounded[v] < (1.0 - DistanceBoundReport::kGrossTolerance) * line) gross[static_cast<size_t>(v)] = 1;
    }
    bounded[v] = std::max(bounded[v], line);
  }
  relax(bounded, nullptr);
  if (report)
    for (int32_t v = 0; v < nv; ++v) {
      if (!fixed[static_cast<size_t>(v)] || v == skip || !std::isfinite(raw[v])) continue;
      if (raw[v] > (1.0 + DistanceBoundReport::kEdgeGraphTolerance) * bounded[v]) ++report->above_edge_graph;
      if (gross[static_cast<size_t>(v)] || raw[v] > (1.0 + DistanceBoundReport::kGrossTolerance) * bounded[v])
        ++report->gross_violations;
    }
  if (!options.enforce_bounds && relax_needed) relax(phi, &fixed);
}

Status HeatDistanceSolver::validate(const SurfacePoint& p) const {
  const int32_t nv = numVertices(), nf = numFaces();
  if (p.isVertex()) {
    if (p.vertex >= nv)
      return invalidArgument("vertex = " + std::to_string(p.vertex) + " is outside [0, " + std::to_string(nv) + ")");
    return Status::ok();
  }
  if (p.face < 0 || p.face >= nf)
    return invalidArgument("face = " + std::to_string(p.face) + " is outside [0, " + std::to_string(nf) +
                           ") and vertex = " + std::to_string(p.vertex) + " is not a vertex index");
  double sum = 0.0;
  for (int k = 0; k < 3; ++k) {
    const double b = p.bary[k];
    if (!std::isfinite(b)) return invalidArgument("bary[" + std::to_string(k) + "] is not finite");
    if (b < -1e-9) return invalidArgument("bary[" + std::to_string(k) + "] = " + std::to_string(b) + " is negative");
    sum += b;
  }
  if (std::abs(sum - 1.0) > 1e-6)
    return invalidArgument("bary sums to " + std::to_string(sum) + " instead of 1 (tolerance 1e-6)");
  return Status::ok();
}

Eigen::VectorXd HeatDistanceSolver::distance(const SurfacePoint& source) const { return distances({source}).col(0); }

Eigen::MatrixXd HeatDistanceSolver::distances(const std::vector<SurfacePoint>& sources,
                                              std::vector<DistanceBoundReport>* reports) const {
  for (size_t i = 0; i < sources.size(); ++i) {
    const Status s = validate(sources[i]);
    FLEXI_ASSERT(s.isOk(), "invalid heat-distance source " + std::to_string(i) + ": " + s.message());
  }
  return impl_->solveColumns(sources, reports);
}

int32_t HeatDistanceSolver::numVertices() const { return impl_->ops.numVertices(); }
int32_t HeatDistanceSolver::numFaces() const { return impl_->ops.numFaces(); }
double HeatDistanceSolver::diagonal() const { return impl_->diagonal; }
double HeatDistanceSolver::timeStep() const { return impl_->time; }
double HeatDistanceSolver::timeStepLength() const { return impl_->time_length; }
double HeatDistanceSolver::meanEdgeLength() const { return impl_->mean_edge; }
const Components& HeatDistanceSolver::components() const { return impl_->components; }
const HeatDistanceOptions& HeatDistanceSolver::options() const { return impl_->options; }
const CotanOperators& HeatDistanceSolver::operators() const { return impl_->ops; }

Expected<Eigen::VectorXd> heatDistance(const Positions& V, const Triangles& F, const SurfacePoint& source,
                                       const HeatDistanceOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(HeatDistanceSolver solver, HeatDistanceSolver::create(V, F, options));
  FLEXI_RETURN_IF_ERROR(solver.validate(source));
  return solver.distance(source);
}

}  // namespace flexi
