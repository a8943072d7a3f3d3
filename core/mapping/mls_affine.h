#pragma once
// Per-vertex weighted affine cameras (paper §4.1), with the coefficient cache that makes
// dragging a constraint in the image a small mat-vec.
//
// The weighted affine solution is linear in the image points q_i: with p̂_i = p_i - p*(v),
// g_i(v) = w_i(v) P(v)^{-1} p̂_i and a_i(v) = w_i(v)/Σw + g_i(v)·(v - p*(v)),
//   T^(v)(v) = Σ_i a_i(v) q_i,   M^(v) = Σ_i q_i g_i(v)^T.
// The solver stores a (#V by n) and g (#V by 3n) once per set of weights; any change of the q_i
// then costs 8 flops per vertex and constraint moved.

#include <vector>

#include "core/mapping/mapping.h"
#include "core/mapping/mls_moments.h"

namespace flexi {

class MlsAffineSolver {
 public:
  MlsAffineSolver() = default;
  /// V: #V by 3 vertex positions; points: n by 3 constraint mesh points p_i;
  /// weights: #V by n. Not thread-safe to build; const methods may run concurrently.
  MlsAffineSolver(const Positions& V, const ConstraintPoints& points, const RowMatrix& weights);

  /// T(v) and the local cameras for image points q (n by 2). T and cameras are resized to #V.
  void map(const ImagePoints& q, ImagePoints* T, std::vector<LocalCamera>* cameras) const;
  /// Updates T and cameras in place for constraint i moving by dq in the image: O(#V).
  void applyImageDelta(int i, const Eigen::Vector2d& dq, ImagePoints* T, std::vector<LocalCamera>* cameras) const;

  int numVertices() const { return static_cast<int>(a_.rows()); }
  int numConstraints() const { return static_cast<int>(a_.cols()); }
  const RowMatrix& positionCoefficients() const { return a_; }  // #V by n
  const RowMatrix& cameraCoefficients() const { return g_; }    // #V by 3n

 private:
  Positions V_;
  RowMatrix a_;
  RowMatrix g_;
};

}  // namespace flexi
