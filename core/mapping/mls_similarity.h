#pragma once
// Per-vertex weighted scaled-orthographic cameras M = sKR (paper §4.2): the linearized
// axis-angle iteration with relative updates, vertices visited in BFS order from the vertex of
// least F = Σ_i D(v, p_i), each started from its BFS parent's solution, the seed from the SVD of
// its affine solution.

#include <vector>

#include "core/mapping/mapping.h"
#include "core/mapping/mls_moments.h"
#include "core/mesh/topology.h"
#include "core/mesh/weld.h"

namespace flexi {

struct SimilarityOptions {
  double tolerance = 1e-5;  // stop when |Δs| (relative scale change) and |Δθ| (radians) both fall below
  int max_iterations = 50;  // per vertex; a vertex that hits it keeps its last estimate (counted in stats)
  double max_step = 0.5;    // radians: the largest rotation one linearized step may take (trust region)
};

/// s, R of one vertex: M = s K R, K = [I_2 0].
struct SimilarityCamera {
  double s = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
};

/// Solves one vertex's weighted problem (Eq. 6) from the weighted moments, starting from *cam.
/// Q = Σ w_i q̂_i p̂_i^T (2x3), P = Σ w_i p̂_i p̂_i^T (3x3). Returns the number of iterations.
int refineSimilarity(const Eigen::Matrix3d& P, const Eigen::Matrix<double, 2, 3>& Q, const SimilarityOptions& options,
                     SimilarityCamera* cam);

/// The seed of §4.2: M_aff = U D V^T, s = (d1 + d2)/2, R's rows 1-2 = U K V^T, row 3 = row1 × row2.
SimilarityCamera similarityFromAffine(const Eigen::Matrix<double, 2, 3>& M_affine);

/// All vertices, with scratch buffers kept between solves (an interactive session re-solves on
/// every drag). Not thread-safe.
class MlsSimilaritySolver {
 public:
  /// V: #V by 3; points: n by 3; weights: #V by n; q: n by 2; adjacency and components over V;
  /// distance_sum: #V (F(v), +inf where unreachable). Every connected component is seeded at its
  /// vertex of least F (lowest index on ties). Fills T (#V by 2), cameras (#V) and the iteration
  /// fields of *stats; seed() tells the seed of the largest component (V's own indices: the
  /// welded vertices when V is a welded mesh, as in MappingSolver, which reports it as the input
  /// vertex MappingStats::seed_vertex).
  void solve(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights, const ImagePoints& q,
             const VertexAdjacency& adjacency, const Components& components, const Eigen::VectorXd& distance_sum,
             const SimilarityOptions& options, ImagePoints* T, std::vector<LocalCamera>* cameras, MappingStats* stats);
  /// The BFS seed of the largest component in the last solve, kNoWeldedVertex when none.
  WeldedVertex seed() const { return seed_vertex_; }

 private:
  WeldedVertex seed_vertex_ = kNoWeldedVertex;
  MomentTable moments_;
  std::vector<SimilarityCamera> solved_;
  std::vector<int32_t> parent_, queue_, seed_, size_;
  std::vector<char> done_;
};

/// One-shot form of MlsSimilaritySolver::solve.
void solveMlsSimilarity(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights,
                        const ImagePoints& q, const VertexAdjacency& adjacency, const Eigen::VectorXd& distance_sum,
                        const SimilarityOptions& options, ImagePoints* T, std::vector<LocalCamera>* cameras,
                        MappingStats* stats);

}  // namespace flexi
