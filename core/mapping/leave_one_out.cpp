#include "core/mapping/leave_one_out.h"

#include <algorithm>
#include <cmath>
#include <vector>
#include <limits>

namespace flexi {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

LeaveOneOutErrors start(Eigen::Index n) {
  LeaveOneOutErrors out;
  out.errors = Eigen::VectorXd::Constant(n, kNaN);
  return out;
}

LeaveOneOutErrors finish(LeaveOneOutErrors out, bool fitted_every_fold) {
  double sq = 0;
  std::vector<double> finite;
  for (Eigen::Index i = 0; i < out.errors.size(); ++i)
    if (std::isfinite(out.errors[i])) {
      sq += out.errors[i] * out.errors[i];
      finite.push_back(out.errors[i]);
    }
  out.valid = fitted_every_fold && out.folds > 0;
  out.rms = out.median = std::numeric_limits<double>::infinity();
  if (!out.valid) return out;
  out.rms = std::sqrt(sq / out.folds);
  std::sort(finite.begin(), finite.end());
  const size_t h = finite.size() / 2;
  out.median = finite.size() % 2 ? finite[h] : 0.5 * (finite[h - 1] + finite[h]);
  return out;
}

// The constraints without row i.
void withoutRow(const ConstraintPoints& points, const ImagePoints& q, Eigen::Index i, ConstraintPoints* p_out,
                ImagePoints* q_out) {
  const Eigen::Index n = points.rows();
  p_out->resize(n - 1, 3);
  q_out->resize(n - 1, 2);
  for (Eigen::Index j = 0, k = 0; j < n; ++j)
    if (j != i) {
      p_out->row(k) = points.row(j);
      q_out->row(k++) = q.row(j);
    }
}

// The weighted affine camera of `image` at the weights of row i (weight of i itself 0) applied at
// p_i; false when no other constraint has weight there.
bool affineAt(const ConstraintPoints& points, const ImagePoints& image, const Eigen::VectorXd& w, Eigen::Index i,
              Eigen::Vector2d* predicted) {
  if (!(w.sum() > 0)) return false;
  Eigen::Matrix<double, 2, 3> M;
  Eigen::Vector2d c;
  weightedAffineCamera(points, image, w.data(), &M, &c);
  *predicted = M * points.row(i).transpose() + c;
  return predicted->allFinite();
}

}  // namespace

Eigen::MatrixXd leaveOneOutWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options) {
  const Eigen::Index n = distances.rows();
  Eigen::MatrixXd w = Eigen::MatrixXd::Zero(n, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = 0; j < n; ++j) {
      const double d = distances(i, j);
      if (i != j && std::isfinite(d)) w(i, j) = 1.0 / (options.alpha + std::pow(std::max(d, 0.0), options.beta));
    }
  return w;
}

LeaveOneOutErrors leaveOneOutAffine(const ConstraintPoints& points, const ImagePoints& q,
                                    const Eigen::MatrixXd& weights) {
  LeaveOneOutErrors out = start(points.rows());
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    Eigen::Vector2d predicted;
    if (!affineAt(points, q, weights.row(i).transpose(), i, &predicted)) continue;
    out.errors[i] = (predicted - q.row(i).transpose()).norm();
    ++out.folds;
  }
  return finish(std::move(out), true);
}

LeaveOneOutErrors leaveOneOutSimilarity(const ConstraintPoints& points, const ImagePoints& q,
                                        const Eigen::MatrixXd& weights, const SimilarityOptions& options) {
  LeaveOneOutErrors out = start(points.rows());
  for (Eigen::Index i = 0; i < points.rows(); ++i) {
    const Eigen::VectorXd w = weights.row(i).transpose();
    if (!(w.sum() > 0)) continue;
    const WeightedMoments m = weightedMoments(points, w.data());
    Eigen::Vector2d q_star = Eigen::Vector2d::Zero();
    for (Eigen::Index j = 0; j < points.rows(); ++j) q_star += w[j] * q.row(j).transpose();
    q_star /= m.wsum;
    Eigen::Matrix<double, 2, 3> Q = Eigen::Matrix<double, 2, 3>::Zero();
    for (Eigen::Index j = 0; j < points.rows(); ++j)
      Q += w[j] * (q.row(j).transpose() - q_star) * (points.row(j).transpose() - m.p_star).transpose();
    // The seed of §4.2 (the affine solution's SVD), then the iteration of Eq. 6.
    SimilarityCamera cam = similarityFromAffine(Q * regularizedInverse(m.scatter));
    refineSimilarity(m.scatter, Q, options, &cam);
    const Eigen::Matrix<double, 2, 3> M = cam.s * cam.R.topRows<2>();
    const Eigen::Vector2d predicted = M * (points.row(i).transpose() - m.p_star) + q_star;
    if (!predicted.allFinite()) continue;
    out.errors[i] = (predicted - q.row(i).transpose()).norm();
    ++out.folds;
  }
  return finish(std::move(out), true);
}

ImagePoints projectionResiduals(const ProjectionMatrix& P, const ConstraintPoints& points, const ImagePoints& q) {
  ImagePoints r(points.rows(), 2);
  for (Eigen::Index j = 0; j < points.rows(); ++j)
    r.row(j) = q.row(j) - projectPoint(P, points.row(j).transpose()).transpose();
  return r;
}

LeaveOneOutErrors leaveOneOutPerspective(const ConstraintPoints& points, const ImagePoints& q,
                                         const Eigen::MatrixXd& weights) {
  const Eigen::Index n = points.rows();
  LeaveOneOutErrors out = start(n);
  if (n < 7) return finish(std::move(out), false);
  ConstraintPoints p_rest;
  ImagePoints q_rest;
  for (Eigen::Index i = 0; i < n; ++i) {
    withoutRow(points, q, i, &p_rest, &q_rest);
    const Expected<ProjectionMatrix> P = estimateProjectionDlt(p_rest, q_rest);
    if (!P) return finish(std::move(out), false);  // a fold without a camera: the mode is not determined
    const ImagePoints r = projectionResiduals(*P, points, q);  // row i is not used (weight 0)
    Eigen::Vector2d local;
    if (!affineAt(points, r, weights.row(i).transpose(), i, &local)) continue;
    const Eigen::Vector2d predicted = projectPoint(*P, points.row(i).transpose()) + local;
    out.errors[i] = (predicted - q.row(i).transpose()).norm();
    ++out.folds;
  }
  return finish(std::move(out), true);
}

LeaveOneOutErrors leaveOneOutGlobalAffine(const ConstraintPoints& points, const ImagePoints& q) {
  const Eigen::Index n = points.rows();
  Eigen::MatrixXd uniform = Eigen::MatrixXd::Ones(n, n);
  uniform.diagonal().setZero();
  return leaveOneOutAffine(points, q, uniform);
}

LeaveOneOutErrors leaveOneOutGlobalPerspective(const ConstraintPoints& points, const ImagePoints& q) {
  const Eigen::Index n = points.rows();
  LeaveOneOutErrors out = start(n);
  if (n < 7) return finish(std::move(out), false);
  ConstraintPoints p_rest;
  ImagePoints q_rest;
  for (Eigen::Index i = 0; i < n; ++i) {
    withoutRow(points, q, i, &p_rest, &q_rest);
    const Expected<ProjectionMatrix> P = estimateProjectionDlt(p_rest, q_rest);
    if (!P) return finish(std::move(out), false);
    out.errors[i] = (projectPoint(*P, points.row(i).transpose()) - q.row(i).transpose()).norm();
    ++out.folds;
  }
  return finish(std::move(out), true);
}

}  // namespace flexi
