#pragma once
// Cotangent Laplacian, lumped mass matrix and the per-face gradient / vertex divergence operators
// of a triangulated surface (the discrete exterior calculus used by the heat method), built on
// one of two triangulations of the same surface (CotanOptions::triangulation):
//   * kInput: the input's own triangles, with their 3D geometry. Its weights turn negative on
//     non-Delaunay edges (an angle sum above π across an edge), which real scans and CAD exports
//     have by the thousand; then L is not an M-matrix and the heat method breaks (see
//     heat_distance.h). Kept for comparison and for callers that need the input's faces.
//   * kIntrinsicDelaunay: the intrinsic Delaunay triangulation of the same surface
//     (core/geodesic/intrinsic_triangulation.h: mollified, tufted cover where the input is not
//     an oriented manifold, flipped until every edge is locally Delaunay). Its off-diagonal
//     weights are ≥ 0 (up to the flip tolerance, 1e-9 relative) and nothing is clamped.
//
// Conventions
//   * L is positive semi-definite:  (L u)_i = ½ Σ_{j ~ i} (cot α_ij + cot β_ij) (u_i − u_j),
//     so uᵀ L u = ∫ |∇u|² for the piecewise-linear interpolant of u. Units: dimensionless.
//   * M is the lumped (barycentric) mass: M_ii = Σ_{faces ∋ i} area / 3. Units: length².
//   * gradient(u) is constant per face, in units of u per length; divergence(X) is the integrated
//     divergence over the barycentric dual cell (units: X · length), with the sign of the
//     continuous operator, so that  divergence(gradient(u)) = −L u  (up to rounding, where no
//     face's cotangents were clamped).
//   * Faces and face vectors are those of the operators' triangulation: for kInput the input
//     faces (numFaces() = #F, degenerate ones included) with vectors in world xyz; for
//     kIntrinsicDelaunay the faces of the intrinsic triangulation, each vector in that face's own
//     planar layout frame (corner 0 at the origin, corner 1 on +x, corner 2 at y > 0, z = 0) —
//     intrinsic faces have no embedding, and the heat method only takes norms and dot products
//     of vectors within one face.
//   * The area of a face of a tufted component counts ½ (its mirror copy covers the same
//     surface), so M sums to the surface area and L is the surface's.
//
// kInput degeneracies. Degenerate faces — repeated vertex indices, or area below
// degenerate_area_ratio · h̄² where h̄ is the mean edge length over all faces — contribute nothing
// to L, M, the gradient or the divergence. A vertex touched only by degenerate faces therefore has
// an empty row in L and M.
//   Needle triangles have cotangents that grow without bound as an angle goes to 0 or π. When the
// largest |cot| of a face exceeds max_cotangent, all three cotangents of that face are scaled by
// the same factor so that the largest becomes max_cotangent. A common factor keeps the face's
// 3×3 stiffness matrix positive semi-definite (cot A·cot B + cot B·cot C + cot C·cot A = 1 > 0 for
// a triangle, and scaling multiplies it by s² > 0), whereas clamping each cotangent separately
// can make it indefinite. For such faces L ≠ Gᵀ A G; gradient and divergence still use the exact
// geometry.
//
// kIntrinsicDelaunay degeneracies. Only faces with a repeated vertex index are dropped (they are
// not triangles); zero-area and needle faces are mollified, so no face is degenerate, and no
// cotangent is clamped (scaling one face's weights could make a Delaunay edge's sum negative).
//
// Thread-safety: a built CotanOperators is immutable; all const methods may be called
// concurrently.

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <cstdint>
#include <utility>
#include <vector>

#include "core/common/status.h"
#include "core/geodesic/intrinsic_triangulation.h"
#include "core/mesh/mesh.h"

namespace flexi {

/// The triangulation the operators are built on (see the file comment).
enum class CotanTriangulation {
  kInput,              // the input's triangles and 3D geometry
  kIntrinsicDelaunay,  // the intrinsic Delaunay triangulation of the same surface
};
const char* toString(CotanTriangulation triangulation);

struct CotanOptions {
  // Which triangulation carries the operators. kInput by default here, so that L, M and the
  // face data describe the caller's faces; the heat method (HeatDistanceOptions) defaults to
  // kIntrinsicDelaunay.
  CotanTriangulation triangulation = CotanTriangulation::kInput;
  // Mollification, flip tolerance and flip bound of kIntrinsicDelaunay.
  IntrinsicTriangulationOptions intrinsic;
  // kInput only. A face is degenerate when its area < degenerate_area_ratio · h̄² (h̄: mean edge length over all
  // faces, so the test is scale-invariant). Faces with repeated vertex indices are always degenerate.
  double degenerate_area_ratio = 1e-12;
  // kInput only. Upper bound on |cot| of any corner after per-face uniform scaling (see the file
  // comment).
  // 1e5 corresponds to an angle of about 1e-5 rad; it bounds the condition number contributed by
  // one face without touching any triangle a modeller would produce on purpose.
  double max_cotangent = 1e5;
};

/// Per-face vectors (one 3-vector per face), e.g. a gradient field. #F by 3.
using FaceVectors = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// The operators of one mesh, assembled once.
class CotanOperators {
 public:
  /// Precomputed data of one non-degenerate face: its corners, area and the gradients of two of
  /// its hat (barycentric) basis functions, ∇φ_k = N × e_k / (2A) with e_k the edge opposite
  /// corner k (counter-clockwise); the third is ∇φ_2 = −(∇φ_0 + ∇φ_1) because the φ_k sum to 1.
  /// The gradient of a linear u on the face is (u0 − u2)·grad0 + (u1 − u2)·grad1. 72 bytes.
  /// On an intrinsic triangulation a face may repeat a vertex (the corners are still distinct
  /// corners of a triangle) and the vectors are in the face's layout frame (z = 0).
  struct FaceData {
    int32_t v[3];     // corner vertex indices
    int32_t face;     // index of the face in the operators' triangulation (see numFaces())
    double area;      // the face's share of the surface area (½ of it in a tufted component), length²
    double grad0[3];  // ∇φ_0 (xyz, or the face's layout frame), length⁻¹
    double grad1[3];  // ∇φ_1 (xyz, or the face's layout frame), length⁻¹
  };

  /// Builds L, M and the face data on the triangulation options.triangulation names. `V` is
  /// #V by 3 (finite), `F` is #F by 3 with indices in [0, #V). Errors: invalidArgument for empty
  /// input, non-finite coordinates, out-of-range indices or bad options; failedPrecondition when
  /// every face is degenerate (kInput) or has a repeated index (kIntrinsicDelaunay).
  static Expected<CotanOperators> create(const Positions& V, const Triangles& F, const CotanOptions& options = {});
  /// Builds the operators of an intrinsic triangulation (triangulation() = kIntrinsicDelaunay).
  static CotanOperators create(const IntrinsicTriangulation& triangulation);

  CotanOperators() = default;
  CotanOperators(const CotanOperators&) = default;
  CotanOperators& operator=(const CotanOperators&) = default;
  // Eigen 3.4's SparseMatrix has no move constructor (a "move" is a deep copy: 40 MB at a million
  // faces, paid at every hand-over through Expected); these swap it instead.
  CotanOperators(CotanOperators&& other) noexcept { *this = std::move(other); }
  CotanOperators& operator=(CotanOperators&& other) noexcept;

  int32_t numVertices() const { return num_vertices_; }
  /// Faces of the operators' triangulation: #F of the input (degenerate faces included) for
  /// kInput, the intrinsic triangulation's for kIntrinsicDelaunay.
  int32_t numFaces() const { return num_faces_; }
  CotanTriangulation triangulation() const { return triangulation_; }
  /// What the intrinsic triangulation did (flips, mollification, tufted components); all zero
  /// for kInput.
  const IntrinsicTriangulationStats& intrinsicStats() const { return intrinsic_stats_; }

  /// #V by #V, symmetric PSD, compressed column storage. Its pattern is the diagonal plus the edge
  /// graph of the non-degenerate faces (entries whose cotangent weights cancel are stored as 0).
  const Eigen::SparseMatrix<double>& laplacian() const { return laplacian_; }
  /// #V lumped masses, length². Zero for vertices of degenerate faces only and unreferenced ones.
  const Eigen::VectorXd& mass() const { return mass_; }

  /// The non-degenerate faces, in the order of the triangulation.
  const std::vector<FaceData>& faceData() const { return face_data_; }
  /// True when face f (index in the operators' triangulation) was classified degenerate.
  bool isDegenerate(int32_t f) const { return degenerate_[static_cast<size_t>(f)] != 0; }
  /// True when vertex v belongs to at least one non-degenerate face.
  bool isLive(int32_t v) const { return live_[static_cast<size_t>(v)] != 0; }
  /// Number of non-degenerate faces whose cotangents were scaled down to max_cotangent (kInput).
  int32_t numClampedFaces() const { return num_clamped_; }

  /// Mean input edge length, mesh units: over the non-degenerate faces (kInput) or over the faces
  /// without a repeated index, before mollification (kIntrinsicDelaunay); each face contributes
  /// its three edges.
  double meanEdgeLength() const { return mean_edge_; }
  /// Sum of the non-degenerate face areas (= mass().sum()).
  double totalArea() const { return total_area_; }

  /// Per-face gradient of the piecewise-linear function u (#V). numFaces() by 3, in each face's
  /// frame (see the file comment); rows of degenerate faces are 0.
  FaceVectors gradient(const Eigen::Ref<const Eigen::VectorXd>& u) const;
  /// Integrated divergence of the per-face field X (numFaces() by 3, in each face's frame) at
  /// each vertex: −Σ_f A_f ∇φ_i · X_f.
  /// Rows of X for degenerate faces are ignored. Returns #V.
  Eigen::VectorXd divergence(const FaceVectors& X) const;

 private:
  // Compressed-column L on the pattern {diagonal} ∪ {edges of face_data_}, from per-face
  // cotangents (three per face, corner order) already scaled by the face's area share.
  void assemble(const std::vector<double>& cot);

  int32_t num_vertices_ = 0;
  int32_t num_faces_ = 0;
  CotanTriangulation triangulation_ = CotanTriangulation::kInput;
  IntrinsicTriangulationStats intrinsic_stats_;
  Eigen::SparseMatrix<double> laplacian_;
  Eigen::VectorXd mass_;
  std::vector<FaceData> face_data_;
  std::vector<uint8_t> degenerate_;  // #F
  std::vector<uint8_t> live_;        // #V
  int32_t num_clamped_ = 0;
  double mean_edge_ = 0.0;
  double total_area_ = 0.0;
};

/// One-shot: the PSD cotangent Laplacian of (V, F) on options.triangulation (see
/// CotanOperators::laplacian).
Expected<Eigen::SparseMatrix<double>> cotanLaplacian(const Positions& V, const Triangles& F,
                                                     const CotanOptions& options = {});
/// One-shot: the lumped (area/3) mass of each vertex of (V, F) (see CotanOperators::mass).
Expected<Eigen::VectorXd> lumpedMass(const Positions& V, const Triangles& F, const CotanOptions& options = {});

}  // namespace flexi
