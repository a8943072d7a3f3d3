#pragma once
// Moving-Least-Squares weights and the per-vertex weighted moments shared by the affine and
// similarity solutions (paper Eqs. 2 and 5).

#include <Eigen/Core>
#include <vector>

#include "core/mesh/mesh.h"

namespace flexi {

using WeightMatrix = Eigen::MatrixXd;  // #V by n, column-major: one column per constraint
using ConstraintPoints = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;  // n by 3 mesh points p_i

struct MlsWeightOptions {
  double alpha = 1e-3;  // w = 1/(alpha + D^beta); keeps the weight finite at a constraint (paper: 1e-3)
  double beta = 2.0;    // falloff exponent of the weights with normalized geodesic distance (paper: 2)
};

/// #V by n weights w_i(v) = 1/(alpha + D(v, p_i)^beta) from #V by n distances. A constraint whose
/// distance is +inf (another connected component) gets weight 0. A vertex that no constraint
/// reaches gets uniform weights 1, i.e. the global camera of the same family, so that every
/// vertex has a finite, documented mapping. Sets *unreachable to the number of such vertices.
WeightMatrix mlsWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options, int* unreachable = nullptr);
/// The same into *out, reusing its storage (no allocation when the size is unchanged), and in the
/// same pass over the distances F(v) = Σ_i D(v, p_i) over the constraints that reach v (+inf
/// where none does) into *distance_sum when it is not null.
void mlsWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options, WeightMatrix* out,
                Eigen::VectorXd* distance_sum, int* unreachable);

/// Σ_i w_i, the weighted centroid p* and the scatter P = Σ_i w_i (p_i - p*)(p_i - p*)^T.
struct WeightedMoments {
  double wsum = 0;
  Eigen::Vector3d p_star = Eigen::Vector3d::Zero();
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
};
WeightedMoments weightedMoments(const ConstraintPoints& points, const double* weights);

/// The weighted moments of every vertex at once, from one matrix product
/// W · [1, p, p p^T, q, q p^T] (#V by n times n by k), which vectorizes where per-vertex loops do
/// not. Constraint points are centred on their mean (`origin`) first, so the subtraction
/// Σ w p p^T − Σw p* p*^T loses at most the digits of the weights' dynamic range.
struct MomentTable {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();  // mean of the constraint points
  Eigen::VectorXd wsum;                              // #V: Σ_i w_i(v)
  Eigen::Matrix<double, Eigen::Dynamic, 3> p_star;   // #V by 3: p*(v) − origin
  Eigen::Matrix<double, Eigen::Dynamic, 6> scatter;  // #V by 6: P(v) as xx, yy, zz, xy, xz, yz
  Eigen::Matrix<double, Eigen::Dynamic, 2> q_star;   // #V by 2: q*(v) (only with image points)
  Eigen::Matrix<double, Eigen::Dynamic, 6> cross;  // #V by 6: Q(v) = Σ w q̂ p̂^T row-major (only with image points)

  Eigen::Matrix3d scatterAt(Eigen::Index v) const {
    Eigen::Matrix3d P;
    P << scatter(v, 0), scatter(v, 3), scatter(v, 4), scatter(v, 3), scatter(v, 1), scatter(v, 5), scatter(v, 4),
        scatter(v, 5), scatter(v, 2);
    return P;
  }
  Eigen::MatrixXd products;  // scratch: W times the basis, kept to avoid reallocating

  Eigen::Matrix<double, 2, 3> crossAt(Eigen::Index v) const {
    Eigen::Matrix<double, 2, 3> Q;
    Q << cross(v, 0), cross(v, 1), cross(v, 2), cross(v, 3), cross(v, 4), cross(v, 5);
    return Q;
  }
};

/// Moments for weights (#V by n) and points (n by 3); with `image` (n by 2, may be null) also q*
/// and Q.
MomentTable momentTable(const WeightMatrix& weights, const ConstraintPoints& points,
                        const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>* image);
/// The same into *out, reusing its storage.
void momentTable(const WeightMatrix& weights, const ConstraintPoints& points,
                 const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>* image, MomentTable* out);

/// Inverse of a symmetric positive semi-definite 3x3 scatter matrix, regularized where it is
/// singular: when det(P) < 1e-10 (tr P / 3)^3 (coplanar, collinear or coincident constraint
/// points), returns the damped pseudo-inverse Σ_k λ_k/(λ_k² + μ²) u_k u_k^T with μ = 1e-7 λ_max,
/// which leaves the directions the constraints do span untouched (relative error < 1e-4 for
/// λ_k > 1e-5 λ_max) and sets the unconstrained direction's part of M to zero. Zero for P = 0.
Eigen::Matrix3d regularizedInverse(const Eigen::Matrix3d& scatter);

/// The weighted affine camera for one set of weights (paper §4.1): M = Q P^{-1}, c = q* - M p*.
void weightedAffineCamera(const ConstraintPoints& points,
                          const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>& image, const double* weights,
                          Eigen::Matrix<double, 2, 3>* M, Eigen::Vector2d* c);

}  // namespace flexi
