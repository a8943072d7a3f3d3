#pragma once
// Intrinsic Delaunay triangulation of a triangle mesh: the same vertices and the same surface
// (the polyhedral metric of the input, as a length space), triangulated by other edges — straight
// (geodesic) segments on that surface — chosen so that every edge is locally Delaunay. Its
// cotangent Laplacian then has non-negative off-diagonal weights (a Stieltjes matrix): discrete
// maximum principle, positive heat kernels, no sign-flipping gradients. Fisher, Springborn,
// Schröder, Bobenko 2007, "An algorithm for the construction of intrinsic Delaunay
// triangulations"; Sharp, Soliman, Crane 2019, "Navigating Intrinsic Triangulations"; Sharp &
// Crane 2020, "A Laplacian for Nonmanifold Triangle Meshes" (mollification, tufted cover).
//
// Construction, in order:
//   1. Faces with a repeated vertex index are dropped (they span no triangle; the heat method
//      reaches their vertices through the edge graph, see heat_distance.h).
//   2. Lengths: ℓ_ij = |p_i − p_j| per input edge.
//   3. Mollification (Sharp & Crane 2020 §4.5): δ = max(0, max over face corners of
//      ε·h̄ − (ℓ_a + ℓ_b − ℓ_c)), h̄ the mean input edge length, ε = mollify_factor; every length
//      becomes ℓ + δ. Afterwards every triangle inequality holds with margin ≥ ε·h̄, so zero-area
//      and needle faces get a positive area and finite angles. δ = 0 when the input already has
//      that margin; otherwise δ ≈ ε·h̄, and each path length grows by at most δ per edge.
//   4. Gluing. An edge with exactly two incident faces that traverse it in opposite directions is
//      glued as it is. A connected face set (faces joined through edges) that has any other edge
//      — a boundary edge, a non-manifold edge (three or more faces), or two faces traversing it
//      in the same direction (inconsistent orientation) — is replaced by its tufted cover
//      (Sharp & Crane 2020 §4.3): every face twice, a front copy (input orientation) and a back
//      copy (reversed), and around each edge the faces are sorted by angle about the edge and
//      each wedge between two angular neighbours glues the side of one that faces the other
//      with the side of the other that faces back. A boundary edge glues a face's front to its
//      own back; a manifold edge glues front to front and back to back; a k-face edge becomes k
//      manifold edges. The result is a closed, oriented, edge-manifold Δ-complex on the same
//      vertices (a vertex may have several fans: the cover is branched at vertices, which
//      neither the flips nor the operators care about).
//        Why this is sound for distances: the cover maps onto the input surface preserving
//      lengths, so no path on it is shorter than some path on the input — distances on the cover
//      are never below the input's, hence never below the straight-line distance. Every input
//      edge is an edge of the cover between the same two vertices, so no cover distance exceeds
//      the edge-graph (Dijkstra) distance. On a manifold part, paths on the front sheet are the
//      input's paths; a boundary becomes a fold to the back sheet that nothing needs to cross
//      (the two sheets are mirror images), which is the Neumann condition. For a component
//      whose every edge is a manifold oriented pair the cover is two disjoint copies of it, so
//      one copy is built (identical operators, half the work). The faces of a tufted component
//      cover the surface twice: their areas carry a factor ½ in the operators
//      (CotanOperators), which keeps L and M those of the surface.
//   5. Delaunay flips (Bobenko & Springborn 2007): an edge ij with opposite corners k, l is
//      flipped to kl while cot θ_k + cot θ_l < −delaunay_tolerance·(1 + |cot θ_k| + |cot θ_l|).
//      A non-Delaunay edge always bounds a convex quadrilateral, so the flip is valid and its
//      new length is read off a planar layout of the two triangles. The algorithm terminates;
//      max_flips_per_edge only bounds the time under pathological rounding (flip_limit_hit).
//      Flips may create loops (an edge from a vertex to itself) and faces with a repeated
//      vertex: valid Δ-complex elements, handled by the operators.
//
// Storage: a halfedge "triangle soup". Face f has corners 3f, 3f+1, 3f+2; halfedge h = 3f + k
// runs from vertex(h) (corner k) to the vertex of corner k+1 (mod 3) and has length length(h);
// twin(h) is the opposite halfedge on the glued face (always defined: the cover is closed).
//
// Thread-safety: an IntrinsicTriangulation is immutable after create(); const methods may be
// called concurrently.

#include <cstdint>
#include <vector>

#include "core/common/status.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct IntrinsicTriangulationOptions {
  // ε of the mollification: every triangle inequality holds with margin ε·h̄ (h̄: mean input edge
  // length). 1e-6 adds δ = 0 on meshes with no near-zero-area face and ~1e-6·h̄ to every length
  // otherwise (Sharp & Crane 2020 use 1e-5 to 1e-6): paths grow by at most 1e-6·h̄ per edge.
  // 0 disables mollification; then the input must have no zero-area face (create() fails).
  double mollify_factor = 1e-6;
  // Relative slack of the Delaunay test (see step 5 above), dimensionless: edges whose
  // cotangent weight is negative by less than this are left alone, so rounding cannot cycle.
  double delaunay_tolerance = 1e-9;
  // Safety bound on the flips: at most this many times the number of edges. Real meshes need
  // well under one flip per edge.
  double max_flips_per_edge = 50.0;
};

/// What create() did, for reports and tests.
struct IntrinsicTriangulationStats {
  int64_t flips = 0;              // Delaunay flips performed
  bool flip_limit_hit = false;    // stopped at max_flips_per_edge (some edge may not be Delaunay)
  double mollify_delta = 0.0;     // δ added to every edge length, mesh units
  int32_t dropped_faces = 0;      // input faces with a repeated vertex index
  int32_t boundary_edges = 0;     // input edges with one face
  int32_t nonmanifold_edges = 0;  // input edges with three or more faces
  int32_t misoriented_edges = 0;  // input edges with two faces traversing them the same way
  int32_t tufted_components = 0;  // face components replaced by their tufted cover
  int32_t components = 0;         // face components (faces joined through edges)
  double seconds = 0.0;           // wall time of create()
};

class IntrinsicTriangulation {
 public:
  /// Builds the intrinsic Delaunay triangulation of (V, F): `V` #V by 3 finite, `F` #F by 3
  /// with indices in [0, #V) (the position-welded mesh: duplicated seam vertices would cut the
  /// surface). Errors: invalidArgument for empty input, non-finite coordinates, out-of-range
  /// indices or bad options; failedPrecondition when every face has a repeated index, or when
  /// mollification is disabled and a face has no area.
  static Expected<IntrinsicTriangulation> create(const Positions& V, const Triangles& F,
                                                 const IntrinsicTriangulationOptions& options = {});

  IntrinsicTriangulation() = default;

  int32_t numVertices() const { return num_vertices_; }
  /// Faces of the triangulation: the input's non-dropped faces, twice in tufted components.
  int32_t numFaces() const { return static_cast<int32_t>(vertex_.size() / 3); }
  int32_t numHalfedges() const { return static_cast<int32_t>(vertex_.size()); }

  /// Tail vertex of halfedge h (= the vertex at corner h of face h / 3).
  int32_t vertex(int32_t h) const { return vertex_[static_cast<size_t>(h)]; }
  /// The glued opposite halfedge.
  int32_t twin(int32_t h) const { return twin_[static_cast<size_t>(h)]; }
  /// Intrinsic length of halfedge h (mesh units; equal for h and twin(h)).
  double length(int32_t h) const { return length_[static_cast<size_t>(h)]; }
  static int32_t next(int32_t h) { return h % 3 == 2 ? h - 2 : h + 1; }
  static int32_t prev(int32_t h) { return h % 3 == 0 ? h + 2 : h - 1; }
  /// True when face f belongs to a tufted component (it and its mirror copy both cover it).
  bool isTufted(int32_t f) const { return tufted_[static_cast<size_t>(f)] != 0; }

  /// Area of face f from its three lengths (stable Heron), length².
  double area(int32_t f) const;
  /// cot of the corner opposite halfedge h, in h's face.
  double cotOpposite(int32_t h) const;
  /// cot θ_k + cot θ_l of the edge of h: ≥ 0 iff the edge is locally Delaunay.
  double edgeCotanSum(int32_t h) const { return cotOpposite(h) + cotOpposite(twin(h)); }

  /// Mean length of the input edges (each face contributes its three), before mollification.
  double meanInputEdgeLength() const { return mean_input_edge_; }
  const IntrinsicTriangulationStats& stats() const { return stats_; }

 private:
  int32_t num_vertices_ = 0;
  std::vector<int32_t> vertex_;  // #halfedges
  std::vector<int32_t> twin_;    // #halfedges
  std::vector<double> length_;   // #halfedges
  std::vector<uint8_t> tufted_;  // #faces
  double mean_input_edge_ = 0.0;
  IntrinsicTriangulationStats stats_;
};

/// Area of a triangle with side lengths a, b, c (Kahan's stable Heron formula); 0 when the
/// lengths violate a triangle inequality.
double triangleAreaFromLengths(double a, double b, double c);

}  // namespace flexi
