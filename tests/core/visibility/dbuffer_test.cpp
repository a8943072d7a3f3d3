#include "core/visibility/dbuffer.h"

#include <gtest/gtest.h>

#include <random>

#include "core/mapping/mapping_solver.h"
#include "core/mesh/primitives.h"

namespace flexi {
namespace {

// Paper Fig. 2/3: a cylinder photographed from its side. T maps front and back onto the same image
// region; the constraints sit on the front, so F is smaller there and only the front is visible.
struct CylinderScene {
  Mesh mesh;
  Mapping mapping;
};

CylinderScene photographedCylinder() {
  CylinderScene s;
  s.mesh = makeCylinder(1.0, 3.0, 96, 48, /*capped=*/false);
  auto camera = [](const Eigen::Vector3d& p) { return Eigen::Vector2d(400 + 150 * p.y(), 600 - 150 * p.z()); };
  std::vector<Constraint> cs;
  for (int row : {8, 24, 40})
    for (int col : {-16, -8, 0, 8, 16}) {  // around angle 0 (+x, facing the camera)
      const int i = (col + 96) % 96;
      const int32_t v = row * 97 + i;
      cs.push_back({SurfacePoint::atVertex(v), camera(s.mesh.positions.row(v).transpose())});
    }
  auto m = computeMapping(s.mesh, cs, MappingMode::kAffine);
  EXPECT_TRUE(m.hasValue()) << m.status().toString();
  s.mapping = *m;
  return s;
}

TEST(DBuffer, OnlyTheFrontOfAPhotographedCylinderIsVisible) {
  const CylinderScene s = photographedCylinder();
  auto buffer = DBuffer::build(s.mesh.faces, s.mapping.image, s.mapping.distance_sum, 800, 1200);
  ASSERT_TRUE(buffer.hasValue()) << buffer.status().toString();
  // Sample points inside every face away from the silhouettes (|cos| small there).
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int front = 0, back = 0, front_visible = 0, back_visible = 0;
  for (int32_t f = 0; f < s.mesh.numFaces(); ++f)
    for (int k = 0; k < 4; ++k) {
      double b1 = u(rng), b2 = u(rng);
      if (b1 + b2 > 1) b1 = 1 - b1, b2 = 1 - b2;
      const Eigen::Vector3d bary(1 - b1 - b2, b1, b2);
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      Eigen::Vector2d t = Eigen::Vector2d::Zero();
      double F = 0;
      for (int c = 0; c < 3; ++c) {
        const int32_t v = s.mesh.faces(f, c);
        p += bary[c] * s.mesh.positions.row(v).transpose();
        t += bary[c] * s.mapping.image.row(v).transpose();
        F += bary[c] * s.mapping.distance_sum[v];
      }
      const double x = p.x() / p.head<2>().norm();
      if (std::abs(x) < 0.3) continue;
      const bool vis = buffer->visible(t, F);
      if (x > 0) {
        ++front;
        front_visible += vis;
      } else {
        ++back;
        back_visible += vis;
      }
    }
  EXPECT_EQ(front_visible, front) << "front points rejected: the tolerance is too tight";
  EXPECT_EQ(back_visible, 0) << "back points accepted: the tolerance is too loose";
  EXPECT_GT(front, 1000);
}

TEST(DBuffer, HoldsTheLeastFAndRejectsOutsideQueries) {
  // Two overlapping triangles at different constant F: the smaller wins where both cover.
  Triangles faces(2, 3);
  faces << 0, 1, 2, 3, 4, 5;
  ImagePoints T(6, 2);
  T << 0, 0, 10, 0, 0, 10, 0, 0, 10, 0, 0, 10;
  Eigen::VectorXd F(6);
  F << 2, 2, 2, 1, 1, 1;
  auto b = DBuffer::build(faces, T, F, 16, 16);
  ASSERT_TRUE(b.hasValue());
  EXPECT_FLOAT_EQ(b->depth(2, 2), 1.0f);
  EXPECT_TRUE(b->visible({2.3, 2.7}, 1.0));
  EXPECT_FALSE(b->visible({2.3, 2.7}, 2.0));
  EXPECT_FALSE(b->visible({12.5, 12.5}, 0.0));  // no triangle there
  EXPECT_FALSE(b->visible({-1.0, 2.0}, 0.0));   // outside the image
  EXPECT_FALSE(b->visible({2.0, 2.0}, std::nan("")));
  // Centres strictly below the hypotenuse x + y = 10: i + j <= 8, 45 pixels; the 10 centres on it
  // belong to a right-bottom edge and are excluded by the top-left rule.
  EXPECT_EQ(b->coveredPixels(), 45);
  EXPECT_FALSE(DBuffer::build(faces, T, F, 0, 16).hasValue());
}

}  // namespace
}  // namespace flexi
