#pragma once
// Geodesic distance by the heat method (Crane, Weischedel, Wardetzky 2013, "Geodesics in Heat").
//
//   1. heat flow     (M + t L) u = δ_source                 (one backward-Euler step of u̇ = Δu)
//   2. unit field    X = −∇u / |∇u|                          (per face)
//   3. Poisson       L φ = −div X                            (φ is the distance up to a constant)
//   4. shift         per column, anchored to exact distances next to the source (see Sources)
//   5. bounds        max with the straight-line distance, then min with edge paths (see Bounds)
//
// Operators. L is the PSD cotangent Laplacian and M the lumped mass (core/geodesic/
// cotan_laplacian.h), by default on the intrinsic Delaunay triangulation of the mesh (core/
// geodesic/intrinsic_triangulation.h: mollified, tufted cover where the mesh is not an oriented
// manifold, edges flipped until locally Delaunay), and the gradient and divergence of steps 2–3
// act on its faces. That is the fix for real-world meshes: on the input triangles, every
// non-Delaunay edge (an angle sum above π across it; 18% of the edges of a scanned human figure,
// human_figure/man.off) has a negative weight, so M + tL is not an M-matrix and its inverse is not
// positive: the heat u came out negative at 24.5% of man.off's vertex/source pairs (4.7% on
// LeePerrySmith), −∇u/|∇u| pointed back toward the source there, and φ came out at half the
// geodesic distance — below the straight-line distance at 61% of the pairs. On the intrinsic
// Delaunay triangulation every weight is ≥ 0, (M + tL)⁻¹ is entrywise positive (u > 0: none
// negative on either mesh), u decreases away from the source (discrete maximum principle) and the
// unit field is the geodesic direction up to discretization error. The vertices are the input's,
// so distances are per input vertex. CotanTriangulation::kInput keeps the old operator for
// comparison (tests show it failing where the intrinsic one passes).
//
// Time step. t = time_scale · h² with h = timeStepLength(): the area-weighted mean edge length,
// Σ_f A_f h_f / Σ_f A_f (h_f: mean of face f's three edge lengths), the edge length at a random
// point of the surface. On a uniform mesh it is the mean edge length of the paper; on a mesh whose
// edges differ by 1000× (man.off: 2.3e-5 to 3.8e-2, mean 6.3e-3) the plain mean is set by the many
// tiny edges of small detailed regions, and where most of the area lies the step is then a
// fraction of the local h² — the regime in which the backward-Euler kernel decays per edge hop
// rather than with distance, and its level sets follow the triangulation instead of the surface.
// The area weighting keeps t ≈ h_local² where the area is and t > h_local² in the fine regions,
// where the kernel is over-resolved (a larger t there only smooths, and the unit field of a
// resolved kernel is still radial). HeatTimeStep::kMeanEdge restores the plain mean.
//
// Both systems are factored once per mesh by CHOLMOD (LLᵀ: supernodal from 20K vertices,
// simplicial below, where it is faster; AMD ordering below 50K vertices, METIS above), on one
// symbolic analysis (they have the same sparsity pattern), and every query is a multi-right-hand-
// side solve. CHOLMOD's BLAS and OpenMP threading follow the process settings
// (OPENBLAS_NUM_THREADS, OMP_THREAD_LIMIT); the library does not change them.
//
// The paper (§4) uses these distances in the MLS weights w = 1/(α + D^β) with α = 1e-3, β = 2,
// which presumes distances on the scale of the model: by default they are divided by the
// bounding-box diagonal.
//
// Sources. A vertex source puts unit heat on that vertex; a source inside a face (an input face)
// puts heat on the face's corners with its barycentric weights. The heat method rounds the
// distance cone off within about an edge of the source, so instead of shifting φ to 0 at the
// source, each column is shifted to agree — in the mean weighted by r — with exact distances r at
// anchor vertices about one edge away: the input one-ring of a source vertex (r = edge length) or
// the corners of a source face (r = |v_k − p|; no path is shorter than the straight segment,
// which lies on the surface). The anchors then take those exact values, a source vertex gets
// exactly 0, and negative values are clamped to 0. For a face source the barycentric interpolation of the
// column at p is therefore Σ b_k |v_k − p| (under one edge length) — what the linear
// interpolant of the exact distance gives there — rather than 0. Measured on an 82K-face sphere
// this lowers the far-field error from 0.49–0.68% to 0.20–0.46% (vertex sources), and a face
// source near a corner tends to that vertex's column (within 0.03 h).
//
// Bounds. Every geodesic distance D(v, p) lies between the straight-line distance |v − p| (no
// path is shorter than the segment) and the edge-graph distance (the shortest path along mesh
// edges, Dijkstra with Euclidean edge lengths, is a path on the surface). With enforce_bounds
// (the default) each column is made to honour both, exactly up to rounding, at every vertex:
//   (a) d(v) ← max(d(v), |v − p|);
//   (b) d(v) ← min over u of d(u) + (edge-path length from u to v), by a Dijkstra relaxation from
//       every vertex along the input edges. Since d = 0 at a source vertex (d = |v_k − p| at the
//       corners of a source face), d ≤ the edge-graph distance; and (b) keeps (a), because
//       d(u) + |uv| ≥ |u − p| + |uv| ≥ |v − p|.
// What guarantees what: the bounds are guaranteed by (a) and (b), whatever the operator; the
// accuracy between them is the operator's, and is not guaranteed but measured (tests). (a) never
// moves a value away from the truth (|v − p| ≤ D). (b) lowers d(v) only to d(u) + path(u, v),
// itself ≥ D(v) wherever d(u) ≥ D(u), so it cannot overshoot below the truth from values that are
// not underestimates; measured against a Steiner-graph reference it lowers the mean error on
// every shared mesh (man.off 1.8% → 1.1%, LeePerrySmith 3.0% → 2.1%). Neither makes a wrong
// operator right: with the input operator man.off's bounded distances are still 14% off on
// average (44% raw). What they correct is counted in DistanceBoundReport. On the shared
// meshes the raw intrinsic values break the 0.5% / 1% tolerances at 1–5% (straight line) and
// 1–42% (edge paths) of the vertex/source pairs — the O(h) rounding near the source, the
// Neumann bend at open boundaries, and fields that grow slightly faster than 1 along some edge
// chains — but break a bound by more than 10% at ≤ 0.8% of them (a 25-part shoe 2.3%, a CAD milk
// truck 8.2%), against 44–52% for the input operator on man.off and LeePerrySmith. Without
// enforce_bounds the raw heat-method values come out (the relaxation then only fills the vertices
// the heat cannot reach, as below).
//
// Connectivity. Components are those of the welded face graph, all faces included
// (components()). Vertices in a component that does not contain the source are at +infinity.
// Inside the source's component, vertices the heat cannot reach — those touched only by faces
// with a repeated vertex index (kInput: degenerate faces), parts joined to the source's part only
// through such faces, and vertices so far from the source that the heat underflows (beyond
// ~1,300 edge lengths at t = h², despite the initial heat being scaled to 1e250) — get a finite
// distance by the Dijkstra relaxation (b) from the vertices the heat method solved: an upper
// bound on the true geodesic distance. Unreferenced vertices are components of their own:
// +infinity (0 if the source is that vertex).
//
// Boundaries use the natural (Neumann) condition of the cotangent Laplacian for both systems (on
// the intrinsic triangulation a boundary is a fold of the tufted cover, the same condition).
//
// Thread-safety: a built HeatDistanceSolver is immutable; distance(), distances() and every other
// const method may be called concurrently from several threads (each call uses its own CHOLMOD
// workspace; the factors are only read). Copies share the factorization. CHOLMOD is called
// directly rather than through Eigen's CholmodSupport, whose solve() goes through one mutable
// cholmod_common per decomposition (not safe to share between threads), which cannot reuse one
// symbolic analysis for two factors, and which allocates a new result on every solve.

#include <Eigen/Core>
#include <memory>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "core/geodesic/cotan_laplacian.h"
#include "core/mesh/mesh.h"
#include "core/mesh/surface_point.h"
#include "core/mesh/topology.h"

namespace flexi {

/// CotanOptions on the intrinsic Delaunay triangulation (the heat method's default).
inline CotanOptions intrinsicDelaunayCotanOptions() {
  CotanOptions o;
  o.triangulation = CotanTriangulation::kIntrinsicDelaunay;
  return o;
}

/// The length h of the time step t = time_scale · h² (see the file comment).
enum class HeatTimeStep {
  kAreaWeightedEdge,  // Σ_f A_f h_f / Σ_f A_f, h_f the mean edge length of face f
  kMeanEdge,          // the mean edge length over the faces (the paper's h)
};

struct HeatDistanceOptions {
  // t = time_scale · h², h = timeStepLength() (see time_step). 1 is the paper's choice; on
  // smooth, regular meshes 2–4 is more accurate (see the study in
  // tests/core/geodesic/heat_distance_test.cpp) at the price of smoothing sharp features.
  double time_scale = 1.0;
  // Which edge length sets t. Both agree on uniform meshes.
  HeatTimeStep time_step = HeatTimeStep::kAreaWeightedEdge;
  bool normalize = true;  // divide distances by the bounding-box diagonal of the referenced vertices
  // Make every column honour the straight-line and edge-graph bounds (see Bounds above).
  bool enforce_bounds = true;
  // The operators: the intrinsic Delaunay triangulation (its mollification, flip tolerance and
  // bound in cotan.intrinsic) unless cotan.triangulation says kInput (then the degenerate-face
  // threshold and cotangent bound of cotan apply).
  CotanOptions cotan = intrinsicDelaunayCotanOptions();
};

/// How the heat method's own values of one column (before enforce_bounds corrects them) compare
/// with the two bounds of a geodesic distance (see Bounds above). Counts are over the vertices of
/// the source's component that the heat reached, the source vertex excluded.
struct DistanceBoundReport {
  static constexpr double kStraightLineTolerance = 0.005;  // relative
  static constexpr double kEdgeGraphTolerance = 0.01;      // relative
  static constexpr double kGrossTolerance = 0.1;           // relative, for gross_violations
  // unreliable() when more than this fraction of the pairs are gross violations. Measured on the
  // shared meshes: ≤ 0.8% (2.3% on a shoe of 25 parts, 8.2% on a CAD truck with faces as large as
  // its features); the input operator: 44–52% on the human figure and the head scan.
  static constexpr double kUnreliableFraction = 0.05;
  int64_t vertices = 0;             // vertices checked
  int64_t below_straight_line = 0;  // raw d(v) < (1 − 0.005) |v − p|
  // raw d(v) > 1.01 × the bounded value (after (a) and (b)): every vertex above 1.01 × its
  // edge-graph distance, and those above an edge path from a neighbour's bounded value.
  int64_t above_edge_graph = 0;
  // raw d(v) < 0.9 |v − p| or raw d(v) > 1.1 × the bounded value: off by more than the heat
  // method's discretization error; where these are common the mesh defeats the operator and the
  // bounds, not the heat method, set the distances.
  int64_t gross_violations = 0;
  int64_t violations() const { return below_straight_line + above_edge_graph; }
  /// violations() / vertices, 0 when nothing was checked.
  double violationFraction() const { return vertices > 0 ? static_cast<double>(violations()) / vertices : 0.0; }
  /// gross_violations / vertices, 0 when nothing was checked.
  double grossFraction() const { return vertices > 0 ? static_cast<double>(gross_violations) / vertices : 0.0; }
  /// The mesh defeats the heat method: the distances are the bounds' more than the operator's.
  bool unreliable() const { return grossFraction() > kUnreliableFraction; }
  DistanceBoundReport& operator+=(const DistanceBoundReport& o) {
    vertices += o.vertices;
    below_straight_line += o.below_straight_line;
    above_edge_graph += o.above_edge_graph;
    gross_violations += o.gross_violations;
    return *this;
  }
};

class HeatDistanceSolver {
 public:
  /// Builds the intrinsic Delaunay triangulation (unless options say kInput), assembles and
  /// factors both systems. `V` (#V by 3) and `F` (#F by 3) must be the position-welded mesh (see
  /// core/mesh/weld.h): duplicated seam vertices would cut the surface. Errors: invalidArgument
  /// for empty or invalid input or options (non-finite coordinates, out-of-range indices,
  /// time_scale <= 0); failedPrecondition when every face is degenerate or the factorization
  /// fails.
  static Expected<HeatDistanceSolver> create(const Positions& V, const Triangles& F,
                                             const HeatDistanceOptions& options = {});

  /// OK when `p` can be used as a source: a vertex index in [0, #V), or a face index in [0, #F)
  /// with finite barycentric coordinates, each >= −1e-9, summing to 1 within 1e-6. The message
  /// names the offending field.
  Status validate(const SurfacePoint& p) const;

  /// #V distances from `source` (see the file comment for units, sources and +infinity).
  /// Precondition: validate(source) is OK (otherwise throws InvariantError).
  Eigen::VectorXd distance(const SurfacePoint& source) const;
  /// #V by n: column i is distance(sources[i]). All columns are solved together (one
  /// multi-right-hand-side solve per system): at 24K faces 19 columns take ~16 ms, against
  /// ~1.6 ms for one. When `reports` is given it receives one DistanceBoundReport per column
  /// (a copy of each column; with enforce_bounds off also a bounded copy and its relaxation).
  /// Precondition: every source passes validate().
  Eigen::MatrixXd distances(const std::vector<SurfacePoint>& sources,
                            std::vector<DistanceBoundReport>* reports = nullptr) const;

  int32_t numVertices() const;
  int32_t numFaces() const;
  /// Bounding-box diagonal of the referenced vertices, in mesh units. Distances are divided by
  /// it when options().normalize.
  double diagonal() const;
  /// The heat-flow time t = time_scale · timeStepLength()², in mesh units².
  double timeStep() const;
  /// The h of the time step (options().time_step), in mesh units.
  double timeStepLength() const;
  /// Mean edge length of the input faces (non-degenerate ones for kInput), in mesh units.
  double meanEdgeLength() const;
  /// Connected components of the welded face graph (degenerate faces included).
  const Components& components() const;
  const HeatDistanceOptions& options() const;
  /// The assembled operators (Laplacian, mass, face data) and, through
  /// operators().intrinsicStats(), what the intrinsic triangulation did (flips, mollification).
  const CotanOperators& operators() const;

 private:
  struct Impl;
  explicit HeatDistanceSolver(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
};

/// One-shot: builds a solver for (V, F) and returns the distances from `source`, or the Status
/// explaining why the mesh or the source cannot be used.
Expected<Eigen::VectorXd> heatDistance(const Positions& V, const Triangles& F, const SurfacePoint& source,
                                       const HeatDistanceOptions& options = {});

}  // namespace flexi
