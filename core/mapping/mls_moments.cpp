// Eigen forwards large products to the BLAS here (OpenBLAS: runtime-dispatched AVX2/AVX-512 kernels).
#define EIGEN_USE_BLAS
#include "core/mapping/mls_moments.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace flexi {

WeightMatrix mlsWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options, int* unreachable) {
  WeightMatrix w;
  mlsWeights(distances, options, &w, nullptr, unreachable);
  return w;
}

void mlsWeights(const Eigen::MatrixXd& distances, const MlsWeightOptions& options, WeightMatrix* out,
                Eigen::VectorXd* distance_sum, int* unreachable) {
  const Eigen::Index nv = distances.rows(), n = distances.cols();
  WeightMatrix& w = *out;
  w.resize(nv, n);
  Eigen::VectorXd local_sum;
  Eigen::VectorXd& fsum = distance_sum ? *distance_sum : local_sum;
  fsum.setZero(nv);
  Eigen::VectorXd wmax = Eigen::VectorXd::Zero(nv);
  const double alpha = options.alpha, beta = options.beta;
  double* f = fsum.data();
  double* m = wmax.data();
  // Column sweeps (vectorizable); +inf distances give weight 0 and add nothing to F.
  for (Eigen::Index i = 0; i < n; ++i) {
    const double* d = distances.col(i).data();
    double* wi = w.col(i).data();
    for (Eigen::Index v = 0; v < nv; ++v) {
      const double dm = d[v] > 0 ? d[v] : 0.0;
      const double wv = 1.0 / (alpha + (beta == 2.0 ? dm * dm : std::pow(dm, beta)));
      wi[v] = wv;
      f[v] += std::isfinite(dm) ? dm : 0.0;
      m[v] = std::max(m[v], wv);
    }
  }
  int lost = 0;
  if (n > 0)
    for (Eigen::Index v = 0; v < nv; ++v)
      if (!(m[v] > 0)) {
        w.row(v).setOnes();  // no constraint reaches v: uniform weights (the global camera)
        f[v] = std::numeric_limits<double>::infinity();
        ++lost;
      }
  if (unreachable) *unreachable = lost;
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

MomentTable momentTable(const WeightMatrix& weights, const ConstraintPoints& points,
                        const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>* image) {
  MomentTable t;
  momentTable(weights, points, image, &t);
  return t;
}

void momentTable(const WeightMatrix& weights, const ConstraintPoints& points,
                 const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>* image, MomentTable* out) {
  const Eigen::Index n = points.rows(), nv = weights.rows();
  MomentTable& t = *out;
  t.origin.setZero();
  if (n > 0) t.origin = points.colwise().mean().transpose();
  const int k = image ? 18 : 10;
  // Columns: 1 | x y z | xx yy zz xy xz yz | qx qy | qx·(x y z) qy·(x y z)
  Eigen::MatrixXd basis(n, k);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double x = points(i, 0) - t.origin[0], y = points(i, 1) - t.origin[1], z = points(i, 2) - t.origin[2];
    basis.row(i).head<10>() << 1.0, x, y, z, x * x, y * y, z * z, x * y, x * z, y * z;
    if (image) {
      const double qx = (*image)(i, 0), qy = (*image)(i, 1);
      basis.row(i).tail<8>() << qx, qy, qx * x, qx * y, qx * z, qy * x, qy * y, qy * z;
    }
  }
  t.products.resize(nv, k);
  t.products.noalias() = weights * basis;  // #V by k
  const Eigen::MatrixXd& m = t.products;
  t.wsum = m.col(0);
  const auto inv = t.wsum.unaryExpr([](double w) { return w > 0 ? 1.0 / w : 0.0; }).array();
  t.p_star = m.middleCols<3>(1).array().colwise() * inv;
  t.scatter.resize(nv, 6);
  const int a[6] = {0, 1, 2, 0, 0, 1}, b[6] = {0, 1, 2, 1, 2, 2};
  for (int c = 0; c < 6; ++c)
    t.scatter.col(c) = m.col(4 + c).array() - t.wsum.array() * t.p_star.col(a[c]).array() * t.p_star.col(b[c]).array();
  if (image) {
    t.q_star = m.middleCols<2>(10).array().colwise() * inv;
    t.cross.resize(nv, 6);
    for (int r = 0; r < 2; ++r)
      for (int c = 0; c < 3; ++c)
        t.cross.col(3 * r + c) =
            m.col(12 + 3 * r + c).array() - t.wsum.array() * t.q_star.col(r).array() * t.p_star.col(c).array();
  }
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

void weightedAffineCamera(const ConstraintPoints& points,
                          const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>& image, const double* weights,
                          Eigen::Matrix<double, 2, 3>* M, Eigen::Vector2d* c) {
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
