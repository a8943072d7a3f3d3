#pragma once
// Leave-one-out cross-validation of the mapping modes on the constraints themselves: each image
// point q_i is predicted from the other constraints by the mode's camera at p_i, and the error
// |q̂_i − q_i| (pixels) says how well the mode generalizes between the user's points. It drives
// `auto` (the mode that predicts best), `perspective`'s fallback to its affine base, and the
// per-constraint residuals that flag a mis-clicked pair.
//
// Why it is cheap: a local mode's camera at a point depends on the constraints only through the
// weights there, w_j(p_i) = 1/(α + D(p_i, p_j)^β), and the geodesic distances between constraint
// points are already in the distance columns. So fold i is one small weighted fit at p_i over the
// n − 1 others: O(n) for affine (and a few Gauss-Newton steps for similarity), one 2(n−1)×12 DLT
// for the camera of perspective — O(n²) in all, independent of the mesh size.

#include <Eigen/Core>
#include <vector>

#include "core/mapping/constraint.h"
#include "core/mapping/global_perspective.h"
#include "core/mapping/mapping.h"
#include "core/mapping/mls_moments.h"
#include "core/mapping/mls_similarity.h"

namespace flexi {

/// The leave-one-out errors of one mode.
struct LeaveOneOutErrors {
  bool valid = false;            // the mode could be fitted in every fold that has a prediction
  Eigen::VectorXd errors;        // n: |q̂_i − q_i| in pixels; NaN where fold i has no prediction
  double rms = 0;                // over the finite errors; +inf when !valid
  double median = 0;             // of the finite errors (robust to the extrapolating folds); +inf when !valid
  int folds = 0;                 // folds with a prediction
};

/// The weights of the constraints at the constraint points, n by n: row i holds w_j(p_i) with the
/// diagonal set to 0 (constraint i is the one left out). `distances` is n by n, D(p_i, p_j)
/// normalized as the distance columns are (+inf across components: weight 0).
Eigen::MatrixXd leaveOneOutWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options);

/// Local affine MLS (paper §4.1): the weighted affine camera at p_i from the others.
LeaveOneOutErrors leaveOneOutAffine(const ConstraintPoints& points, const ImagePoints& q,
                                    const Eigen::MatrixXd& weights);
/// Local similarity MLS (paper §4.2), each fold seeded from its affine fit.
LeaveOneOutErrors leaveOneOutSimilarity(const ConstraintPoints& points, const ImagePoints& q,
                                        const Eigen::MatrixXd& weights, const SimilarityOptions& options);
/// Perspective: the DLT camera of the n − 1 others plus the local affine MLS of their residuals.
/// Not valid below 7 constraints (each fold needs 6 for its camera) or when a fold's points are
/// coplanar.
LeaveOneOutErrors leaveOneOutPerspective(const ConstraintPoints& points, const ImagePoints& q,
                                         const Eigen::MatrixXd& weights);
/// The global baselines: one affine camera with uniform weights; one DLT camera (n >= 7).
LeaveOneOutErrors leaveOneOutGlobalAffine(const ConstraintPoints& points, const ImagePoints& q);
LeaveOneOutErrors leaveOneOutGlobalPerspective(const ConstraintPoints& points, const ImagePoints& q);

/// r_i = q_i − P(p_i): what a pinhole camera leaves for the local fit (perspective mode).
ImagePoints projectionResiduals(const ProjectionMatrix& P, const ConstraintPoints& points, const ImagePoints& q);

}  // namespace flexi
