#include "core/atlas/lscm.h"

#include <cholmod.h>

#include "core/common/cholmod_common.h"
#include "core/common/huge_pages.h"
#if defined(__linux__)
#endif

#include <Eigen/Geometry>
#include <Eigen/SparseCore>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>
#include <string>
#include <vector>

#include "core/atlas/chart_adjacency.h"

namespace flexi {

namespace {

// Below this many unknowns the simplicial factorization wins; above, CHOLMOD's supernodal (BLAS-3)
// factorization is several times faster than Eigen's simplicial LDLᵀ was on the 1M-face blob of
// bench/atlas_bench.cpp (CPU time of the whole atlas 20 s -> 11 s). AMD throughout:
// on a 154K-face cap METIS cut the fill from 16.9M to 12.3M but its ordering took 0.8 s against
// AMD's 0.13 s, with the same factorization time.
constexpr int32_t kSupernodalMinUnknowns = 8000;

// Solves K x = rhs for the symmetric positive definite K given by its lower triangle
// (compressed column). False when K is not positive definite (numerically).
bool solveSpd(const Eigen::SparseMatrix<double>& lower, const Eigen::VectorXd& rhs, Eigen::VectorXd& x) {
  CholmodCommon cc;
  const int32_t n = static_cast<int32_t>(lower.rows());
  cc.c.supernodal = n < kSupernodalMinUnknowns ? CHOLMOD_SIMPLICIAL : CHOLMOD_SUPERNODAL;
  cc.c.final_ll = 1;
  cc.c.nmethods = 1;
  cc.c.method[0].ordering = CHOLMOD_AMD;
  cholmod_sparse A;
  std::memset(&A, 0, sizeof A);
  A.nrow = A.ncol = static_cast<size_t>(n);
  A.nzmax = static_cast<size_t>(lower.nonZeros());
  A.p = const_cast<int*>(lower.outerIndexPtr());
  A.i = const_cast<int*>(lower.innerIndexPtr());
  A.x = const_cast<double*>(lower.valuePtr());
  A.stype = -1;
  A.itype = CHOLMOD_INT;
  A.xtype = CHOLMOD_REAL;
  A.dtype = CHOLMOD_DOUBLE;
  A.sorted = 1;
  A.packed = 1;
  cholmod_factor* factor = cholmod_analyze(&A, &cc.c);
  if (factor == nullptr) return false;
  if (factor->is_super) {
    // Allocate the numeric storage untouched, advise it, then let cholmod_factorize fill it.
    if (!cholmod_change_factor(CHOLMOD_REAL, 1, 1, 1, 1, factor, &cc.c)) {
      cholmod_free_factor(&factor, &cc.c);
      return false;
    }
    adviseHugePages(factor->x, factor->xsize * sizeof(double));
  }
  const bool ok = cholmod_factorize(&A, factor, &cc.c) && cc.c.status == CHOLMOD_OK && factor->minor == factor->n;
  if (ok) {
    cholmod_dense b;
    std::memset(&b, 0, sizeof b);
    b.nrow = b.d = b.nzmax = static_cast<size_t>(n);
    b.ncol = 1;
    b.x = const_cast<double*>(rhs.data());
    b.xtype = CHOLMOD_REAL;
    b.dtype = CHOLMOD_DOUBLE;
    cholmod_dense* solution = cholmod_solve(CHOLMOD_A, factor, &b, &cc.c);
    const bool solved = solution != nullptr;
    if (solved) {
      x = Eigen::Map<const Eigen::VectorXd>(static_cast<const double*>(solution->x), n);
      cholmod_free_dense(&solution, &cc.c);
    }
    cholmod_free_factor(&factor, &cc.c);
    return solved;
  }
  cholmod_free_factor(&factor, &cc.c);
  return false;
}

int32_t findRoot(std::vector<int32_t>& parent, int32_t x) {
  while (parent[x] != x) {
    parent[x] = parent[parent[x]];
    x = parent[x];
  }
  return x;
}

struct Edge {
  int32_t lo, hi, face;
};

// Sorted undirected edges of the chart, one entry per face side.
std::vector<Edge> sortedEdges(const Triangles& faces) {
  std::vector<Edge> edges;
  edges.reserve(static_cast<size_t>(3 * faces.rows()));
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int32_t a = faces(f, k), b = faces(f, (k + 1) % 3);
      edges.push_back({std::min(a, b), std::max(a, b), static_cast<int32_t>(f)});
    }
  std::sort(edges.begin(), edges.end(),
            [](const Edge& x, const Edge& y) { return x.lo < y.lo || (x.lo == y.lo && x.hi < y.hi); });
  return edges;
}

// Vertices on the chart boundary (edges used by one face), or every referenced vertex of a
// closed chart; whether all faces are connected through shared edges.
void boundaryAndConnectivity(const Triangles& faces, int32_t nv, std::vector<int32_t>& boundary, bool& connected) {
  const std::vector<Edge> edges = sortedEdges(faces);
  std::vector<int32_t> parent(static_cast<size_t>(faces.rows()));
  std::iota(parent.begin(), parent.end(), 0);
  std::vector<uint8_t> on_boundary(static_cast<size_t>(nv), 0);
  for (size_t i = 0; i < edges.size();) {
    size_t j = i;
    while (j < edges.size() && edges[j].lo == edges[i].lo && edges[j].hi == edges[i].hi) ++j;
    if (j - i == 1) on_boundary[edges[i].lo] = on_boundary[edges[i].hi] = 1;
    for (size_t k = i + 1; k < j; ++k) parent[findRoot(parent, edges[k].face)] = findRoot(parent, edges[i].face);
    i = j;
  }
  int32_t roots = 0;
  for (Eigen::Index f = 0; f < faces.rows(); ++f) roots += findRoot(parent, static_cast<int32_t>(f)) == f ? 1 : 0;
  connected = roots == 1;
  for (int32_t v = 0; v < nv; ++v)
    if (on_boundary[v]) boundary.push_back(v);
  if (boundary.empty()) {
    std::vector<uint8_t> used(static_cast<size_t>(nv), 0);
    for (Eigen::Index f = 0; f < faces.rows(); ++f)
      for (int k = 0; k < 3; ++k) used[faces(f, k)] = 1;
    for (int32_t v = 0; v < nv; ++v)
      if (used[v]) boundary.push_back(v);
  }
}

int32_t farthestFrom(const Positions& positions, const std::vector<int32_t>& candidates, int32_t from) {
  int32_t best = candidates.front();
  double best_d = -1.0;
  for (int32_t v : candidates) {
    const double d = (positions.row(v) - positions.row(from)).squaredNorm();
    if (d > best_d) {
      best_d = d;
      best = v;
    }
  }
  return best;
}

}  // namespace

Expected<TexCoords> lscm(const Positions& positions, const Triangles& faces, const LscmOptions& options) {
  const int32_t nv = static_cast<int32_t>(positions.rows());
  if (faces.rows() == 0) return invalidArgument("lscm: the chart has no faces");
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      if (faces(f, k) < 0 || faces(f, k) >= nv)
        return invalidArgument("lscm: face " + std::to_string(f) + " has vertex index " + std::to_string(faces(f, k)) +
                               " outside [0, " + std::to_string(nv) + ")");
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    if (isDegenerateFace(positions.row(faces(f, 0)).transpose(), positions.row(faces(f, 1)).transpose(),
                         positions.row(faces(f, 2)).transpose()))
      return failedPrecondition("lscm: face " + std::to_string(f) + " is degenerate");

  std::vector<int32_t> boundary;
  bool connected = false;
  boundaryAndConnectivity(faces, nv, boundary, connected);
  if (!connected) return failedPrecondition("lscm: the chart's faces are not connected through shared edges");

  int32_t pin0 = options.pin0, pin1 = options.pin1;
  if (pin0 < 0 && pin1 < 0) {
    pin0 = farthestFrom(positions, boundary, boundary.front());
    pin1 = farthestFrom(positions, boundary, pin0);
  } else {
    std::vector<uint8_t> used(static_cast<size_t>(nv), 0);
    for (Eigen::Index f = 0; f < faces.rows(); ++f)
      for (int k = 0; k < 3; ++k) used[faces(f, k)] = 1;
    if (pin0 < 0 || pin0 >= nv || pin1 < 0 || pin1 >= nv || !used[pin0] || !used[pin1] || pin0 == pin1)
      return invalidArgument("lscm: pins must be two distinct vertices used by the faces, got " + std::to_string(pin0) +
                             " and " + std::to_string(pin1));
  }
  const double pin_distance = (positions.row(pin1) - positions.row(pin0)).norm();
  if (!(pin_distance > 0.0)) return failedPrecondition("lscm: the pinned vertices coincide");

  // Unknowns interleaved (u_v, v_v); the four pinned ones and those of unreferenced vertices are
  // not part of the system.
  std::vector<uint8_t> used(static_cast<size_t>(nv), 0);
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) used[faces(f, k)] = 1;
  std::vector<int32_t> index(static_cast<size_t>(2 * nv), -1);
  int32_t n = 0;
  for (int32_t v = 0; v < nv; ++v)
    if (used[v] && v != pin0 && v != pin1) {
      index[2 * v] = n++;
      index[2 * v + 1] = n++;
    }
  Eigen::VectorXd known = Eigen::VectorXd::Zero(2 * nv);
  known[2 * pin1] = pin_distance;

  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<size_t>(21 * faces.rows()));
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const Eigen::Vector3d p0 = positions.row(faces(f, 0)).transpose();
    const Eigen::Vector3d p1 = positions.row(faces(f, 1)).transpose();
    const Eigen::Vector3d p2 = positions.row(faces(f, 2)).transpose();
    // The triangle in its own frame: z0 = 0, z1 = (l, 0), z2 = (x2, y2) with y2 > 0.
    const Eigen::Vector3d e = p1 - p0;
    const double l = e.norm();
    const Eigen::Vector3d ex = e / l;
    const Eigen::Vector3d normal = e.cross(p2 - p0).normalized();
    const Eigen::Vector3d ey = normal.cross(ex);
    const double x2 = (p2 - p0).dot(ex), y2 = (p2 - p0).dot(ey);
    const double zx[3] = {0.0, l, x2}, zy[3] = {0.0, 0.0, y2};
    // Σ_j e_j U_j = 0 (e_j the edge opposite corner j) is the Cauchy–Riemann condition in the
    // triangle; its squared modulus weighted by 1 / (2 area) is the triangle's conformal energy.
    double row_re[6], row_im[6];
    for (int j = 0; j < 3; ++j) {
      const double a = zx[(j + 2) % 3] - zx[(j + 1) % 3], b = zy[(j + 2) % 3] - zy[(j + 1) % 3];
      row_re[2 * j] = a;
      row_re[2 * j + 1] = -b;
      row_im[2 * j] = b;
      row_im[2 * j + 1] = a;
    }
    const double w = 1.0 / (l * y2);
    int32_t col[6];
    for (int j = 0; j < 3; ++j) {
      col[2 * j] = 2 * faces(f, j);
      col[2 * j + 1] = 2 * faces(f, j) + 1;
    }
    for (int r = 0; r < 6; ++r) {
      const int32_t ir = index[col[r]];
      if (ir < 0) continue;
      for (int c = 0; c < 6; ++c) {
        const double value = w * (row_re[r] * row_re[c] + row_im[r] * row_im[c]);
        const int32_t ic = index[col[c]];
        if (ic < 0)
          rhs[ir] -= value * known[col[c]];
        else if (ic <= ir)
          triplets.emplace_back(ir, ic, value);
      }
    }
  }
  TexCoords uv = TexCoords::Zero(nv, 2);
  uv(pin1, 0) = pin_distance;
  if (n > 0) {
    Eigen::SparseMatrix<double> K(n, n);
    K.setFromTriplets(triplets.begin(), triplets.end());
    triplets = {};
    Eigen::VectorXd x;
    if (!solveSpd(K, rhs, x) || !x.allFinite()) return failedPrecondition("lscm: the system is singular");
    for (int32_t v = 0; v < nv; ++v)
      if (index[2 * v] >= 0) uv.row(v) << x[index[2 * v]], x[index[2 * v + 1]];
  }
  return uv;
}

}  // namespace flexi
