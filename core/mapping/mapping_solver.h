#pragma once
// The interactive mapping engine for one mesh: keeps the heat-method factorization, one geodesic
// distance column per constraint, the MLS weights and the affine coefficient cache, and redoes
// only what an edit touches:
//   - moving a constraint in the image   → affine: O(#V) cached mat-vec; perspective: a new DLT
//                                          camera and O(#V n) cached mat-vecs of its residuals;
//                                          similarity: re-solve
//   - moving a constraint on the mesh    → one distance column, then weights and the mapping
//   - adding / removing a constraint     → one column
//
//   auto solver = MappingSolver::create(mesh);           // factor once
//   solver->setConstraints(constraints);                  // all columns, solved together
//   auto mapping = solver->solve(MappingMode::kAffine);    // T(v) for every input vertex
//   solver->moveImagePoint(3, {412.0, 96.5});              // a drag
//   mapping = solver->solve(MappingMode::kAffine);         // a small mat-vec
//
// Not thread-safe: one solver per session, used from one thread at a time.

#include <memory>
#include <optional>
#include <vector>

#include "core/common/status.h"
#include "core/geodesic/constraint_distances.h"
#include "core/geodesic/heat_distance.h"
#include "core/mapping/constraint.h"
#include "core/mapping/global_perspective.h"
#include "core/mapping/leave_one_out.h"
#include "core/mapping/mapping.h"
#include "core/mapping/mls_affine.h"
#include "core/mapping/mls_moments.h"
#include "core/mapping/mls_similarity.h"
#include "core/mesh/mesh.h"
#include "core/mesh/topology.h"
#include "core/mesh/weld.h"

namespace flexi {

struct MappingOptions {
  MlsWeightOptions weights;      // alpha, beta of w = 1/(alpha + D^beta)
  HeatDistanceOptions geodesic;  // heat-method time step, normalization by the bbox diagonal
  SimilarityOptions similarity;  // iteration tolerance and limits
};

class MappingSolver {
 public:
  /// Validates the mesh, welds it by position and factors the heat-method systems.
  static Expected<MappingSolver> create(const Mesh& mesh, const MappingOptions& options = {});
  /// The same on the mesh's topology, already computed (computeTopology(mesh); shared, not copied).
  static Expected<MappingSolver> create(const Mesh& mesh, const MappingOptions& options,
                                        std::shared_ptr<const MeshTopology> topology);

  /// A solver for the same mesh and options, with no constraints, sharing this one's welded mesh
  /// and heat-method factorization (no refactoring): one per sticker of a session. The two must
  /// not be used from different threads at the same time.
  MappingSolver fork() const;
  /// Replaces all constraints; computes every distance column in one solve. Mesh points are in
  /// the input mesh's indexing (vertex order of the file, triangle order after triangulation).
  Status setConstraints(const std::vector<Constraint>& constraints);
  /// Moves constraint i in the image. Cheap: no distances, weights or moments change.
  Status moveImagePoint(int i, const Eigen::Vector2d& image);
  /// Moves constraint i on the mesh: recomputes its distance column only.
  Status moveMeshPoint(int i, const SurfacePoint& mesh_point);
  Status addConstraint(const Constraint& constraint);
  Status removeConstraint(int i);
  /// Changes alpha and beta; distances are kept.
  Status setWeightOptions(const MlsWeightOptions& weights);

  /// Computes the mapping in `mode` for the current constraints. The result stays valid until
  /// the next call on this solver. Errors: too few constraints for the mode (see
  /// minimumConstraints), constraint mesh points that are coincident or collinear, and for
  /// global-perspective coplanar points. Every mode also reports the constraints' leave-one-out
  /// residuals (MappingStats::constraint_residuals).
  ///
  /// perspective: T(v) = P(v) + A(v) v + a(v), P the normalized-DLT pinhole camera of the
  /// constraints, A, a the local affine MLS (same weights as affine) of the residuals
  /// r_i = q_i − P(p_i): the camera carries the perspective, the local fit the shape difference.
  /// P is used from 6 non-coplanar constraints, and from 7 only when its leave-one-out error is no
  /// larger than affine's; otherwise the mapping is exactly affine's and stats say why.
  /// auto: the one of affine, similarity and perspective with the least leave-one-out RMS error
  /// (stats.mode_used, stats.leave_one_out_rms).
  Expected<const Mapping*> solve(MappingMode mode);
  /// Builds now what the first image-side move after the last solve would otherwise build: the
  /// incremental coefficients of the affine MLS solves that solve used (O(#V n); on the demo's
  /// mug, 14K welded vertices and 8 constraints, ~30 ms the first time, mostly first-touch page
  /// faults of ~9 MB). For an interactive caller, off the interactive path: after a frame, so that
  /// a drag's first step costs what its other steps cost. The mappings are the same either way.
  void prepareImageMoves();
  /// Whether the next image-side move finds those coefficients built (prepareImageMoves or an
  /// earlier move since the weights last changed).
  bool imageMovesPrepared() const;

  const std::vector<Constraint>& constraints() const { return constraints_; }
  int numConstraints() const { return static_cast<int>(constraints_.size()); }
  const WeldedMesh& welded() const { return topology_->welded; }
  const std::shared_ptr<const MeshTopology>& topology() const { return topology_; }
  const Triangles& faces() const { return faces_; }
  const HeatDistanceSolver& geodesics() const { return *heat_; }
  /// #W by n distance columns over the welded vertices (normalized, +inf where unreachable).
  const Eigen::MatrixXd& distanceColumns() const;
  const MappingOptions& options() const { return options_; }

 private:
  MappingSolver() = default;
  Status checkIndex(int i) const;
  Status validatePoint(const SurfacePoint& p, const std::string& where) const;
  Eigen::Vector3d position(const SurfacePoint& p) const;  // on the welded mesh
  void refreshWeights();
  void expand(MappingMode mode, const ImagePoints& T, const std::vector<LocalCamera>& cams);
  Status checkSolvable(MappingMode mode) const;
  // One mode into T/cams pointers (affine and perspective keep their own caches).
  // `requested` is what solve() was asked for (auto resolves to `mode`).
  Status solveInto(MappingMode mode, MappingMode requested, MappingStats* stats, const ImagePoints** T,
                   const std::vector<LocalCamera>** cams);
  // The perspective camera when it is to be used, else the reason it is not (stats).
  std::optional<ProjectionMatrix> perspectiveCamera(std::string* why, const LeaveOneOutErrors& affine_loo,
                                                    const LeaveOneOutErrors& perspective_loo) const;
  LeaveOneOutErrors leaveOneOut(MappingMode mode) const;

  // A local affine MLS mapping of some image points with its coefficient cache: computed directly
  // from the moments after the weights change; the cache is built at the first image-side change
  // that follows (the start of a drag), after which every changed point is a column update.
  struct CachedAffine {
    bool valid = false;   // T/cams reflect the current weights
    bool cached = false;  // solver holds the coefficients for the current weights
    MlsAffineSolver solver;
    MomentTable moments;  // scratch of the direct solve
    ImagePoints q;        // the points T/cams reflect
    ImagePoints T;        // #W by 2
    std::vector<LocalCamera> cams;  // #W
    void invalidate() { valid = cached = false; }
    void update(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights, const ImagePoints& q);
  };

  MappingOptions options_;
  Triangles faces_;  // input face table (for mapPoint)
  std::shared_ptr<const MeshTopology> topology_;  // the welded view and its adjacency
  std::shared_ptr<const HeatDistanceSolver> heat_;
  std::unique_ptr<ConstraintDistances> distances_;

  std::vector<Constraint> constraints_;  // input indexing
  ConstraintPoints points_;              // n by 3 mesh positions p_i
  ImagePoints q_;                        // n by 2 image positions q_i

  bool weights_valid_ = false;
  WeightMatrix weights_;          // #W by n
  Eigen::VectorXd distance_sum_;  // #W
  int unreachable_ = 0;           // welded vertices no constraint reaches

  CachedAffine affine_;    // of q: the affine mode (and perspective's fallback)
  CachedAffine residual_;  // of the residuals of the perspective camera
  Eigen::MatrixXd loo_weights_;  // n by n: w_j(p_i), diagonal 0 (with the weights)

  MlsSimilaritySolver similarity_;
  ImagePoints T_;                  // #W by 2 scratch for the non-cached modes
  std::vector<LocalCamera> cams_;  // #W scratch

  Mapping mapping_;
};

/// One-shot: the mapping of `mesh` for `constraints` in `mode`.
Expected<Mapping> computeMapping(const Mesh& mesh, const std::vector<Constraint>& constraints, MappingMode mode,
                                 const MappingOptions& options = {});

}  // namespace flexi
