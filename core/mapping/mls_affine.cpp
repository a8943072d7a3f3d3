#include "core/mapping/mls_affine.h"

namespace flexi {

void solveMlsAffine(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights,
                    const ImagePoints& q, MomentTable* scratch, ImagePoints* T, std::vector<LocalCamera>* cameras) {
  const Eigen::Index nv = V.rows();
  momentTable(weights, points, &q, scratch);
  const MomentTable& t = *scratch;
  T->resize(nv, 2);
  cameras->resize(static_cast<size_t>(nv));
  for (Eigen::Index v = 0; v < nv; ++v) {
    LocalCamera& cam = (*cameras)[v];
    cam.M = t.crossAt(v) * regularizedInverse(t.scatterAt(v));
    cam.c = t.q_star.row(v).transpose() - cam.M * (t.p_star.row(v).transpose() + t.origin);
    T->row(v) = (cam.M * V.row(v).transpose() + cam.c).transpose();
  }
}

MlsAffineSolver::MlsAffineSolver(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights) {
  rebuild(V, points, weights);
}

void MlsAffineSolver::rebuild(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights) {
  V_ = V;
  const Eigen::Index nv = V.rows();
  momentTable(weights, points, nullptr, &moments_);
  const MomentTable& t = moments_;
  // Per vertex: u = P^{-1} (v − p*), beta = 1/Σw − p*·u, and the rows of P^{-1} with gamma_k = P^{-1}_k · p*,
  // all relative to the origin of the moment table. Then
  //   a_i(v)    = w_i (beta + p_i · u)
  //   g_i(v)[k] = w_i (P^{-1}_k · p_i − gamma_k)
  // are elementwise products of W with rank-3 matrix products, computed by GEMM.
  Eigen::MatrixXd& U = U_;
  Eigen::MatrixXd* Rk = Rk_;
  Eigen::VectorXd& beta = beta_;
  Eigen::VectorXd* gamma = gamma_;
  U.resize(nv, 3);
  beta.resize(nv);
  for (int k = 0; k < 3; ++k) Rk[k].resize(nv, 3), gamma[k].resize(nv);
  for (Eigen::Index v = 0; v < nv; ++v) {
    const Eigen::Matrix3d Pinv = regularizedInverse(t.scatterAt(v));
    const Eigen::Vector3d ps = t.p_star.row(v).transpose();
    const Eigen::Vector3d u = Pinv * (V.row(v).transpose() - t.origin - ps);
    U.row(v) = u.transpose();
    beta[v] = (t.wsum[v] > 0 ? 1.0 / t.wsum[v] : 0.0) - ps.dot(u);
    for (int k = 0; k < 3; ++k) {
      Rk[k].row(v) = Pinv.row(k);
      gamma[k][v] = Pinv.row(k).dot(ps);
    }
  }
  // The rank-3 products are explicit loops: GEMM with an inner dimension of 3 spends its time
  // packing. Column-major everywhere, so the inner loops over vertices vectorize.
  const Eigen::Index n = points.rows();
  a_.resize(nv, n);
  for (auto& g : g_) g.resize(nv, n);
  const double *u0 = U.col(0).data(), *u1 = U.col(1).data(), *u2 = U.col(2).data(), *bt = beta.data();
  for (Eigen::Index i = 0; i < n; ++i) {
    const double px = points(i, 0) - t.origin[0], py = points(i, 1) - t.origin[1], pz = points(i, 2) - t.origin[2];
    const double* w = weights.col(i).data();
    double* a = a_.col(i).data();
    for (Eigen::Index v = 0; v < nv; ++v) a[v] = w[v] * (bt[v] + u0[v] * px + u1[v] * py + u2[v] * pz);
    for (int k = 0; k < 3; ++k) {
      const double *r0 = Rk[k].col(0).data(), *r1 = Rk[k].col(1).data(), *r2 = Rk[k].col(2).data(),
                   *gm = gamma[k].data();
      double* g = g_[k].col(i).data();
      for (Eigen::Index v = 0; v < nv; ++v) g[v] = w[v] * (r0[v] * px + r1[v] * py + r2[v] * pz - gm[v]);
    }
  }
}

void MlsAffineSolver::map(const ImagePoints& q, ImagePoints* T, std::vector<LocalCamera>* cameras) const {
  const Eigen::Index nv = a_.rows();
  // Column sweeps (vectorized): T(:, r) = Σ_i a(:, i) q_ir and M(r, k)(:) = Σ_i g_k(:, i) q_ir.
  const Eigen::Index n = a_.cols();
  Eigen::MatrixXd* Mk = Mk_;  // Mk[k] column r is M(r, k)
  q_.resize(nv, 2);           // T in column-major form
  q_.setZero();
  for (int k = 0; k < 3; ++k) Mk[k].setZero(nv, 2);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double qx = q(i, 0), qy = q(i, 1);
    const double* a = a_.col(i).data();
    double *tx = q_.col(0).data(), *ty = q_.col(1).data();
    for (Eigen::Index v = 0; v < nv; ++v) tx[v] += a[v] * qx, ty[v] += a[v] * qy;
    for (int k = 0; k < 3; ++k) {
      const double* g = g_[k].col(i).data();
      double *mx = Mk[k].col(0).data(), *my = Mk[k].col(1).data();
      for (Eigen::Index v = 0; v < nv; ++v) mx[v] += g[v] * qx, my[v] += g[v] * qy;
    }
  }
  *T = q_;
  cameras->resize(static_cast<size_t>(nv));
  for (Eigen::Index v = 0; v < nv; ++v) {
    LocalCamera& cam = (*cameras)[v];
    for (int r = 0; r < 2; ++r)
      for (int k = 0; k < 3; ++k) cam.M(r, k) = Mk[k](v, r);
    cam.c = T->row(v).transpose() - cam.M * V_.row(v).transpose();
  }
}

void MlsAffineSolver::applyImageDelta(int i, const Eigen::Vector2d& dq, ImagePoints* T,
                                      std::vector<LocalCamera>* cameras) const {
  const Eigen::Index nv = a_.rows();
  const double dx = dq[0], dy = dq[1];
  const double* a = a_.col(i).data();
  const double* g0 = g_[0].col(i).data();
  const double* g1 = g_[1].col(i).data();
  const double* g2 = g_[2].col(i).data();
  for (Eigen::Index v = 0; v < nv; ++v) {
    (*T)(v, 0) += a[v] * dx, (*T)(v, 1) += a[v] * dy;
    LocalCamera& cam = (*cameras)[v];
    cam.M(0, 0) += dx * g0[v], cam.M(0, 1) += dx * g1[v], cam.M(0, 2) += dx * g2[v];
    cam.M(1, 0) += dy * g0[v], cam.M(1, 1) += dy * g1[v], cam.M(1, 2) += dy * g2[v];
    // c = T − M v changes by a dq − (dq g^T) v.
    const double gv = g0[v] * V_(v, 0) + g1[v] * V_(v, 1) + g2[v] * V_(v, 2);
    cam.c[0] += (a[v] - gv) * dx, cam.c[1] += (a[v] - gv) * dy;
  }
}

}  // namespace flexi
