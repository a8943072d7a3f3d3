#include "core/mapping/global_perspective.h"

#include <Eigen/LU>
#include <Eigen/SVD>
#include <cmath>
#include <string>

namespace flexi {

Expected<ProjectionMatrix> estimateProjectionDlt(const ConstraintPoints& points, const ImagePoints& image) {
  const Eigen::Index n = points.rows();
  if (n < 6) return failedPrecondition("global-perspective needs at least 6 constraints, got " + std::to_string(n));
  // Normalization: centroid to the origin, mean distance sqrt(3) in 3D and sqrt(2) in 2D.
  const Eigen::RowVector3d pc = points.colwise().mean();
  const Eigen::RowVector2d qc = image.colwise().mean();
  double pd = 0, qd = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    pd += (points.row(i) - pc).norm();
    qd += (image.row(i) - qc).norm();
  }
  pd /= n, qd /= n;
  if (!(pd > 0) || !(qd > 0)) return failedPrecondition("global-perspective: constraint points coincide");
  const double ps = std::sqrt(3.0) / pd, qs = std::sqrt(2.0) / qd;
  Eigen::Matrix4d T3 = Eigen::Matrix4d::Identity();
  T3.topLeftCorner<3, 3>() *= ps;
  T3.topRightCorner<3, 1>() = -ps * pc.transpose();
  Eigen::Matrix3d T2 = Eigen::Matrix3d::Identity();
  T2.topLeftCorner<2, 2>() *= qs;
  T2.topRightCorner<2, 1>() = -qs * qc.transpose();

  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(2 * n, 12);
  for (Eigen::Index i = 0; i < n; ++i) {
    Eigen::RowVector4d X;
    X << ps * (points.row(i) - pc), 1.0;
    const double x = qs * (image(i, 0) - qc[0]), y = qs * (image(i, 1) - qc[1]);
    A.block<1, 4>(2 * i, 4) = -X;
    A.block<1, 4>(2 * i, 8) = y * X;
    A.block<1, 4>(2 * i + 1, 0) = X;
    A.block<1, 4>(2 * i + 1, 8) = -x * X;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  // A unique solution needs a one-dimensional null space: the second smallest singular value
  // must stand clear of zero. Coplanar points leave a 4-dimensional family.
  if (A.rows() >= 12 && sv[10] < 1e-9 * sv[0])
    return failedPrecondition(
        "global-perspective: the constraint mesh points are coplanar or collinear, so no unique "
        "3x4 camera exists; use at least 6 points not on one plane");
  const Eigen::VectorXd h = svd.matrixV().col(11);
  ProjectionMatrix Pn;
  Pn << h.segment<4>(0).transpose(), h.segment<4>(4).transpose(), h.segment<4>(8).transpose();
  ProjectionMatrix P = T2.inverse() * Pn * T3;
  // Sign: constraint points in front of the camera.
  double wsum = 0;
  for (Eigen::Index i = 0; i < n; ++i) wsum += P.row(2).head<3>().dot(points.row(i)) + P(2, 3);
  if (wsum < 0) P = -P;
  P /= P.norm();
  if (!P.allFinite()) return failedPrecondition("global-perspective: the DLT produced no finite camera");
  return P;
}

Eigen::Vector2d projectPoint(const ProjectionMatrix& P, const Eigen::Vector3d& p, LocalCamera* camera) {
  const Eigen::Vector3d x = P.leftCols<3>() * p + P.col(3);
  double w = x[2];
  const double eps = 1e-12 * P.norm();
  if (std::abs(w) < eps) w = w < 0 ? -eps : eps;
  const Eigen::Vector2d t(x[0] / w, x[1] / w);
  if (camera) {
    camera->M.row(0) = (P.row(0).head<3>() - t[0] * P.row(2).head<3>()) / w;
    camera->M.row(1) = (P.row(1).head<3>() - t[1] * P.row(2).head<3>()) / w;
    camera->c = t - camera->M * p;
  }
  return t;
}

}  // namespace flexi
