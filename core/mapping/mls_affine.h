#pragma once
// Per-vertex weighted affine cameras (paper §4.1), with the coefficient cache that makes
// dragging a constraint in the image a small mat-vec.
//
// The weighted affine solution is linear in the image points q_i: with p̂_i = p_i - p*(v),
// g_i(v) = w_i(v) P(v)^{-1} p̂_i and a_i(v) = w_i(v)/Σw + g_i(v)·(v - p*(v)),
//   T^(v)(v) = Σ_i a_i(v) q_i,   M^(v) = Σ_i q_i g_i(v)^T.
// The solver stores a and the three components of g (each #V by n, column-major) once per set of
// weights, computed with matrix products; any change of the q_i then costs 8 flops per vertex
// and constraint moved.

#include <vector>

#include "core/mapping/mapping.h"
#include "core/mapping/mls_moments.h"

namespace flexi {

/// The affine cameras computed directly from the weighted moments, M(v) = Q(v) P(v)^{-1}: O(#V)
/// beyond one #V-by-n matrix product, so cheaper than building the coefficient cache when no drag
/// follows. `scratch` is reused between calls.
void solveMlsAffine(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights,
                    const ImagePoints& q, MomentTable* scratch, ImagePoints* T, std::vector<LocalCamera>* cameras);

class MlsAffineSolver {
 public:
  MlsAffineSolver() = default;
  /// V: #V by 3 vertex positions; points: n by 3 constraint mesh points p_i;
  /// weights: #V by n. Not thread-safe to build; const methods may run concurrently.
  MlsAffineSolver(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights);
  /// Recomputes the coefficients for new weights or points, reusing the storage.
  void rebuild(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights);

  /// T(v) and the local cameras for image points q (n by 2). T and cameras are resized to #V.
  void map(const ImagePoints& q, ImagePoints* T, std::vector<LocalCamera>* cameras) const;
  /// Updates T and cameras in place for constraint i moving by dq in the image: O(#V).
  void applyImageDelta(int i, const Eigen::Vector2d& dq, ImagePoints* T, std::vector<LocalCamera>* cameras) const;

  int numVertices() const { return static_cast<int>(a_.rows()); }
  int numConstraints() const { return static_cast<int>(a_.cols()); }
  const Eigen::MatrixXd& positionCoefficients() const { return a_; }        // #V by n: a_i(v)
  const Eigen::MatrixXd& cameraCoefficients(int k) const { return g_[k]; }  // #V by n: g_i(v)[k]

 private:
  Positions V_;
  Eigen::MatrixXd a_;
  Eigen::MatrixXd g_[3];
  // Scratch reused between rebuilds and maps (large buffers: reallocating them costs page faults).
  MomentTable moments_;
  Eigen::MatrixXd U_, Rk_[3];
  Eigen::VectorXd beta_, gamma_[3];
  mutable Eigen::MatrixXd q_, Mk_[3];  // q_: T column-major; Mk_[k]: column r is M(r, k)
};

}  // namespace flexi
