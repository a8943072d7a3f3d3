// The modes beyond the paper (issue 14, part 2) on photographed scenes with ground truth
// (core/synthetic/photo_scene.h): `perspective` (a global pinhole camera plus the local affine MLS
// of its residuals) and `auto` (per sticker, the mode with the least leave-one-out error). Each
// scene is photographed with 12 constraints whose image points carry 0.5 px of click noise, over
// many seeds; the error is the mean reprojection error over the visible vertices.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "core/mapping/leave_one_out.h"
#include "core/mapping/mapping_solver.h"
#include "core/synthetic/photo_scene.h"

namespace flexi {
namespace {

struct Scene {
  const char* name;
  PhotoSceneOptions options;
};

// Photographed objects that differ from the model by perspective, proportions, taper and bend.
std::vector<Scene> scenes() {
  std::vector<Scene> out;
  PhotoSceneOptions o;
  o.segments = 64;
  o.stacks = 32;
  out.push_back({"tapered, bent, strong perspective (default)", o});
  PhotoSceneOptions p = o;  // mostly perspective and proportions
  p.object_radius_bottom = p.object_radius_top = 1.3;
  p.object_height = 2.2;
  p.object_bend = 0.0;
  out.push_back({"wider and shorter, strong perspective", p});
  PhotoSceneOptions near = p;  // very close camera
  near.camera_distance = 3.6;
  near.focal_px = 800;
  out.push_back({"wider and shorter, very close camera", near});
  PhotoSceneOptions side = p;
  side.camera_azimuth = 35;
  side.camera_elevation = 1.4;
  out.push_back({"proportions, camera above and to the side", side});
  PhotoSceneOptions bent = o;  // shape difference, weak perspective
  bent.object_bend = 0.7;
  bent.camera_distance = 14;
  bent.focal_px = 3000;
  out.push_back({"strongly bent, weak perspective", bent});
  PhotoSceneOptions taper = o;
  taper.object_bend = 0.0;
  taper.camera_distance = 9;
  taper.focal_px = 2000;
  out.push_back({"tapered, moderate perspective", taper});
  return out;
}

struct ModeErrors {
  std::map<MappingMode, double> mean;  // mean over seeds of the mean reprojection error
  std::map<MappingMode, int> chosen;   // auto's choices
};

ModeErrors evaluate(const PhotoScene& scene, int seeds, double noise_px) {
  auto solver = MappingSolver::create(scene.model);
  EXPECT_TRUE(solver.hasValue());
  ModeErrors out;
  std::mt19937 rng(1234);
  std::normal_distribution<double> click(0.0, noise_px);
  for (int seed = 0; seed < seeds; ++seed) {
    std::vector<Constraint> c = scene.constraints;
    for (Constraint& k : c) k.image += Eigen::Vector2d(click(rng), click(rng));
    EXPECT_TRUE(solver->setConstraints(c).isOk());
    for (MappingMode mode : {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kPerspective,
                             MappingMode::kAuto, MappingMode::kGlobalPerspective}) {
      auto m = solver->solve(mode);
      EXPECT_TRUE(m.hasValue()) << toString(mode) << ": " << m.status().toString();
      if (!m) continue;
      out.mean[mode] += reprojectionError(scene, (*m)->image).mean / seeds;
      if (mode == MappingMode::kAuto) {
        ++out.chosen[(*m)->stats.mode_used];
        if (std::getenv("FLEXI_DEBUG_LOO") && seed == 0)
          for (const auto& [mm, rms] : (*m)->stats.leave_one_out_rms) std::printf("  loo %s %.2f\n", toString(mm), rms);
      }
    }
  }
  return out;
}

TEST(MappingModes, PerspectiveAndAutoBeatAffineOnPhotographedScenes) {
  const int kSeeds = 12;
  double log_auto_over_affine = 0;
  int count = 0;
  std::printf("%-46s %8s %8s %8s %8s %8s   auto chose (a/s/p)\n", "scene (mean px over visible vertices)", "affine",
              "simil.", "persp.", "auto", "pinhole");
  for (const Scene& s : scenes()) {
    const PhotoScene scene = makePhotoScene(s.options);
    ModeErrors e = evaluate(scene, kSeeds, 0.5);
    const double affine = e.mean[MappingMode::kAffine], similarity = e.mean[MappingMode::kSimilarity],
                 perspective = e.mean[MappingMode::kPerspective], automatic = e.mean[MappingMode::kAuto];
    std::printf("%-46s %8.2f %8.2f %8.2f %8.2f %8.2f   %d/%d/%d\n", s.name, affine, similarity, perspective, automatic,
                e.mean[MappingMode::kGlobalPerspective], e.chosen[MappingMode::kAffine],
                e.chosen[MappingMode::kSimilarity], e.chosen[MappingMode::kPerspective]);
    const double best = std::min({affine, similarity, perspective});
    EXPECT_LE(automatic, 1.05 * best) << s.name << ": auto is more than 5% worse than the best single mode";
    // perspective never worse than its affine base (it falls back where its camera does not help).
    EXPECT_LE(perspective, 1.02 * affine) << s.name;
    log_auto_over_affine += std::log(automatic / affine);
    ++count;
  }
  const double geometric = std::exp(log_auto_over_affine / count);
  std::printf("auto / affine, geometric mean over the scenes: %.3f\n", geometric);
  EXPECT_LE(geometric, 0.85);
}

TEST(MappingModes, PerspectiveCutsTheErrorWhereTheObjectDiffersByPerspectiveAndProportions) {
  for (const Scene& s : scenes()) {
    if (std::string(s.name).find("proportions") == std::string::npos &&
        std::string(s.name).find("wider and shorter") == std::string::npos)
      continue;
    const PhotoScene scene = makePhotoScene(s.options);
    ModeErrors e = evaluate(scene, 12, 0.5);
    EXPECT_LE(e.mean[MappingMode::kPerspective], 0.8 * e.mean[MappingMode::kAffine]) << s.name;
  }
}

TEST(MappingModes, PerspectiveFallsBackToItsAffineBaseAndSaysWhy) {
  PhotoSceneOptions o;
  o.segments = 32;
  o.stacks = 16;
  const PhotoScene scene = makePhotoScene(o);
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  // 5 constraints: no camera. The mapping is exactly affine's.
  std::vector<Constraint> few(scene.constraints.begin(), scene.constraints.begin() + 5);
  ASSERT_TRUE(solver->setConstraints(few).isOk());
  const ImagePoints affine = (*solver->solve(MappingMode::kAffine))->image;
  auto p = solver->solve(MappingMode::kPerspective);
  ASSERT_TRUE(p.hasValue()) << p.status().toString();
  EXPECT_EQ((*p)->image, affine);
  EXPECT_EQ((*p)->stats.mode_used, MappingMode::kAffine);
  EXPECT_NE((*p)->stats.perspective_fallback.find("fewer than 6"), std::string::npos) << (*p)->stats.perspective_fallback;
  EXPECT_EQ((*p)->mode, MappingMode::kPerspective);
  // Coplanar constraint points (all on the cap at the top): no unique camera either.
  std::vector<Constraint> flat;
  const Mesh& m = scene.model;
  const double top = m.positions.col(2).maxCoeff();
  for (Eigen::Index v = 0; v < m.numVertices() && flat.size() < 8; v += 3)
    if (std::abs(m.positions(v, 2) - top) < 1e-9) flat.push_back({SurfacePoint::atVertex(static_cast<int32_t>(v)), scene.truth.row(v).transpose()});
  ASSERT_GE(flat.size(), 6u);
  ASSERT_TRUE(solver->setConstraints(flat).isOk());
  const ImagePoints flat_affine = (*solver->solve(MappingMode::kAffine))->image;
  p = solver->solve(MappingMode::kPerspective);
  ASSERT_TRUE(p.hasValue()) << p.status().toString();
  EXPECT_EQ((*p)->image, flat_affine);
  EXPECT_NE((*p)->stats.perspective_fallback.find("no pinhole camera"), std::string::npos)
      << (*p)->stats.perspective_fallback;
  // auto simply leaves perspective out as a candidate.
  auto a = solver->solve(MappingMode::kAuto);
  ASSERT_TRUE(a.hasValue());
  EXPECT_NE((*a)->stats.mode_used, MappingMode::kPerspective);
  bool listed = false;
  for (const auto& [mode, rms] : (*a)->stats.leave_one_out_rms)
    if (mode == MappingMode::kPerspective) {
      listed = true;
      EXPECT_TRUE(std::isinf(rms));
    }
  EXPECT_TRUE(listed);
}

TEST(MappingModes, WithExactPerspectiveAndNoShapeChangeThePerspectiveModeIsExact) {
  // Model and object agree, the camera is close: a pinhole camera explains everything, the
  // residuals are zero, and perspective reproduces the truth where affine cannot.
  PhotoSceneOptions o;
  o.segments = 48;
  o.stacks = 24;
  o.object_radius_bottom = o.object_radius_top = o.model_radius;
  o.object_height = o.model_height;
  o.object_bend = 0;
  o.camera_distance = 3.5;
  o.focal_px = 800;
  const PhotoScene scene = makePhotoScene(o);
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(scene.constraints).isOk());
  const double affine = reprojectionError(scene, (*solver->solve(MappingMode::kAffine))->image).mean;
  auto p = solver->solve(MappingMode::kPerspective);
  ASSERT_TRUE(p.hasValue());
  EXPECT_EQ((*p)->stats.mode_used, MappingMode::kPerspective) << (*p)->stats.perspective_fallback;
  EXPECT_LT(reprojectionError(scene, (*p)->image).mean, 1e-6);
  EXPECT_GT(affine, 1.0);
  // The local cameras are the camera's Jacobians: T(v) = M v + c at every vertex.
  for (Eigen::Index v = 0; v < scene.model.numVertices(); v += 97) {
    const LocalCamera& cam = (*p)->cameras[static_cast<size_t>(v)];
    EXPECT_LT((cam.apply(scene.model.positions.row(v).transpose()) - (*p)->image.row(v).transpose()).norm(), 1e-6);
  }
  // Leave-one-out errors are ~0 for every constraint: the camera predicts each from the others.
  for (double r : (*p)->stats.constraint_residuals) EXPECT_LT(r, 1e-6);
}

TEST(MappingModes, ADraggedConstraintUpdatesPerspectiveLikeAFreshSolve) {
  PhotoSceneOptions o;
  o.segments = 48;
  o.stacks = 24;
  const PhotoScene scene = makePhotoScene(o);
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(scene.constraints).isOk());
  ASSERT_TRUE(solver->solve(MappingMode::kPerspective).hasValue());
  for (int step = 1; step <= 3; ++step) {  // a drag: the cached residual mapping is updated
    ASSERT_TRUE(solver->moveImagePoint(2, scene.constraints[2].image + Eigen::Vector2d(4.0 * step, -3.0 * step)).isOk());
    const ImagePoints dragged = (*solver->solve(MappingMode::kPerspective))->image;
    auto fresh = MappingSolver::create(scene.model);
    ASSERT_TRUE(fresh->setConstraints(solver->constraints()).isOk());
    const ImagePoints direct = (*fresh->solve(MappingMode::kPerspective))->image;
    EXPECT_LT((dragged - direct).cwiseAbs().maxCoeff(), 1e-6) << "step " << step;
  }
}

TEST(MappingModes, AMisClickedConstraintStandsOutInTheResiduals) {
  // Where a mode predicts the constraints from each other well (here: a wider, shorter object in
  // strong perspective), one pair clicked 72 px off has by far the largest residual.
  PhotoSceneOptions o = scenes()[1].options;
  o.segments = 48;
  o.stacks = 24;
  const PhotoScene scene = makePhotoScene(o);
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  std::vector<Constraint> c = scene.constraints;
  c[5].image += Eigen::Vector2d(60, -40);  // clicked 72 px off
  ASSERT_TRUE(solver->setConstraints(c).isOk());
  for (MappingMode mode : {MappingMode::kPerspective, MappingMode::kAuto, MappingMode::kGlobalPerspective}) {
    auto m = solver->solve(mode);
    ASSERT_TRUE(m.hasValue());
    const std::vector<double>& r = (*m)->stats.constraint_residuals;
    ASSERT_EQ(r.size(), c.size());
    if (std::getenv("FLEXI_DEBUG_LOO")) {
      std::printf("%s:", toString(mode));
      for (double x : r) std::printf(" %.1f", x);
      std::printf("\n");
    }
    std::vector<double> others;
    for (size_t i = 0; i < r.size(); ++i)
      if (i != 5) others.push_back(r[i]);
    std::sort(others.begin(), others.end());
    const double median = others[others.size() / 2];
    EXPECT_GT(r[5], 3.0 * median) << toString(mode) << ": the mis-click does not stand out";
    EXPECT_EQ(std::max_element(r.begin(), r.end()) - r.begin(), 5) << toString(mode);
  }
}

TEST(LeaveOneOut, AffineFoldsAreTheWeightedFitOfTheOthers) {
  // Points on an exact affine map: every fold predicts exactly; one perturbed point is off by
  // its perturbation in its own fold.
  ConstraintPoints p(6, 3);
  p << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 1, 0, 1, 0, 1;
  Eigen::Matrix<double, 2, 3> M;
  M << 2, 0.5, -1, 0.25, 3, 1;
  const Eigen::Vector2d c(10, 20);
  ImagePoints q(6, 2);
  for (int i = 0; i < 6; ++i) q.row(i) = (M * p.row(i).transpose() + c).transpose();
  Eigen::MatrixXd w = Eigen::MatrixXd::Ones(6, 6);
  w.diagonal().setZero();
  LeaveOneOutErrors e = leaveOneOutAffine(p, q, w);
  ASSERT_TRUE(e.valid);
  EXPECT_LT(e.errors.maxCoeff(), 1e-9);
  q(3, 0) += 5;
  e = leaveOneOutAffine(p, q, w);
  EXPECT_GT(e.errors[3], 4.0);
  // A fold where nothing else has weight has no prediction.
  w.row(2).setZero();
  e = leaveOneOutAffine(p, q, w);
  EXPECT_TRUE(std::isnan(e.errors[2]));
  EXPECT_EQ(e.folds, 5);
  // Perspective needs 7 constraints to cross-validate.
  EXPECT_FALSE(leaveOneOutPerspective(p, q, w).valid);
}

}  // namespace
}  // namespace flexi
