#include "core/mapping/mls_moments.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace flexi {

RowMatrix mlsWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options, int* unreachable) {
  const Eigen::Index nv = distances.rows(), n = distances.cols();
  RowMatrix w(nv, n);
  int lost = 0;
  const bool square = options.beta == 2.0;
  for (Eigen::Index v = 0; v < nv; ++v) {
    bool any = false;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double d = distances(v, i);
      if (!std::isfinite(d)) {
        w(v, i) = 0.0;
        continue;
      }
      const double dm = d < 0 ? 0.0 : d;
      w(v, i) = 1.0 / (options.alpha + (square ? dm * dm : std::pow(dm, options.beta)));
      any = true;
    }
    if (!any && n > 0) {
      w.row(v).setOnes();
      ++lost;
    }
  }
  if (unreachable) *unreachable = lost;
  return w;
}

WeightedMoments weightedMoments(const ConstraintPoints& points, const double* weights) {
  WeightedMoments m;
  const Eigen::Index n = points.rows();
  for (Eigen::Index i = 0; i < n; ++i) {
    m.wsum += weights[i];
    m.p_star += weights[i] * points.row(i).transpose();
  }
  if (m.wsum <= 0) return m;
  m.p_star /= m.wsum;
  double s00 = 0, s01 = 0, s02 = 0, s11 = 0, s12 = 0, s22 = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const double w = weights[i];
    const double x = points(i, 0) - m.p_star[0], y = points(i, 1) - m.p_star[1], z = points(i, 2) - m.p_star[2];
    s00 += w * x * x, s01 += w * x * y, s02 += w * x * z;
    s11 += w * y * y, s12 += w * y * z, s22 += w * z * z;
  }
  m.scatter << s00, s01, s02, s01, s11, s12, s02, s12, s22;
  return m;
}

Eigen::Matrix3d regularizedInverse(const Eigen::Matrix3d& P) {
  const double tr = P.trace();
  if (!(tr > 0)) return Eigen::Matrix3d::Zero();
  // Cofactor inverse: the fast path for well-conditioned scatters.
  const double c00 = P(1, 1) * P(2, 2) - P(1, 2) * P(2, 1);
  const double c01 = P(1, 2) * P(2, 0) - P(1, 0) * P(2, 2);
  const double c02 = P(1, 0) * P(2, 1) - P(1, 1) * P(2, 0);
  const double det = P(0, 0) * c00 + P(0, 1) * c01 + P(0, 2) * c02;
  const double scale = tr / 3.0;
  if (det > 1e-10 * scale * scale * scale) {
    Eigen::Matrix3d inv;
    inv(0, 0) = c00, inv(1, 0) = c01, inv(2, 0) = c02;
    inv(0, 1) = P(0, 2) * P(2, 1) - P(0, 1) * P(2, 2);
    inv(1, 1) = P(0, 0) * P(2, 2) - P(0, 2) * P(2, 0);
    inv(2, 1) = P(0, 1) * P(2, 0) - P(0, 0) * P(2, 1);
    inv(0, 2) = P(0, 1) * P(1, 2) - P(0, 2) * P(1, 1);
    inv(1, 2) = P(0, 2) * P(1, 0) - P(0, 0) * P(1, 2);
    inv(2, 2) = P(0, 0) * P(1, 1) - P(0, 1) * P(1, 0);
    return inv / det;
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(P);
  const Eigen::Vector3d lambda = eig.eigenvalues().cwiseMax(0.0);
  const double mu = 1e-7 * lambda.maxCoeff();
  Eigen::Vector3d f;
  for (int k = 0; k < 3; ++k) f[k] = lambda[k] / (lambda[k] * lambda[k] + mu * mu);
  return eig.eigenvectors() * f.asDiagonal() * eig.eigenvectors().transpose();
}

void weightedAffineCamera(const ConstraintPoints& points, const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>& image,
                          const double* weights, Eigen::Matrix<double, 2, 3>* M, Eigen::Vector2d* c) {
  const WeightedMoments m = weightedMoments(points, weights);
  Eigen::Vector2d q_star = Eigen::Vector2d::Zero();
  Eigen::Matrix<double, 2, 3> Q = Eigen::Matrix<double, 2, 3>::Zero();
  for (Eigen::Index i = 0; i < points.rows(); ++i) q_star += weights[i] * image.row(i).transpose();
  if (m.wsum > 0) q_star /= m.wsum;
  for (Eigen::Index i = 0; i < points.rows(); ++i)
    Q += weights[i] * (image.row(i).transpose() - q_star) * (points.row(i).transpose() - m.p_star).transpose();
  *M = Q * regularizedInverse(m.scatter);
  *c = q_star - *M * m.p_star;
}

}  // namespace flexi
