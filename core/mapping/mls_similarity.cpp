#include "core/mapping/mls_similarity.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>

namespace flexi {

namespace {

// Rodrigues' formula for the rotation by |phi| about phi/|phi|.
Eigen::Matrix3d rodrigues(const Eigen::Vector3d& phi) {
  const double theta = phi.norm();
  if (theta < 1e-300) return Eigen::Matrix3d::Identity();
  const Eigen::Vector3d w = phi / theta;
  Eigen::Matrix3d W;
  W << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return Eigen::Matrix3d::Identity() + std::sin(theta) * W + (1.0 - std::cos(theta)) * (W * W);
}

// Solves (N + εI) x = r for the symmetric positive definite 4x4 N by an unrolled Cholesky
// factorization (Eigen's pivoting LDLT costs more than the rest of an iteration). Returns false
// when N is not numerically positive definite.
bool solveSpd4(const Eigen::Matrix4d& N, const Eigen::Vector4d& r, Eigen::Vector4d* x) {
  double L[4][4] = {};
  for (int j = 0; j < 4; ++j) {
    double d = N(j, j);
    for (int k = 0; k < j; ++k) d -= L[j][k] * L[j][k];
    if (!(d > 0)) return false;
    L[j][j] = std::sqrt(d);
    const double inv = 1.0 / L[j][j];
    for (int i = j + 1; i < 4; ++i) {
      double v = N(i, j);
      for (int k = 0; k < j; ++k) v -= L[i][k] * L[j][k];
      L[i][j] = v * inv;
    }
  }
  double y[4];
  for (int i = 0; i < 4; ++i) {
    double v = r[i];
    for (int k = 0; k < i; ++k) v -= L[i][k] * y[k];
    y[i] = v / L[i][i];
  }
  for (int i = 3; i >= 0; --i) {
    double v = y[i];
    for (int k = i + 1; k < 4; ++k) v -= L[k][i] * (*x)[k];
    (*x)[i] = v / L[i][i];
  }
  return true;
}

// Gram–Schmidt on the rows, keeping R in SO(3) over long BFS chains of relative updates.
void orthonormalize(Eigen::Matrix3d* R) {
  Eigen::Vector3d r0 = R->row(0).transpose().normalized();
  Eigen::Vector3d r1 = R->row(1).transpose();
  r1 = (r1 - r1.dot(r0) * r0).normalized();
  R->row(0) = r0.transpose();
  R->row(1) = r1.transpose();
  R->row(2) = r0.cross(r1).transpose();
}

}  // namespace

int refineSimilarity(const Eigen::Matrix3d& P, const Eigen::Matrix<double, 2, 3>& Q, const SimilarityOptions& options,
                     SimilarityCamera* cam) {
  // With y_i = s R p̂_i, the normal equations A^T W A x = A^T W B of §4.2 depend on the data only
  // through S = Σ w y y^T = s² R P R^T and C = Σ w q̂ y^T = s Q R^T, so each iteration is O(1).
  // x = (1 + Δs, v) with v = (1 + Δs) ω; we solve for δ = x - (1, 0, 0, 0), whose fixed point
  // δ = 0 is exactly the optimum, with a tiny Levenberg damping that only matters where the
  // constraints leave a direction undetermined (coplanar points seen edge-on).
  int it = 0;
  for (; it < options.max_iterations; ++it) {
    const Eigen::Matrix3d S = cam->s * cam->s * (cam->R * P * cam->R.transpose());
    const Eigen::Matrix<double, 2, 3> C = cam->s * (Q * cam->R.transpose());
    Eigen::Matrix4d N;
    N << S(0, 0) + S(1, 1), -S(1, 2), S(0, 2), 0.0,  //
        -S(1, 2), S(2, 2), 0.0, -S(0, 2),             //
        S(0, 2), 0.0, S(2, 2), -S(1, 2),              //
        0.0, -S(0, 2), -S(1, 2), S(0, 0) + S(1, 1);
    Eigen::Vector4d b(C(0, 0) + C(1, 1), -C(1, 2), C(0, 2), C(1, 0) - C(0, 1));
    const double scale = N.trace();
    if (!(scale > 0)) break;  // all constraint points coincide: nothing to fit
    const Eigen::Vector4d rhs = b - N.col(0);
    Eigen::Matrix4d Nd = N;
    Nd.diagonal().array() += 1e-12 * scale;
    Eigen::Vector4d delta;
    if (!solveSpd4(Nd, rhs, &delta) || !delta.allFinite()) break;
    double ds = delta[0];
    ds = std::clamp(ds, -0.5, 1.0);  // scale changes by at most a factor 2 per step
    Eigen::Vector3d phi = delta.tail<3>() / (1.0 + ds);
    const double theta = phi.norm();
    if (theta > options.max_step) phi *= options.max_step / theta;
    cam->s *= 1.0 + ds;
    cam->R = rodrigues(phi) * cam->R;
    if (std::abs(ds) < options.tolerance && phi.norm() < options.tolerance) {
      ++it;
      break;
    }
  }
  orthonormalize(&cam->R);
  return it;
}

SimilarityCamera similarityFromAffine(const Eigen::Matrix<double, 2, 3>& M_affine) {
  SimilarityCamera cam;
  Eigen::JacobiSVD<Eigen::Matrix<double, 2, 3>> svd(M_affine, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector2d d = svd.singularValues();
  cam.s = 0.5 * (d[0] + d[1]);
  if (!(cam.s > 0)) {
    cam.s = 1.0;
    return cam;
  }
  const Eigen::Matrix<double, 2, 3> R12 = svd.matrixU() * svd.matrixV().transpose().topRows<2>();
  cam.R.row(0) = R12.row(0);
  cam.R.row(1) = R12.row(1);
  cam.R.row(2) = R12.row(0).cross(R12.row(1));
  orthonormalize(&cam.R);
  return cam;
}

void solveMlsSimilarity(const Positions& V, const ConstraintPoints& points, const RowMatrix& weights,
                        const ImagePoints& q, const VertexAdjacency& adjacency, const Eigen::VectorXd& distance_sum,
                        const SimilarityOptions& options, ImagePoints* T, std::vector<LocalCamera>* cameras,
                        MappingStats* stats) {
  const int32_t nv = static_cast<int32_t>(V.rows());
  const Eigen::Index n = points.rows();
  T->resize(nv, 2);
  cameras->assign(static_cast<size_t>(nv), LocalCamera{});
  std::vector<SimilarityCamera> solved(static_cast<size_t>(nv));
  std::vector<char> done(static_cast<size_t>(nv), 0);

  // Seeds: vertices sorted by F; a BFS starts from each vertex not yet reached, so every
  // component is seeded at its least-F vertex.
  std::vector<int32_t> order(static_cast<size_t>(nv));
  for (int32_t v = 0; v < nv; ++v) order[v] = v;
  std::stable_sort(order.begin(), order.end(), [&](int32_t a, int32_t b) {
    const double fa = distance_sum[a], fb = distance_sum[b];
    return fa < fb || (std::isfinite(fa) && !std::isfinite(fb));
  });

  long long total = 0;
  int worst = 0, not_converged = 0, largest = 0;
  std::vector<int32_t> queue;
  queue.reserve(static_cast<size_t>(nv));
  std::vector<int32_t> parent(static_cast<size_t>(nv), -1);

  auto solveVertex = [&](int32_t v, const SimilarityCamera* init) {
    const double* w = weights.row(v).data();
    const WeightedMoments m = weightedMoments(points, w);
    Eigen::Vector2d q_star = Eigen::Vector2d::Zero();
    for (Eigen::Index i = 0; i < n; ++i) q_star += w[i] * q.row(i).transpose();
    if (m.wsum > 0) q_star /= m.wsum;
    Eigen::Matrix<double, 2, 3> Q = Eigen::Matrix<double, 2, 3>::Zero();
    for (Eigen::Index i = 0; i < n; ++i)
      Q += w[i] * (q.row(i).transpose() - q_star) * (points.row(i).transpose() - m.p_star).transpose();
    SimilarityCamera cam = init ? *init : similarityFromAffine(Q * regularizedInverse(m.scatter));
    const int iters = refineSimilarity(m.scatter, Q, options, &cam);
    total += iters;
    worst = std::max(worst, iters);
    if (iters >= options.max_iterations) ++not_converged;
    solved[v] = cam;
    LocalCamera& lc = (*cameras)[v];
    lc.M = cam.s * cam.R.topRows<2>();
    lc.c = q_star - lc.M * m.p_star;
    T->row(v) = (lc.M * V.row(v).transpose() + lc.c).transpose();
  };

  for (int32_t seed : order) {
    if (done[seed]) continue;
    queue.clear();
    queue.push_back(seed);
    done[seed] = 1;
    for (size_t head = 0; head < queue.size(); ++head) {
      const int32_t v = queue[head];
      solveVertex(v, parent[v] >= 0 ? &solved[parent[v]] : nullptr);
      for (int32_t k = adjacency.offsets[v]; k < adjacency.offsets[v + 1]; ++k) {
        const int32_t u = adjacency.neighbors[k];
        if (!done[u]) {
          done[u] = 1;
          parent[u] = v;
          queue.push_back(u);
        }
      }
    }
    if (static_cast<int>(queue.size()) > largest) {
      largest = static_cast<int>(queue.size());
      stats->seed_vertex = seed;
    }
  }
  stats->iterations_total = total;
  stats->iterations_max = worst;
  stats->iterations_mean = nv > 0 ? double(total) / nv : 0.0;
  stats->not_converged = not_converged;
}

}  // namespace flexi
