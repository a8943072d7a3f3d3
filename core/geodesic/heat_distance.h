#pragma once
// Geodesic distance by the heat method (Crane, Weischedel, Wardetzky 2013, "Geodesics in Heat").
//
//   1. heat flow     (M + t L) u = δ_source                 (one backward-Euler step of u̇ = Δu)
//   2. unit field    X = −∇u / |∇u|                          (per face)
//   3. Poisson       L φ = −div X                            (φ is the distance up to a constant)
//   4. shift         per column, anchored to exact distances next to the source (see Sources)
//
// L is the PSD cotangent Laplacian and M the lumped mass (core/geodesic/cotan_laplacian.h). Both
// systems are factored once per mesh by CHOLMOD (LLᵀ: supernodal from 20K vertices, simplicial
// below, where it is faster; AMD ordering below 50K vertices, METIS above), on one symbolic
// analysis (they have the same sparsity pattern), and every query is a multi-right-hand-side
// solve. CHOLMOD's BLAS and OpenMP threading follow the process settings (OPENBLAS_NUM_THREADS,
// OMP_THREAD_LIMIT); the library does not change them.
//
// The paper (§4) uses these distances in the MLS weights w = 1/(α + D^β) with α = 1e-3, β = 2,
// which presumes distances on the scale of the model: by default they are divided by the
// bounding-box diagonal.
//
// Sources. A vertex source puts unit heat on that vertex; a source inside a face puts heat on
// the face's corners with its barycentric weights. The heat method rounds the distance cone off
// within about an edge of the source, so instead of shifting φ to 0 at the source, each column
// is shifted to agree — in the mean weighted by r — with exact distances r at anchor vertices
// about one edge away: the one-ring of a source vertex (r = edge length) or the corners of a
// source face (r = |v_k − p|; no path is shorter than the straight segment, which lies on the
// surface). The anchors then take those exact values, a source vertex gets exactly 0, and
// negative values are clamped to 0. For a face source the barycentric interpolation of the
// column at p is therefore Σ b_k |v_k − p| (under one edge length) — what the linear
// interpolant of the exact distance gives there — rather than 0. Measured on an 82K-face sphere
// this lowers the far-field error from 0.49–0.68% to 0.20–0.46% (vertex sources), and a face
// source near a corner tends to that vertex's column (within 0.03 h).
//
// Connectivity. Components are those of the welded face graph, degenerate faces included
// (components()). Vertices in a component that does not contain the source are at +infinity.
// Inside the source's component, vertices the heat cannot reach — those touched only by
// degenerate faces, parts joined to the source's part only through degenerate faces, and
// vertices so far from the source that the heat underflows (beyond ~1,300 edge lengths at
// t = h², despite the initial heat being scaled to 1e250) — get a finite distance by Dijkstra
// relaxation along mesh edges (Euclidean edge lengths) from the vertices the heat method solved:
// an upper bound on the true geodesic distance. Unreferenced vertices are components of their
// own: +infinity (0 if the source is that vertex).
//
// Boundaries use the natural (Neumann) condition of the cotangent Laplacian for both systems.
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

struct HeatDistanceOptions {
  // t = time_scale · h², h = mean edge length of the non-degenerate faces. 1 is the paper's
  // choice; on smooth, regular meshes 2–4 is more accurate (see the study in
  // tests/core/geodesic/heat_distance_test.cpp) at the price of smoothing sharp features.
  double time_scale = 1.0;
  bool normalize = true;  // divide distances by the bounding-box diagonal of the referenced vertices
  CotanOptions cotan;     // degenerate-face threshold and cotangent bound of the operators
};

class HeatDistanceSolver {
 public:
  /// Assembles and factors both systems. `V` (#V by 3) and `F` (#F by 3) must be the
  /// position-welded mesh (see core/mesh/weld.h): duplicated seam vertices would cut the surface.
  /// Errors: invalidArgument for empty or invalid input or options (non-finite coordinates,
  /// out-of-range indices, time_scale <= 0); failedPrecondition when every face is degenerate or
  /// the factorization fails.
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
  /// ~1.6 ms for one.
  /// Precondition: every source passes validate().
  Eigen::MatrixXd distances(const std::vector<SurfacePoint>& sources) const;

  int32_t numVertices() const;
  int32_t numFaces() const;
  /// Bounding-box diagonal of the referenced vertices, in mesh units. Distances are divided by
  /// it when options().normalize.
  double diagonal() const;
  /// The heat-flow time t = time_scale · h², in mesh units².
  double timeStep() const;
  /// h: mean edge length of the non-degenerate faces, in mesh units.
  double meanEdgeLength() const;
  /// Connected components of the welded face graph (degenerate faces included).
  const Components& components() const;
  const HeatDistanceOptions& options() const;
  /// The assembled operators (Laplacian, mass, face data).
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
