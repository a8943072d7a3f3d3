#include "core/mesh/smooth_normals.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/mesh/primitives.h"

namespace flexi {
namespace {

TEST(SmoothNormals, IcosphereNormalsPointOutwardAlongTheRadius) {
  const Mesh sphere = makeIcosphere(2.0, 3);
  const Normals n = smoothVertexNormals(sphere);
  ASSERT_EQ(n.rows(), sphere.positions.rows());
  for (Eigen::Index v = 0; v < n.rows(); ++v) {
    EXPECT_NEAR(n.row(v).norm(), 1.0, 1e-12);
    EXPECT_GT(n.row(v).dot(sphere.positions.row(v).normalized()), 0.999) << v;
  }
}

TEST(SmoothNormals, AreaWeightsAndWelding) {
  // Two faces meeting along the x axis, the second twice as large, with cross products (0, 1, -1)
  // and (0, -2, -2). Vertices 4 and 5 duplicate 0 and 1 (a UV seam); vertex 6 is unreferenced.
  Mesh mesh;
  mesh.positions.resize(7, 3);
  mesh.positions << 0, 0, 0, 1, 0, 0, 0, -1, -1, 0, 2, -2, 0, 0, 0, 1, 0, 0, 5, 5, 5;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 5, 4, 3;
  const Normals n = smoothVertexNormals(mesh);
  // Area-weighted sum (0, -1, -3); averaging unit normals instead would give (0, 0, -1).
  const Eigen::RowVector3d shared = Eigen::RowVector3d(0, -1, -3).normalized();
  for (int v : {0, 1, 4, 5}) EXPECT_NEAR((n.row(v) - shared).norm(), 0.0, 1e-12) << v;
  EXPECT_NEAR((n.row(2) - Eigen::RowVector3d(0, 1, -1).normalized()).norm(), 0.0, 1e-12);
  EXPECT_NEAR((n.row(3) - Eigen::RowVector3d(0, -1, -1).normalized()).norm(), 0.0, 1e-12);
  EXPECT_EQ(n.row(6), Eigen::RowVector3d(0, 0, 1));  // unreferenced: the documented fallback
}

TEST(SmoothNormals, DegenerateFacesGiveTheFallbackNormal) {
  Mesh mesh;
  mesh.positions.resize(3, 3);
  mesh.positions << 0, 0, 0, 1, 1, 1, 2, 2, 2;  // collinear
  mesh.faces.resize(1, 3);
  mesh.faces << 0, 1, 2;
  const Normals n = smoothVertexNormals(mesh);
  for (Eigen::Index v = 0; v < 3; ++v) EXPECT_EQ(n.row(v), Eigen::RowVector3d(0, 0, 1));
}

}  // namespace
}  // namespace flexi
