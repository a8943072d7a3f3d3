#include "core/mapping/mls_similarity.h"

#include <Eigen/Geometry>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace flexi {

namespace {

// Rodrigues' formula for the rotation by |phi| about phi/|phi|.
Eigen::Matrix3d rodrigues(const Eigen::Vector3d& phi) {
  // R = I + sinθ/θ Φ + (1 − cosθ)/θ² Φ², Φ = [phi]×; the coefficients by their Taylor series for
  // small θ (truncation error < θ⁶/5040 < 1e-22 below θ = 1e-3), which spares a sincos per step.
  const double t2 = phi.squaredNorm();
  double a, b;
  if (t2 < 1e-6) {
    a = 1.0 - t2 / 6.0 * (1.0 - t2 / 20.0);
    b = 0.5 - t2 / 24.0 * (1.0 - t2 / 30.0);
  } else {
    const double theta = std::sqrt(t2);
    a = std::sin(theta) / theta;
    b = (1.0 - std::cos(theta)) / t2;
  }
  Eigen::Matrix3d W;
  W << 0, -phi.z(), phi.y(), phi.z(), 0, -phi.x(), -phi.y(), phi.x(), 0;
  return Eigen::Matrix3d::Identity() + a * W + b * (W * W);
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
    const Eigen::Matrix3d RP = cam->R * P;
    const double s2 = cam->s * cam->s;
    // Only the entries of the symmetric S = s² R P R^T that the normal equations use.
    Eigen::Matrix3d S;
    S(0, 0) = s2 * RP.row(0).dot(cam->R.row(0));
    S(1, 1) = s2 * RP.row(1).dot(cam->R.row(1));
    S(2, 2) = s2 * RP.row(2).dot(cam->R.row(2));
    S(0, 2) = s2 * RP.row(0).dot(cam->R.row(2));
    S(1, 2) = s2 * RP.row(1).dot(cam->R.row(2));
    const Eigen::Matrix<double, 2, 3> C = cam->s * (Q * cam->R.transpose());
    Eigen::Matrix4d N;
    N << S(0, 0) + S(1, 1), -S(1, 2), S(0, 2), 0.0,  //
        -S(1, 2), S(2, 2), 0.0, -S(0, 2),            //
        S(0, 2), 0.0, S(2, 2), -S(1, 2),             //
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

void MlsSimilaritySolver::solve(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights,
                                const ImagePoints& q, const VertexAdjacency& adjacency, const Components& components,
                                const Eigen::VectorXd& distance_sum, const SimilarityOptions& options, ImagePoints* T,
                                std::vector<LocalCamera>* cameras, MappingStats* stats) {
  const int32_t nv = static_cast<int32_t>(V.rows());
  T->resize(nv, 2);
  cameras->resize(static_cast<size_t>(nv));
  solved_.resize(static_cast<size_t>(nv));
  done_.assign(static_cast<size_t>(nv), 0);
  parent_.assign(static_cast<size_t>(nv), -1);
  queue_.clear();
  queue_.reserve(static_cast<size_t>(nv));

  // Seeds: the least-F vertex of every component (O(#V), no sort).
  seed_.assign(static_cast<size_t>(components.count), -1);
  size_.assign(static_cast<size_t>(components.count), 0);
  for (int32_t v = 0; v < nv; ++v) {
    const int32_t c = components.label[v];
    ++size_[c];
    const int32_t s = seed_[c];
    if (s < 0 || distance_sum[v] < distance_sum[s]) seed_[c] = v;
  }

  momentTable(weights, points, &q, &moments_);
  long long total = 0;
  int worst = 0, not_converged = 0;
  auto solveVertex = [&](int32_t v, const SimilarityCamera* init) {
    const Eigen::Matrix3d P = moments_.scatterAt(v);
    const Eigen::Matrix<double, 2, 3> Q = moments_.crossAt(v);
    SimilarityCamera cam = init ? *init : similarityFromAffine(Q * regularizedInverse(P));
    const int iters = refineSimilarity(P, Q, options, &cam);
    total += iters;
    worst = std::max(worst, iters);
    if (iters >= options.max_iterations) ++not_converged;
    solved_[v] = cam;
    LocalCamera& lc = (*cameras)[v];
    lc.M = cam.s * cam.R.topRows<2>();
    lc.c = moments_.q_star.row(v).transpose() - lc.M * (moments_.p_star.row(v).transpose() + moments_.origin);
    T->row(v) = (lc.M * V.row(v).transpose() + lc.c).transpose();
  };

  int largest = -1;
  for (int32_t c = 0; c < components.count; ++c) {
    const int32_t seed = seed_[c];
    if (largest < 0 || size_[c] > size_[largest]) largest = c;
    const size_t first = queue_.size();
    queue_.push_back(seed);
    done_[seed] = 1;
    for (size_t head = first; head < queue_.size(); ++head) {
      const int32_t v = queue_[head];
      solveVertex(v, parent_[v] >= 0 ? &solved_[parent_[v]] : nullptr);
      for (int32_t k = adjacency.offsets[v]; k < adjacency.offsets[v + 1]; ++k) {
        const int32_t u = adjacency.neighbors[k];
        if (!done_[u]) {
          done_[u] = 1;
          parent_[u] = v;
          queue_.push_back(u);
        }
      }
    }
  }
  seed_vertex_ = largest >= 0 ? WeldedVertex{seed_[largest]} : kNoWeldedVertex;
  stats->iterations_total = total;
  stats->iterations_max = worst;
  stats->iterations_mean = nv > 0 ? double(total) / nv : 0.0;
  stats->not_converged = not_converged;
}

void solveMlsSimilarity(const Positions& V, const ConstraintPoints& points, const WeightMatrix& weights,
                        const ImagePoints& q, const VertexAdjacency& adjacency, const Eigen::VectorXd& distance_sum,
                        const SimilarityOptions& options, ImagePoints* T, std::vector<LocalCamera>* cameras,
                        MappingStats* stats) {
  MlsSimilaritySolver solver;
  solver.solve(V, points, weights, q, adjacency, connectedComponents(adjacency), distance_sum, options, T, cameras,
               stats);
}

}  // namespace flexi
