// The synthetic photographed-object experiment of issue 2: model and photographed object differ
// in proportions (taper, width, height, bend) and the photo has strong perspective. Reports the
// mean reprojection error of every mode over the vertices visible in the photo.

#include "core/synthetic/photo_scene.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "core/mapping/mapping_solver.h"

namespace flexi {
namespace {

TEST(PhotoScene, GroundTruthIsConsistent) {
  const PhotoScene s = makePhotoScene();
  ASSERT_EQ(s.truth.rows(), s.model.numVertices());
  ASSERT_EQ(static_cast<int>(s.constraints.size()), 12);
  int visible = 0;
  for (char v : s.visible) visible += v;
  // About half of a convex object faces the camera (a bit less under perspective).
  EXPECT_GT(visible, s.model.numVertices() / 3);
  EXPECT_LT(visible, 2 * s.model.numVertices() / 3);
  for (const Constraint& c : s.constraints) {
    EXPECT_TRUE(s.visible[c.mesh.vertex]) << "constraint on a hidden vertex " << c.mesh.vertex;
    EXPECT_EQ(c.image, s.truth.row(c.mesh.vertex).transpose());
    EXPECT_GT(c.image.x(), 0);
    EXPECT_LT(c.image.x(), s.image_width);
    EXPECT_GT(c.image.y(), 0);
    EXPECT_LT(c.image.y(), s.image_height);
  }
}

TEST(PhotoScene, LocalCamerasBeatGlobalOnesOnAnObjectOfOtherProportions) {
  const PhotoScene s = makePhotoScene();
  auto solver = MappingSolver::create(s.model);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(s.constraints).isOk());
  double err[4];
  int k = 0;
  std::printf("mode                mean px   max px   (visible vertices of a %dx%d photo)\n", s.image_width,
              s.image_height);
  for (MappingMode mode :
       {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine, MappingMode::kGlobalPerspective}) {
    auto m = solver->solve(mode);
    ASSERT_TRUE(m.hasValue()) << m.status().toString();
    const ReprojectionError e = reprojectionError(s, (*m)->image);
    std::printf("%-18s %8.2f %8.2f\n", toString(mode), e.mean, e.max);
    err[k++] = e.mean;
  }
  // Measured: affine 5.4, similarity 12.7, global-affine 19.9, global-perspective 13.2 px.
  EXPECT_LT(err[0], 0.5 * err[2]) << "affine MLS should at least halve the global affine error";
  EXPECT_LT(err[0], err[3]) << "affine MLS should beat a global pinhole camera on a differently shaped object";
  EXPECT_LT(err[1], err[2]) << "similarity MLS should beat the global affine camera";
}

TEST(PhotoScene, WhenModelAndObjectAgreeAndTheCameraIsFarEveryLocalModeIsNearlyExact) {
  // Same proportions, weak perspective: the paper's assumption holds, errors collapse.
  PhotoSceneOptions o;
  o.object_radius_bottom = o.object_radius_top = 1.0;
  o.object_height = 3.0;
  o.object_bend = 0.0;
  o.camera_distance = 200.0;
  o.focal_px = 40000.0;
  const PhotoScene s = makePhotoScene(o);
  auto solver = MappingSolver::create(s.model);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(s.constraints).isOk());
  for (MappingMode mode : {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalPerspective}) {
    auto m = solver->solve(mode);
    ASSERT_TRUE(m.hasValue());
    EXPECT_LT(reprojectionError(s, (*m)->image).mean, 1.0) << toString(mode);
  }
}

}  // namespace
}  // namespace flexi
