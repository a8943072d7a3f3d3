#include "core/mapping/mls_affine.h"

namespace flexi {

MlsAffineSolver::MlsAffineSolver(const Positions& V, const ConstraintPoints& points, const RowMatrix& weights)
    : V_(V), a_(V.rows(), points.rows()), g_(V.rows(), 3 * points.rows()) {
  const Eigen::Index nv = V.rows(), n = points.rows();
  for (Eigen::Index v = 0; v < nv; ++v) {
    const double* w = weights.row(v).data();
    const WeightedMoments m = weightedMoments(points, w);
    const Eigen::Matrix3d Pinv = regularizedInverse(m.scatter);
    const Eigen::Vector3d d = V.row(v).transpose() - m.p_star;
    const Eigen::Vector3d Pd = Pinv * d;  // P^{-1} symmetric: g_i·d = w_i p̂_i·(P^{-1} d)
    const double inv_wsum = m.wsum > 0 ? 1.0 / m.wsum : 0.0;
    double* a = a_.row(v).data();
    double* g = g_.row(v).data();
    for (Eigen::Index i = 0; i < n; ++i) {
      const Eigen::Vector3d ph = points.row(i).transpose() - m.p_star;
      const Eigen::Vector3d gi = w[i] * (Pinv * ph);
      g[3 * i + 0] = gi[0], g[3 * i + 1] = gi[1], g[3 * i + 2] = gi[2];
      a[i] = w[i] * inv_wsum + w[i] * ph.dot(Pd);
    }
  }
}

void MlsAffineSolver::map(const ImagePoints& q, ImagePoints* T, std::vector<LocalCamera>* cameras) const {
  const Eigen::Index nv = a_.rows(), n = a_.cols();
  T->resize(nv, 2);
  cameras->resize(static_cast<size_t>(nv));
  for (Eigen::Index v = 0; v < nv; ++v) {
    const double* a = a_.row(v).data();
    const double* g = g_.row(v).data();
    double tx = 0, ty = 0;
    Eigen::Matrix<double, 2, 3> M = Eigen::Matrix<double, 2, 3>::Zero();
    for (Eigen::Index i = 0; i < n; ++i) {
      const double qx = q(i, 0), qy = q(i, 1);
      tx += a[i] * qx, ty += a[i] * qy;
      M(0, 0) += qx * g[3 * i], M(0, 1) += qx * g[3 * i + 1], M(0, 2) += qx * g[3 * i + 2];
      M(1, 0) += qy * g[3 * i], M(1, 1) += qy * g[3 * i + 1], M(1, 2) += qy * g[3 * i + 2];
    }
    (*T)(v, 0) = tx, (*T)(v, 1) = ty;
    LocalCamera& cam = (*cameras)[v];
    cam.M = M;
    cam.c = Eigen::Vector2d(tx, ty) - M * V_.row(v).transpose();
  }
}

void MlsAffineSolver::applyImageDelta(int i, const Eigen::Vector2d& dq, ImagePoints* T,
                                      std::vector<LocalCamera>* cameras) const {
  const Eigen::Index nv = a_.rows();
  const double dx = dq[0], dy = dq[1];
  for (Eigen::Index v = 0; v < nv; ++v) {
    const double a = a_(v, i);
    const double* g = g_.row(v).data() + 3 * i;
    (*T)(v, 0) += a * dx, (*T)(v, 1) += a * dy;
    LocalCamera& cam = (*cameras)[v];
    cam.M(0, 0) += dx * g[0], cam.M(0, 1) += dx * g[1], cam.M(0, 2) += dx * g[2];
    cam.M(1, 0) += dy * g[0], cam.M(1, 1) += dy * g[1], cam.M(1, 2) += dy * g[2];
    // c = T - M v changes by a dq - (dq g^T) v.
    const double gv = g[0] * V_(v, 0) + g[1] * V_(v, 1) + g[2] * V_(v, 2);
    cam.c[0] += (a - gv) * dx, cam.c[1] += (a - gv) * dy;
  }
}

}  // namespace flexi
