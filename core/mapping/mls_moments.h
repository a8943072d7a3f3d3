#pragma once
// Moving-Least-Squares weights and the per-vertex weighted moments shared by the affine and
// similarity solutions (paper Eqs. 2 and 5).

#include <Eigen/Core>
#include <vector>

#include "core/mesh/mesh.h"

namespace flexi {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ConstraintPoints = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;  // n by 3 mesh points p_i

struct MlsWeightOptions {
  double alpha = 1e-3;  // w = 1/(alpha + D^beta); keeps the weight finite at a constraint (paper: 1e-3)
  double beta = 2.0;    // falloff exponent of the weights with normalized geodesic distance (paper: 2)
};

/// #V by n weights w_i(v) = 1/(alpha + D(v, p_i)^beta) from #V by n distances. A constraint whose
/// distance is +inf (another connected component) gets weight 0. A vertex that no constraint
/// reaches gets uniform weights 1, i.e. the global camera of the same family, so that every
/// vertex has a finite, documented mapping. Sets *unreachable to the number of such vertices.
RowMatrix mlsWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options, int* unreachable = nullptr);

/// Σ_i w_i, the weighted centroid p* and the scatter P = Σ_i w_i (p_i - p*)(p_i - p*)^T.
struct WeightedMoments {
  double wsum = 0;
  Eigen::Vector3d p_star = Eigen::Vector3d::Zero();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
};
WeightedMoments weightedMoments(const ConstraintPoints& points, const double* weights);

/// Inverse of a symmetric positive semi-definite 3x3 scatter matrix, regularized where it is
/// singular: when det(P) < 1e-10 (tr P / 3)^3 (coplanar, collinear or coincident constraint
/// points), returns the damped pseudo-inverse Σ_k λ_k/(λ_k² + μ²) u_k u_k^T with μ = 1e-7 λ_max,
/// which leaves the directions the constraints do span untouched (relative error < 1e-4 for
/// λ_k > 1e-5 λ_max) and sets the unconstrained direction's part of M to zero. Zero for P = 0.
Eigen::Matrix3d regularizedInverse(const Eigen::Matrix3d& scatter);

/// The weighted affine camera for one set of weights (paper §4.1): M = Q P^{-1}, c = q* - M p*.
void weightedAffineCamera(const ConstraintPoints& points, const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>& image,
                          const double* weights, Eigen::Matrix<double, 2, 3>* M, Eigen::Vector2d* c);

}  // namespace flexi
