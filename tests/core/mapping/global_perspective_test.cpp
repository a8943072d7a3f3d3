#include "core/mapping/global_perspective.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/mesh/primitives.h"
#include "tests/core/mapping/mls_test_util.h"

namespace flexi {
namespace {

ProjectionMatrix lookAtCamera() {
  // K [R | -R C]: focal 800 px, principal point (320, 240), camera at (0.5, -0.4, 6) looking at the origin.
  Eigen::Matrix3d K;
  K << 800, 0, 320, 0, 800, 240, 0, 0, 1;
  const Eigen::Vector3d C(0.5, -0.4, 6.0);
  const Eigen::Vector3d fwd = (-C).normalized();
  const Eigen::Vector3d right = fwd.cross(Eigen::Vector3d::UnitY()).normalized();
  const Eigen::Vector3d down = fwd.cross(right);
  Eigen::Matrix3d R;
  R.row(0) = right.transpose();
  R.row(1) = down.transpose();
  R.row(2) = fwd.transpose();
  ProjectionMatrix P;
  P.leftCols<3>() = K * R;
  P.col(3) = -K * R * C;
  return P;
}

TEST(GlobalPerspective, DltRecoversAnExactPinholeCamera) {
  const Mesh m = makeIcosphere(1.0, 2);
  const ProjectionMatrix truth = lookAtCamera();
  const auto ids = testing::spreadVertices(m.positions, 8);
  ConstraintPoints P(8, 3);
  ImagePoints q(8, 2);
  for (int i = 0; i < 8; ++i) {
    P.row(i) = m.positions.row(ids[i]);
    q.row(i) = projectPoint(truth, P.row(i).transpose()).transpose();
  }
  auto est = estimateProjectionDlt(P, q);
  ASSERT_TRUE(est.hasValue()) << est.status().toString();
  for (Eigen::Index v = 0; v < m.positions.rows(); ++v) {
    const Eigen::Vector3d p = m.positions.row(v).transpose();
    ASSERT_LT((projectPoint(*est, p) - projectPoint(truth, p)).norm(), 1e-6) << "vertex " << v;
  }
  // The local camera is the projection's Jacobian: check against central differences.
  LocalCamera cam;
  const Eigen::Vector3d p(0.3, 0.2, 0.9);
  projectPoint(*est, p, &cam);
  for (int k = 0; k < 3; ++k) {
    const double h = 1e-6;
    const Eigen::Vector2d d =
        (projectPoint(*est, p + h * Eigen::Vector3d::Unit(k)) - projectPoint(*est, p - h * Eigen::Vector3d::Unit(k))) /
        (2 * h);
    EXPECT_LT((d - cam.M.col(k)).norm(), 1e-5);
  }
}

TEST(GlobalPerspective, RejectsTooFewAndCoplanarPoints) {
  ConstraintPoints P(5, 3);
  P.setRandom();
  ImagePoints q(5, 2);
  q.setRandom();
  auto few = estimateProjectionDlt(P, q);
  ASSERT_FALSE(few.hasValue());
  EXPECT_NE(few.status().message().find("at least 6"), std::string::npos);

  ConstraintPoints flat(8, 3);
  ImagePoints qf(8, 2);
  for (int i = 0; i < 8; ++i) {
    flat.row(i) << std::cos(i * 0.8), std::sin(i * 1.1), 0.25;
    qf.row(i) << 100 + 50 * flat(i, 0), 80 + 40 * flat(i, 1) + 5 * i;
  }
  auto coplanar = estimateProjectionDlt(flat, qf);
  ASSERT_FALSE(coplanar.hasValue());
  EXPECT_NE(coplanar.status().message().find("coplanar"), std::string::npos);
}

TEST(GlobalPerspective, ProjectionIsFiniteOnThePrincipalPlane) {
  const ProjectionMatrix P = lookAtCamera();
  // A point with depth exactly zero: on the plane through the camera centre.
  const Eigen::Vector3d C(0.5, -0.4, 6.0);
  const Eigen::Vector3d right = (-C).normalized().cross(Eigen::Vector3d::UnitY()).normalized();
  LocalCamera cam;
  const Eigen::Vector2d t = projectPoint(P, C + right, &cam);
  EXPECT_TRUE(t.allFinite());
  EXPECT_TRUE(cam.M.allFinite());
}

}  // namespace
}  // namespace flexi
