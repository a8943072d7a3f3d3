#include "core/mapping/mapping_solver.h"

#include <gtest/gtest.h>

#include "core/mesh/primitives.h"
#include "core/synthetic/photo_scene.h"
#include "tests/core/mapping/mls_test_util.h"

namespace flexi {
namespace {

using testing::rotation;

// A blobby closed model: an icosphere stretched and dented, so no mode is trivially exact
// except through the camera that generated the constraints.
Mesh blob() {
  Mesh m = makeIcosphere(1.0, 4);
  for (Eigen::Index v = 0; v < m.positions.rows(); ++v) {
    Eigen::RowVector3d p = m.positions.row(v);
    p *= 1.0 + 0.15 * std::sin(3 * p.x()) * std::cos(2 * p.y());
    p.x() *= 1.6;
    m.positions.row(v) = p;
  }
  return m;
}

std::vector<Constraint> constraintsFrom(const Mesh& m, const std::vector<int32_t>& ids,
                                        const std::function<Eigen::Vector2d(const Eigen::Vector3d&)>& camera) {
  std::vector<Constraint> cs;
  for (int32_t v : ids) cs.push_back({SurfacePoint::atVertex(v), camera(m.positions.row(v).transpose())});
  return cs;
}

TEST(MappingSolver, EveryModeReproducesAnExactScaledOrthographicCamera) {
  const Mesh m = blob();
  const Eigen::Matrix<double, 2, 3> M = 240.0 * rotation(0.7, {1, -0.5, 0.25}).topRows<2>();
  const Eigen::Vector2d c(600, 420);
  auto camera = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d { return M * p + c; };
  const auto cs = constraintsFrom(m, testing::spreadVertices(m.positions, 10), camera);
  auto solver = MappingSolver::create(m);
  ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
  ASSERT_TRUE(solver->setConstraints(cs).isOk());
  for (MappingMode mode :
       {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine, MappingMode::kGlobalPerspective}) {
    auto mapping = solver->solve(mode);
    ASSERT_TRUE(mapping.hasValue()) << toString(mode) << ": " << mapping.status().toString();
    double worst = 0;
    for (Eigen::Index v = 0; v < m.positions.rows(); ++v)
      worst = std::max(worst, ((*mapping)->image.row(v).transpose() - camera(m.positions.row(v).transpose())).norm());
    EXPECT_LT(worst, 1e-6) << toString(mode);
    EXPECT_LT((*mapping)->stats.constraint_error_max, 1e-6) << toString(mode);
  }
}

TEST(MappingSolver, AffineAndGlobalAffineReproduceAnExactAffineCamera) {
  const Mesh m = blob();
  Eigen::Matrix<double, 2, 3> M;
  M << 150, -40, 90, 25, 210, -60;
  auto camera = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d { return M * p + Eigen::Vector2d(300, 200); };
  auto solver = MappingSolver::create(m);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(constraintsFrom(m, testing::spreadVertices(m.positions, 7), camera)).isOk());
  for (MappingMode mode : {MappingMode::kAffine, MappingMode::kGlobalAffine, MappingMode::kGlobalPerspective}) {
    auto mapping = solver->solve(mode);
    ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
    for (Eigen::Index v = 0; v < m.positions.rows(); ++v)
      ASSERT_LT(((*mapping)->image.row(v).transpose() - camera(m.positions.row(v).transpose())).norm(), 1e-6)
          << toString(mode) << " vertex " << v;
  }
}

TEST(MappingSolver, InterpolatesInsideFacesAndHonoursFaceConstraints) {
  const Mesh m = blob();
  const Eigen::Matrix<double, 2, 3> M = 100.0 * rotation(0.3, {0, 1, 0}).topRows<2>();
  auto camera = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d { return M * p + Eigen::Vector2d(50, 60); };
  std::vector<Constraint> cs = constraintsFrom(m, testing::spreadVertices(m.positions, 6), camera);
  const Eigen::Vector3d b(0.2, 0.3, 0.5);
  for (int32_t f : {11, 400, 2000}) {
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) p += b[k] * m.positions.row(m.faces(f, k)).transpose();
    cs.push_back({SurfacePoint::inFace(f, b), camera(p)});
  }
  auto mapping = computeMapping(m, cs, MappingMode::kSimilarity);
  ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
  // A linear camera is linear on each face, so interpolation is exact too.
  const Eigen::Vector2d t = mapping->mapPoint(m.faces, SurfacePoint::inFace(400, b));
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) p += b[k] * m.positions.row(m.faces(400, k)).transpose();
  EXPECT_LT((t - camera(p)).norm(), 1e-6);
}

TEST(MappingSolver, ConstraintsAreMetWithinTheAlphaTolerance) {
  // With inexact data T(p_i) = q_i holds only approximately: at p_i constraint i weighs 1/alpha
  // against Σ_j 1/(alpha + D_ij²) for the others, so the residual is O(alpha · Σ_j w_ij).
  // Measured on the photographed-cylinder scene (12 constraints, 1280x960 photo): affine 1.03 px,
  // similarity 2.75 px at alpha = 1e-3; both shrink linearly with alpha (0.011 / 0.031 px at 1e-5).
  const PhotoScene scene = makePhotoScene();
  double at_paper_alpha[2] = {0, 0};
  for (double alpha : {1e-3, 1e-5}) {
    MappingOptions options;
    options.weights.alpha = alpha;
    auto solver = MappingSolver::create(scene.model, options);
    ASSERT_TRUE(solver.hasValue());
    ASSERT_TRUE(solver->setConstraints(scene.constraints).isOk());
    int k = 0;
    for (MappingMode mode : {MappingMode::kAffine, MappingMode::kSimilarity}) {
      auto mapping = solver->solve(mode);
      ASSERT_TRUE(mapping.hasValue());
      const double err = (*mapping)->stats.constraint_error_max;
      if (alpha == 1e-3) {
        EXPECT_LT(err, mode == MappingMode::kAffine ? 1.5 : 3.5) << toString(mode);
        at_paper_alpha[k] = err;
      } else {
        EXPECT_LT(err, 0.015 * at_paper_alpha[k]) << toString(mode) << ": residual must scale with alpha";
      }
      ++k;
    }
  }
}

TEST(MappingSolver, CachedDragUpdateEqualsFullRecompute) {
  const PhotoScene scene = makePhotoScene();
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(scene.constraints).isOk());
  ASSERT_TRUE(solver->solve(MappingMode::kAffine).hasValue());
  // Several drag steps of two constraints, each followed by the cheap update.
  for (int step = 0; step < 5; ++step) {
    ASSERT_TRUE(
        solver->moveImagePoint(3, scene.constraints[3].image + Eigen::Vector2d(7.5 * step, -3.0 * step)).isOk());
    ASSERT_TRUE(solver->moveImagePoint(8, scene.constraints[8].image + Eigen::Vector2d(-2.0 * step, 11.0)).isOk());
    ASSERT_TRUE(solver->solve(MappingMode::kAffine).hasValue());
  }
  const Mapping incremental = **solver->solve(MappingMode::kAffine);
  std::vector<Constraint> moved = solver->constraints();
  auto full = computeMapping(scene.model, moved, MappingMode::kAffine);
  ASSERT_TRUE(full.hasValue());
  EXPECT_LT((incremental.image - full->image).cwiseAbs().maxCoeff(), 1e-9);
  for (size_t v = 0; v < full->cameras.size(); ++v) {
    ASSERT_LT((incremental.cameras[v].M - full->cameras[v].M).cwiseAbs().maxCoeff(), 1e-9);
    ASSERT_LT((incremental.cameras[v].c - full->cameras[v].c).cwiseAbs().maxCoeff(), 1e-9);
  }
}

// prepareImageMoves builds ahead what the first image-side move builds lazily: afterwards moves
// find it built, and the mappings are the same bit for bit (same coefficients from the same
// weights), in affine and in perspective (whose residual solve has its own coefficients). A
// mesh-side move changes the weights and takes the preparation back.
TEST(MappingSolver, PreparedImageMovesGiveTheMappingsOfLazyOnes) {
  const PhotoScene scene = makePhotoScene();
  for (const MappingMode mode : {MappingMode::kAffine, MappingMode::kPerspective}) {
    SCOPED_TRACE(toString(mode));
    auto lazy = MappingSolver::create(scene.model);
    ASSERT_TRUE(lazy.hasValue());
    MappingSolver prepared = lazy->fork();
    ASSERT_TRUE(lazy->setConstraints(scene.constraints).isOk());
    ASSERT_TRUE(prepared.setConstraints(scene.constraints).isOk());
    EXPECT_FALSE(prepared.imageMovesPrepared()) << "nothing solved yet";
    ASSERT_TRUE(lazy->solve(mode).hasValue());
    ASSERT_TRUE(prepared.solve(mode).hasValue());
    EXPECT_FALSE(prepared.imageMovesPrepared()) << "a solve alone builds no move coefficients";
    prepared.prepareImageMoves();
    EXPECT_TRUE(prepared.imageMovesPrepared());
    EXPECT_FALSE(lazy->imageMovesPrepared());
    for (int step = 1; step <= 3; ++step) {
      const Eigen::Vector2d q = scene.constraints[3].image + Eigen::Vector2d(4.0 * step, -2.5 * step);
      ASSERT_TRUE(lazy->moveImagePoint(3, q).isOk());
      ASSERT_TRUE(prepared.moveImagePoint(3, q).isOk());
      const Mapping a = **lazy->solve(mode);
      const Mapping b = **prepared.solve(mode);
      EXPECT_EQ(a.stats.mode_used, b.stats.mode_used);
      ASSERT_TRUE(a.image == b.image) << "step " << step << ": max difference "
                                      << (a.image - b.image).cwiseAbs().maxCoeff();
      for (size_t v = 0; v < a.cameras.size(); ++v) {
        ASSERT_TRUE(a.cameras[v].M == b.cameras[v].M && a.cameras[v].c == b.cameras[v].c) << "vertex " << v;
      }
    }
    EXPECT_TRUE(lazy->imageMovesPrepared()) << "the first move built them";
    ASSERT_TRUE(prepared.moveMeshPoint(3, SurfacePoint::inFace(100, Eigen::Vector3d(0.25, 0.25, 0.5))).isOk());
    ASSERT_TRUE(prepared.solve(mode).hasValue());
    EXPECT_FALSE(prepared.imageMovesPrepared()) << "new weights, new coefficients to build";
  }
}

TEST(MappingSolver, AForkSharesTheFactorizationAndKeepsItsOwnConstraints) {
  const PhotoScene scene = makePhotoScene();
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  MappingSolver other = solver->fork();
  EXPECT_EQ(&other.geodesics(), &solver->geodesics());  // one factorization
  EXPECT_EQ(other.numConstraints(), 0);
  std::vector<Constraint> half(scene.constraints.begin(), scene.constraints.begin() + 6);
  ASSERT_TRUE(solver->setConstraints(scene.constraints).isOk());
  ASSERT_TRUE(other.setConstraints(half).isOk());
  const Mapping a = **solver->solve(MappingMode::kAffine);
  const Mapping b = **other.solve(MappingMode::kAffine);
  auto fresh_a = computeMapping(scene.model, scene.constraints, MappingMode::kAffine);
  auto fresh_b = computeMapping(scene.model, half, MappingMode::kAffine);
  ASSERT_TRUE(fresh_a.hasValue() && fresh_b.hasValue());
  EXPECT_LT((a.image - fresh_a->image).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_LT((b.image - fresh_b->image).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_GT((a.image - b.image).cwiseAbs().maxCoeff(), 1.0);  // they really differ
}

TEST(MappingSolver, MeshSideEditsMatchAFreshSolver) {
  const PhotoScene scene = makePhotoScene();
  auto solver = MappingSolver::create(scene.model);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(scene.constraints).isOk());
  ASSERT_TRUE(solver->solve(MappingMode::kAffine).hasValue());
  const int32_t nv = scene.model.numVertices();
  ASSERT_TRUE(solver->moveMeshPoint(2, SurfacePoint::inFace(100, Eigen::Vector3d(0.25, 0.25, 0.5))).isOk());
  ASSERT_TRUE(solver->addConstraint({SurfacePoint::atVertex(nv / 2), Eigen::Vector2d(640, 480)}).isOk());
  ASSERT_TRUE(solver->removeConstraint(0).isOk());
  for (MappingMode mode : {MappingMode::kAffine, MappingMode::kSimilarity}) {
    const Mapping edited = **solver->solve(mode);
    auto fresh = computeMapping(scene.model, solver->constraints(), mode);
    ASSERT_TRUE(fresh.hasValue());
    EXPECT_LT((edited.image - fresh->image).cwiseAbs().maxCoeff(), 1e-9) << toString(mode);
  }
}

TEST(MappingSolver, RejectsTooFewCollinearAndOutOfRangeConstraints) {
  const Mesh m = makeGrid(2, 1, 10, 5);
  auto solver = MappingSolver::create(m);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(
      solver->setConstraints({{SurfacePoint::atVertex(0), {0, 0}}, {SurfacePoint::atVertex(5), {10, 0}}}).isOk());
  auto few = solver->solve(MappingMode::kAffine);
  ASSERT_FALSE(few.hasValue());
  EXPECT_NE(few.status().message().find("affine mapping needs at least 3 constraints, got 2"), std::string::npos);
  // Three points on the line y = 0.
  ASSERT_TRUE(solver
                  ->setConstraints({{SurfacePoint::atVertex(0), {0, 0}},
                                    {SurfacePoint::atVertex(5), {10, 0}},
                                    {SurfacePoint::atVertex(10), {20, 1}}})
                  .isOk());
  auto line = solver->solve(MappingMode::kSimilarity);
  ASSERT_FALSE(line.hasValue());
  EXPECT_NE(line.status().message().find("collinear"), std::string::npos);
  const Status bad = solver->setConstraints({{SurfacePoint::atVertex(9999), {0, 0}}});
  EXPECT_NE(bad.message().find("constraints[0].mesh.vertex: vertex 9999 does not exist"), std::string::npos)
      << bad.message();
  const Status nan = solver->setConstraints({{SurfacePoint::atVertex(1), {std::nan(""), 0}}});
  EXPECT_NE(nan.message().find("constraints[0].image: expected finite numbers"), std::string::npos);
  const Status face = solver->moveMeshPoint(7, SurfacePoint::atVertex(1));
  EXPECT_FALSE(face.isOk());
}

TEST(MappingSolver, CoplanarConstraintsOnAFlatModelGiveFiniteMappings) {
  // Every constraint on the plane z = 0 (the whole model is flat): M's z column is free; the
  // documented regularization sets it to zero and the in-plane fit stays exact.
  const Mesh m = makeGrid(2, 1, 20, 10);
  Eigen::Matrix<double, 2, 3> M;
  M << 90, 15, 0, -20, 130, 0;
  auto camera = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d { return M * p + Eigen::Vector2d(10, 20); };
  auto solver = MappingSolver::create(m);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_TRUE(solver->setConstraints(constraintsFrom(m, {0, 20, 230, 210, 115, 60}, camera)).isOk());
  for (MappingMode mode : {MappingMode::kAffine, MappingMode::kSimilarity, MappingMode::kGlobalAffine}) {
    auto mapping = solver->solve(mode);
    ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
    ASSERT_TRUE((*mapping)->image.allFinite());
    if (mode == MappingMode::kSimilarity) continue;  // M is not a similarity: only the affine family is exact
    for (Eigen::Index v = 0; v < m.positions.rows(); ++v)
      ASSERT_LT(((*mapping)->image.row(v).transpose() - camera(m.positions.row(v).transpose())).norm(), 1e-6);
  }
  EXPECT_FALSE(solver->solve(MappingMode::kGlobalPerspective).hasValue());
}

TEST(MappingSolver, DisconnectedComponentsAndUnreferencedVerticesStayFinite) {
  Mesh a = blob();
  const int32_t na = a.numVertices(), fa = a.numFaces();
  Mesh two;
  two.positions.resize(2 * na + 1, 3);
  two.positions.topRows(na) = a.positions;
  two.positions.middleRows(na, na) = a.positions.array() + 10.0;
  two.positions.row(2 * na) << -50, 0, 0;
  two.faces.resize(2 * fa, 3);
  two.faces.topRows(fa) = a.faces;
  two.faces.bottomRows(fa) = a.faces.array() + na;
  auto camera = [&](const Eigen::Vector3d& p) -> Eigen::Vector2d {
    return 80.0 * p.head<2>() + Eigen::Vector2d(400, 300);
  };
  // All constraints on the first component.
  auto mapping = computeMapping(two, constraintsFrom(two, testing::spreadVertices(a.positions, 8), camera),
                                MappingMode::kSimilarity);
  ASSERT_TRUE(mapping.hasValue()) << mapping.status().toString();
  EXPECT_TRUE(mapping->image.allFinite());
  EXPECT_EQ(mapping->stats.unreachable_vertices, na + 1);
  EXPECT_FALSE(std::isfinite(mapping->distance_sum[na]));
  EXPECT_TRUE(std::isfinite(mapping->distance_sum[0]));
}

}  // namespace
}  // namespace flexi

namespace flexi {
namespace {

TEST(MappingSolver, DefaultSimilarityToleranceIsFarBelowAPixel) {
  // The iteration stops at a relative change of 1e-5 (about 5.6 iterations per vertex, as the
  // paper's 5-6). With the same iteration cap, T is within 0.004 px of a 1e-13 solve. A handful of
  // vertices whose weighted constraints leave a rotation nearly undetermined (a flat valley of
  // Eq. 6) only settle after hundreds of iterations, at another point of that valley: measured,
  // 6 of 4755 vertices move by more than 0.01 px, and the mean reprojection error is unchanged.
  const PhotoScene scene = makePhotoScene();
  auto loose = computeMapping(scene.model, scene.constraints, MappingMode::kSimilarity);
  ASSERT_TRUE(loose.hasValue());
  EXPECT_LT(loose->stats.iterations_mean, 8.0);
  MappingOptions tight_options;
  tight_options.similarity.tolerance = 1e-13;
  auto tight = computeMapping(scene.model, scene.constraints, MappingMode::kSimilarity, tight_options);
  ASSERT_TRUE(tight.hasValue());
  EXPECT_LT((loose->image - tight->image).cwiseAbs().maxCoeff(), 0.01);
  EXPECT_GT(tight->stats.iterations_mean, loose->stats.iterations_mean);

  tight_options.similarity.max_iterations = 2000;
  auto converged = computeMapping(scene.model, scene.constraints, MappingMode::kSimilarity, tight_options);
  ASSERT_TRUE(converged.hasValue());
  EXPECT_EQ(converged->stats.not_converged, 0);
  int moved = 0;
  for (Eigen::Index v = 0; v < loose->image.rows(); ++v)
    moved += (loose->image.row(v) - converged->image.row(v)).norm() > 0.01;
  EXPECT_LE(moved, scene.model.numVertices() / 200);
  EXPECT_NEAR(reprojectionError(scene, loose->image).mean, reprojectionError(scene, converged->image).mean, 0.01);
}

}  // namespace
}  // namespace flexi
