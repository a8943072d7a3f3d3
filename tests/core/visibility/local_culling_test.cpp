// Viewing directions of the local cameras and the facing formulas (core/visibility/local_culling.h).
#include "core/visibility/local_culling.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "core/mapping/mapping_solver.h"
#include "core/mesh/smooth_normals.h"
#include "core/synthetic/photo_scene.h"

namespace flexi {
namespace {

TEST(LocalCulling, SimilarityCameraLooksAlongTheThirdRowOfR) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 50; ++k) {
    const Eigen::Matrix3d R = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
    LocalCamera cam;
    const double s = 0.5 + 100.0 * (u(rng) + 1.0);
    cam.M = s * R.topRows<2>();
    cam.c = Eigen::Vector2d(u(rng), u(rng)) * 500.0;
    const Eigen::Vector3d toward = towardLocalCamera(cam);
    // Toward the camera: minus the optical axis r3 (image x right, y down, z forward).
    EXPECT_LT((toward + R.row(2).transpose()).norm(), 1e-12) << k;
  }
}

TEST(LocalCulling, AffineCameraDirectionIsOrthogonalToBothRowsAndOriented) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 50; ++k) {
    LocalCamera cam;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 3; ++j) cam.M(i, j) = 300.0 * u(rng);
    const Eigen::Vector3d t = towardLocalCamera(cam);
    const Eigen::Vector3d m1 = cam.M.row(0).transpose(), m2 = cam.M.row(1).transpose();
    EXPECT_NEAR(t.norm(), 1.0, 1e-12);
    EXPECT_NEAR(t.dot(m1) / m1.norm(), 0.0, 1e-12);
    EXPECT_NEAR(t.dot(m2) / m2.norm(), 0.0, 1e-12);
    EXPECT_LT(m1.cross(m2).dot(t), 0.0);  // m1 x m2 points away from the camera
  }
  // Parallel rows (a degenerate camera) give no direction, and no facing.
  LocalCamera flat;
  flat.M << 1, 2, 3, 2, 4, 6;
  EXPECT_EQ(towardLocalCamera(flat), Eigen::Vector3d::Zero());
  const float n[3] = {0, 0, 1}, zero[3] = {0, 0, 0};
  EXPECT_EQ(facingCos(n, zero), 0.0f);
}

TEST(LocalCulling, FacingWeightRampsFromTheThresholdToHeadOn) {
  EXPECT_FLOAT_EQ(facingWeight(1.0f, 0.1f), 1.0f);
  EXPECT_FLOAT_EQ(facingWeight(0.1f, 0.1f), 1e-3f);  // the floor at the culling boundary
  EXPECT_FLOAT_EQ(facingWeight(-1.0f, 0.1f), 1e-3f);
  EXPECT_NEAR(facingWeight(0.55f, 0.1f), 0.25f, 1e-6);
  float last = 0.0f;
  for (float c = -1.0f; c <= 1.0f; c += 0.01f) {
    const float w = facingWeight(c, 0.1f);
    EXPECT_GE(w, last);
    last = w;
  }
  const float a[3] = {1, 1, 0}, b[3] = {2, 0, 0};
  EXPECT_NEAR(facingCos(a, b), std::sqrt(0.5f), 1e-6);
}

TEST(LocalCulling, RecoveredCamerasSeeTheFrontOfAPhotographedObject) {
  // The warped object under strong perspective (photo_scene.h), affine mapping from its 12
  // constraints: a vertex's normal faces its local camera exactly where the object vertex truly
  // faces the photo's camera, up to a narrow band along the silhouettes.
  const PhotoScene scene = makePhotoScene();
  auto mapping = computeMapping(scene.model, scene.constraints, MappingMode::kAffine);
  ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
  auto toward = towardLocalCameras(*mapping);
  ASSERT_TRUE(toward.hasValue());
  const Normals normals = smoothVertexNormals(scene.model);
  // Kept by culling (c > 0.1) against truly facing the camera: the kept vertices must be the
  // front, and the front must be kept but for the grazing band (c <= 0.1 is about 84 degrees and
  // beyond, a few percent of the front).
  int kept = 0, kept_front = 0, front = 0, front_kept = 0;
  for (Eigen::Index v = 0; v < normals.rows(); ++v) {
    const float n[3] = {float(normals(v, 0)), float(normals(v, 1)), float(normals(v, 2))};
    const bool k = facingCos(n, &(*toward)[3 * v]) > 0.1f;
    kept += k;
    kept_front += k && scene.visible[v];
    front += scene.visible[v];
    front_kept += k && scene.visible[v];
  }
  const double precision = double(kept_front) / kept, recall = double(front_kept) / front;
  std::printf("local cameras: %d vertices kept, %.4f of them truly front; %.4f of the %d front vertices kept\n",
              kept, precision, recall, front);
  // Measured 0.963 and 1.000: the extra kept vertices are on the rims, whose welded normals
  // average the side's and the cap's (the texel-level precision is 0.988, ground_truth_test).
  EXPECT_GT(precision, 0.95);
  EXPECT_GT(recall, 0.98);
  // A camera count that does not match is an error, not a crash.
  Mapping broken = *mapping;
  broken.cameras.pop_back();
  EXPECT_FALSE(towardLocalCameras(broken).hasValue());
  EXPECT_FALSE(validateLocalCull({true, 1.0, true}).isOk());
  EXPECT_FALSE(validateLocalCull({true, std::nan(""), true}).isOk());
  EXPECT_TRUE(validateLocalCull({}).isOk());
}

}  // namespace
}  // namespace flexi
