#include "core/geodesic/heat_distance.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <numbers>
#include <queue>
#include <thread>

#include "core/io/mesh_reader.h"
#include "core/mesh/primitives.h"
#include "core/mesh/topology.h"
#include "core/mesh/weld.h"
#include "tests/core/geodesic/bad_triangulations.h"

namespace flexi {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Accuracy on a smooth surface is judged against the analytic geodesic distance, excluding the
// vertices within 3h of the source, where the heat method's O(h) rounding of the distance cone
// dominates the relative error (a 0.1h error at distance h is 10%).
//
// Measured with the defaults (intrinsic Delaunay operator, t = h² with the area-weighted h, which
// on these uniform meshes is the mean edge length within 1%, bounds enforced; mean relative error,
// far field):
//   icosphere(1, 6), 81,920 faces, h = 0.0189: vertex sources 0.20% / 0.43% / 0.46%,
//     max 1.9%; face sources 0.39–0.40%.
//   cylinder R = 1, height 2, 128 × 64, uncapped, welded: 1.10% / 0.95% / 1.29%, max 8.8% (a
//     source two stacks from the open boundary, where the Neumann condition bends the level sets;
//     12.7% before the bounds, which straighten the axial lines next to the boundary).
// Time-step / refinement study (the input operator and t = h² with the mean edge length, raw
// values; worst of the three sources above, mean relative error):
//   time_scale            0.5     1      2      4      8
//   sphere  20K faces    0.80%  0.39%  0.18%  0.10%  0.12%
//   sphere  82K faces    0.90%  0.46%  0.22%  0.10%  0.05%
//   sphere 328K faces    0.96%  0.51%  0.25%  0.12%  0.05%
//   cylinder 128 × 64    2.89%  1.41%  1.22%  1.33%  2.07%
//   cylinder 256 × 128   3.15%  1.46%  0.84%  0.76%  0.99%
//   cylinder 512 × 256   3.29%  1.64%  0.71%  0.48%  0.45%
// At a fixed t/h² the error does not fall under refinement (it creeps up): the backward-Euler
// kernel at t ~ h² is in the discrete regime, whose level sets inherit the lattice's anisotropy
// (the regular cylinder grid shows it most; signed error −1.1% to −1.5% in its interior). Larger
// t is more accurate on these smooth meshes but smooths the cut locus, boundaries and sharp
// features more; t = h² (the paper's choice and the option's default) meets 2% on both meshes.
// The anchored shift (heat_distance.h) took the sphere from 0.49–0.68% to 0.20–0.46% at t = h².
struct ErrorStats {
  double mean = 0.0;
  double max = 0.0;
  int count = 0;
};

template <typename Exact>
ErrorStats relativeError(const Eigen::VectorXd& d, double scale, double exclude, Exact exact) {
  ErrorStats s;
  for (Eigen::Index v = 0; v < d.size(); ++v) {
    const double e = exact(v);
    if (e < exclude) continue;
    const double r = std::abs(d[v] * scale - e) / e;
    s.mean += r;
    s.max = std::max(s.max, r);
    ++s.count;
  }
  s.mean /= s.count;
  return s;
}

double greatCircle(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double R) {
  return R * std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0));
}

struct SphereFixture {
  static constexpr double kRadius = 1.0;
  Mesh mesh = makeIcosphere(kRadius, 6);
  HeatDistanceSolver solver = *HeatDistanceSolver::create(mesh.positions, mesh.faces);
  static const SphereFixture& get() {
    static const SphereFixture f;
    return f;
  }
};

TEST(HeatDistance, SphereVertexSourcesWithinSevenTenthsOfAPercent) {
  const auto& fx = SphereFixture::get();
  const HeatDistanceSolver& s = fx.solver;
  ASSERT_EQ(fx.mesh.numFaces(), 81920);
  const double h = s.meanEdgeLength();
  EXPECT_DOUBLE_EQ(s.timeStep(), s.timeStepLength() * s.timeStepLength());
  // On a uniform mesh the area-weighted edge length is the mean edge length (within 1%).
  EXPECT_NEAR(s.timeStepLength(), h, 0.01 * h);
  const std::vector<int> src = {0, 17, 1234};
  std::vector<SurfacePoint> points;
  for (int v : src) points.push_back(SurfacePoint::atVertex(v));
  const Eigen::MatrixXd D = s.distances(points);
  ASSERT_EQ(D.rows(), fx.mesh.numVertices());
  ASSERT_EQ(D.cols(), 3);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d p = fx.mesh.positions.row(src[i]).transpose();
    EXPECT_EQ(D(src[i], i), 0.0);
    const ErrorStats e = relativeError(D.col(i), s.diagonal(), 3 * h, [&](Eigen::Index v) {
      return greatCircle(p, fx.mesh.positions.row(v).transpose(), SphereFixture::kRadius);
    });
    std::printf("sphere vertex source %d: mean relative error %.3f%%, max %.3f%% over %d vertices (t = %.3g)\n", src[i],
                100 * e.mean, 100 * e.max, e.count, s.timeStep());
    // Measured ≤ 0.46%; halving the time step (the study above: 0.90%) or losing the anchored
    // shift (0.49–0.68%) fails this: 0.7% is what the analysis justifies, not the 2% of the name.
    EXPECT_LT(e.mean, 0.007);
    // Measured max 1.9%: a localized failure (a wrong sign in one face, a bad shift) shows here.
    EXPECT_LT(e.max, 0.05);
    EXPECT_GT(e.count, fx.mesh.numVertices() * 9 / 10);
  }
}

TEST(HeatDistance, SphereFaceSourceIsMeasuredFromThePoint) {
  const auto& fx = SphereFixture::get();
  const HeatDistanceSolver& s = fx.solver;
  const double h = s.meanEdgeLength();
  for (const Eigen::Vector3d& b : {Eigen::Vector3d(0.2, 0.3, 0.5), Eigen::Vector3d(0.9, 0.05, 0.05)}) {
    const int f = 999;
    const Eigen::VectorXd d = s.distance(SurfacePoint::inFace(f, b));
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int k = 0; k < 3; ++k) p += b[k] * fx.mesh.positions.row(fx.mesh.faces(f, k)).transpose();
    const ErrorStats e = relativeError(d, s.diagonal(), 3 * h, [&](Eigen::Index v) {
      return greatCircle(p, fx.mesh.positions.row(v).transpose(), SphereFixture::kRadius);
    });
    std::printf("sphere face source (%.2f %.2f %.2f): mean relative error %.3f%%, max %.3f%%\n", b[0], b[1], b[2],
                100 * e.mean, 100 * e.max);
    EXPECT_LT(e.mean, 0.007);  // measured 0.39–0.40%; as for vertex sources
    // The corners are at their exact in-face distance from p, so the interpolation at p is the
    // linear interpolant of the exact distance there: positive, below one edge length.
    double interp = 0.0;
    for (int k = 0; k < 3; ++k) {
      const int v = fx.mesh.faces(f, k);
      const double exact = (fx.mesh.positions.row(v).transpose() - p).norm();
      EXPECT_NEAR(d[v] * s.diagonal(), exact, 1e-12);
      interp += b[k] * d[v] * s.diagonal();
    }
    EXPECT_GT(interp, 0.0);
    EXPECT_LT(interp, h);
    // Near the source (within 3h, excluded above) the absolute error is a fraction of an edge;
    // measured ≤ 0.08h on average.
    double near = 0.0;
    int count = 0;
    for (int v = 0; v < fx.mesh.numVertices(); ++v) {
      const double ex = greatCircle(p, fx.mesh.positions.row(v).transpose(), 1.0);
      if (ex >= 3 * h) continue;
      near += std::abs(d[v] * s.diagonal() - ex);
      ++count;
    }
    EXPECT_LT(near / count, 0.25 * h);
  }
}

TEST(HeatDistance, FaceSourceNearACornerApproachesTheVertexSource) {
  const auto& fx = SphereFixture::get();
  const HeatDistanceSolver& s = fx.solver;
  const int f = 5000, v0 = fx.mesh.faces(f, 0);
  const Eigen::VectorXd dv = s.distance(SurfacePoint::atVertex(v0));
  const Eigen::VectorXd df = s.distance(SurfacePoint::inFace(f, Eigen::Vector3d(1 - 2e-6, 1e-6, 1e-6)));
  // Measured 0.03h: the vertex source's one-ring takes exact edge lengths, the face source's
  // only at its own corners. Without the distance-weighted anchors the jump was 0.13h.
  EXPECT_LT((dv - df).cwiseAbs().maxCoeff() * s.diagonal(), 0.06 * s.meanEdgeLength());
}

TEST(HeatDistance, UncappedCylinderWithinTwoPercent) {
  const double R = 1.0, H = 2.0;
  const Mesh raw = makeCylinder(R, H, 128, 64, /*capped=*/false);
  const WeldedMesh w = weldByPosition(raw);
  ASSERT_EQ(w.numVertices(), 128 * 65) << "the seam must be welded or the cylinder is a cut sheet";
  auto solver = HeatDistanceSolver::create(w.positions, w.faces);
  ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
  const double h = solver->meanEdgeLength();
  // A boundary vertex, a vertex at mid height, one two stacks above the open end.
  const std::vector<int> src = {0, 32 * 128 + 5, 3 * 128 + 77};
  std::vector<SurfacePoint> points;
  for (int v : src) points.push_back(SurfacePoint::atVertex(v));
  const Eigen::MatrixXd D = solver->distances(points);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d p = w.positions.row(src[i]).transpose();
    EXPECT_EQ(D(src[i], i), 0.0);
    // Unrolled: the cylinder is intrinsically flat, and with no caps no shortest path leaves it.
    const ErrorStats e = relativeError(D.col(i), solver->diagonal(), 3 * h, [&](Eigen::Index v) {
      const Eigen::Vector3d q = w.positions.row(v).transpose();
      double dth = std::abs(std::atan2(q.y(), q.x()) - std::atan2(p.y(), p.x()));
      if (dth > std::numbers::pi) dth = 2 * std::numbers::pi - dth;
      return std::hypot(R * dth, q.z() - p.z());
    });
    std::printf("cylinder vertex source %d: mean relative error %.3f%%, max %.3f%% (t = %.3g)\n", src[i], 100 * e.mean,
                100 * e.max, solver->timeStep());
    EXPECT_LT(e.mean, 0.02);
  }
}

// 320 × 160 is 51,200 vertices: above the thresholds for the supernodal factorization and the
// METIS ordering, which the smaller meshes of this file do not reach.
TEST(HeatDistance, LargeMeshTakesTheSupernodalMetisPath) {
  const WeldedMesh w = weldByPosition(makeCylinder(1.0, 2.0, 320, 160, /*capped=*/false));
  ASSERT_GT(w.numVertices(), 50000);
  auto solver = HeatDistanceSolver::create(w.positions, w.faces);
  ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
  const double h = solver->meanEdgeLength();
  const std::vector<SurfacePoint> src = {SurfacePoint::atVertex(80 * 320 + 9),
                                         SurfacePoint::inFace(12345, Eigen::Vector3d(0.3, 0.3, 0.4))};
  const Eigen::MatrixXd D = solver->distances(src);
  EXPECT_EQ(D(80 * 320 + 9, 0), 0.0);
  EXPECT_LT((D.col(1) - solver->distance(src[1])).cwiseAbs().maxCoeff(), 1e-12);
  const Eigen::Vector3d p = w.positions.row(80 * 320 + 9).transpose();
  const ErrorStats e = relativeError(D.col(0), solver->diagonal(), 3 * h, [&](Eigen::Index v) {
    const Eigen::Vector3d q = w.positions.row(v).transpose();
    double dth = std::abs(std::atan2(q.y(), q.x()) - std::atan2(p.y(), p.x()));
    if (dth > std::numbers::pi) dth = 2 * std::numbers::pi - dth;
    return std::hypot(dth, q.z() - p.z());
  });
  std::printf("cylinder 320 x 160 vertex source: mean relative error %.3f%%\n", 100 * e.mean);
  EXPECT_LT(e.mean, 0.02);  // measured 1.5%
}

// A thin tube 1,375 edge lengths long: at t = h² the heat decays by ~e^{-1} per edge, so its
// far end is ~1e-580 of the source value. The 1e250 scaling of the initial heat (kHeatPeak)
// carries it ~1,300 edges; the rest, where even the scaled heat underflows, is reached by the
// Dijkstra relaxation. Measured: max 2.6% far-field error, 0.05% at the far end. Without the
// scaling 17K of the 38K vertices were off by more than 5% (47% at the far end): their heat
// was 0 and the Poisson solve left them flat.
TEST(HeatDistance, HeatThatUnderflowsFarFromTheSourceIsRelaxed) {
  const double R = 0.25, H = 100.0;
  const WeldedMesh w = weldByPosition(makeCylinder(R, H, 24, 1600, /*capped=*/false));
  HeatDistanceOptions raw;
  raw.normalize = false;
  auto solver = HeatDistanceSolver::create(w.positions, w.faces, raw);
  ASSERT_TRUE(solver.hasValue());
  ASSERT_GT(H / solver->meanEdgeLength(), 1300.0);
  const Eigen::VectorXd d = solver->distance(SurfacePoint::atVertex(0));
  ASSERT_TRUE(d.allFinite());
  const Eigen::Vector3d p = w.positions.row(0).transpose();
  double worst = 0.0, far_end = 0.0;
  for (int v = 0; v < w.numVertices(); ++v) {
    const Eigen::Vector3d q = w.positions.row(v).transpose();
    double dth = std::abs(std::atan2(q.y(), q.x()) - std::atan2(p.y(), p.x()));
    if (dth > std::numbers::pi) dth = 2 * std::numbers::pi - dth;
    const double exact = std::hypot(R * dth, q.z() - p.z());
    if (exact < 1.0) continue;
    const double e = std::abs(d[v] - exact) / exact;
    worst = std::max(worst, e);
    if (q.z() > 99.0) far_end = std::max(far_end, e);
  }
  EXPECT_LT(worst, 0.05);
  // With the scaling but without the relaxation the far end was 4% off (flat Poisson values).
  EXPECT_LT(far_end, 0.01);
}

TEST(HeatDistance, NormalizedDistancesAreScaleInvariant) {
  const Mesh m = makeIcosphere(1.0, 3);
  Mesh big = m;
  big.positions *= 1000.0;
  auto a = HeatDistanceSolver::create(m.positions, m.faces);
  auto b = HeatDistanceSolver::create(big.positions, big.faces);
  ASSERT_TRUE(a.hasValue());
  ASSERT_TRUE(b.hasValue());
  EXPECT_NEAR(b->diagonal() / a->diagonal(), 1000.0, 1e-9);
  EXPECT_NEAR(b->timeStep() / a->timeStep(), 1e6, 1e-3);
  const std::vector<SurfacePoint> src = {SurfacePoint::atVertex(3),
                                         SurfacePoint::inFace(100, Eigen::Vector3d(0.1, 0.6, 0.3))};
  const Eigen::MatrixXd da = a->distances(src), db = b->distances(src);
  // Every step is scale-covariant; only rounding of the scaled coordinates differs (~1e-15).
  for (int c = 0; c < 2; ++c)
    for (int v = 0; v < m.numVertices(); ++v) EXPECT_NEAR(db(v, c), da(v, c), 1e-9 * std::max(da(v, c), 1e-3));
  // And without normalization the distances are in mesh units.
  HeatDistanceOptions raw;
  raw.normalize = false;
  auto c = HeatDistanceSolver::create(big.positions, big.faces, raw);
  ASSERT_TRUE(c.hasValue());
  const Eigen::VectorXd dc = c->distance(src[0]);
  for (int v = 0; v < m.numVertices(); ++v) EXPECT_NEAR(dc[v], db(v, 0) * b->diagonal(), 1e-9 * b->diagonal());
}

Mesh twoSpheres() {
  const Mesh a = makeIcosphere(1.0, 3);
  Mesh two;
  const int na = a.numVertices();
  two.positions.resize(2 * na, 3);
  two.positions.topRows(na) = a.positions;
  two.positions.bottomRows(na) = a.positions.rowwise() + Eigen::RowVector3d(4.0, 0.0, 0.0);
  two.faces.resize(2 * a.numFaces(), 3);
  two.faces.topRows(a.numFaces()) = a.faces;
  two.faces.bottomRows(a.numFaces()) = a.faces.array() + na;
  return two;
}

TEST(HeatDistance, OtherComponentsAreAtInfinity) {
  const Mesh two = twoSpheres();
  const int na = two.numVertices() / 2;
  auto s = HeatDistanceSolver::create(two.positions, two.faces);
  ASSERT_TRUE(s.hasValue());
  EXPECT_EQ(s->components().count, 2);
  const Eigen::MatrixXd D = s->distances({SurfacePoint::atVertex(5), SurfacePoint::atVertex(na + 7)});
  for (int v = 0; v < na; ++v) {
    EXPECT_TRUE(std::isfinite(D(v, 0)));
    EXPECT_EQ(D(v, 1), kInf);
    EXPECT_EQ(D(na + v, 0), kInf);
    EXPECT_TRUE(std::isfinite(D(na + v, 1)));
  }
  // The same sphere, the same relative source: the same distances.
  EXPECT_NEAR((D.col(0).head(na) - s->distance(SurfacePoint::atVertex(na + 5)).tail(na)).cwiseAbs().maxCoeff(), 0.0,
              1e-12);
}

// A sphere with a zero-area face (a T-junction vertex n on the chord ab), a face with a repeated
// index (spike vertex n+1) and an unreferenced vertex n+2.
Mesh sphereWithDegenerateFaces(Mesh* clean, int* a_out, int* b_out) {
  const Mesh s = makeIcosphere(1.0, 3);
  const int n = s.numVertices();
  Mesh m;
  m.positions.resize(n + 3, 3);
  m.positions.topRows(n) = s.positions;
  const int a = s.faces(0, 0), b = s.faces(0, 1);
  m.positions.row(n) = 0.25 * s.positions.row(a) + 0.75 * s.positions.row(b);
  m.positions.row(n + 1) = 1.5 * s.positions.row(a);
  m.positions.row(n + 2) << 9, 9, 9;
  m.faces.resize(s.numFaces() + 2, 3);
  m.faces.topRows(s.numFaces()) = s.faces;
  m.faces.row(s.numFaces()) << a, n, b;
  m.faces.row(s.numFaces() + 1) << a, n + 1, a;
  *clean = s;
  *a_out = a;
  *b_out = b;
  return m;
}

TEST(HeatDistance, InputOperatorIgnoresDegenerateFaces) {
  Mesh s;
  int a, b;
  const Mesh m = sphereWithDegenerateFaces(&s, &a, &b);
  const int n = s.numVertices();
  HeatDistanceOptions input;
  input.cotan.triangulation = CotanTriangulation::kInput;
  auto solver = HeatDistanceSolver::create(m.positions, m.faces, input);
  ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
  EXPECT_TRUE(solver->operators().isDegenerate(s.numFaces()));
  EXPECT_TRUE(solver->operators().isDegenerate(s.numFaces() + 1));
  const Eigen::VectorXd d = solver->distance(SurfacePoint::atVertex(40));
  for (int v = 0; v < n + 2; ++v) EXPECT_TRUE(std::isfinite(d[v])) << v;
  EXPECT_EQ(d[n + 2], kInf);
  // The dead vertices are reached through their edges (Dijkstra from the heat-method values).
  const double diag = solver->diagonal();
  auto len = [&](int i, int j) { return (m.positions.row(i) - m.positions.row(j)).norm() / diag; };
  EXPECT_NEAR(d[n], std::min(d[a] + len(a, n), d[b] + len(b, n)), 1e-12);
  EXPECT_NEAR(d[n + 1], d[a] + len(a, n + 1), 1e-12);
  // The rest equals the clean sphere's distances: degenerate faces do not touch the systems.
  auto clean = HeatDistanceSolver::create(s.positions, s.faces, input);
  ASSERT_TRUE(clean.hasValue());
  const Eigen::VectorXd dc = clean->distance(SurfacePoint::atVertex(40));
  // The diagonals differ (the spike sticks out of the sphere), so compare in mesh units.
  EXPECT_LT((d.head(n) * diag - dc * clean->diagonal()).cwiseAbs().maxCoeff(), 1e-9);

  // A source at a dead vertex, or at an unreferenced one.
  const Eigen::VectorXd from_dead = solver->distance(SurfacePoint::atVertex(n));
  EXPECT_EQ(from_dead[n], 0.0);
  EXPECT_NEAR(from_dead[b], len(b, n), 1e-12);
  for (int v = 0; v < n + 2; ++v) EXPECT_TRUE(std::isfinite(from_dead[v]));
  const Eigen::VectorXd from_lonely = solver->distance(SurfacePoint::atVertex(n + 2));
  EXPECT_EQ(from_lonely[n + 2], 0.0);
  for (int v = 0; v < n + 2; ++v) EXPECT_EQ(from_lonely[v], kInf);
}

TEST(HeatDistance, DegenerateFacesAndUnreferencedVerticesStayFinite) {
  // The intrinsic operators mollify the zero-area face (its T-junction vertex joins the heat
  // flow, and its edge ab gets a third face: the sphere becomes a tufted cover) and drop the face
  // with a repeated index (its spike vertex is reached by the relaxation).
  Mesh s;
  int a, b;
  const Mesh m = sphereWithDegenerateFaces(&s, &a, &b);
  const int n = s.numVertices();
  auto solver = HeatDistanceSolver::create(m.positions, m.faces);
  ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
  const IntrinsicTriangulationStats& st = solver->operators().intrinsicStats();
  EXPECT_EQ(st.dropped_faces, 1);
  EXPECT_GT(st.mollify_delta, 0.0);
  EXPECT_EQ(st.nonmanifold_edges, 1);
  EXPECT_EQ(st.tufted_components, 1);
  EXPECT_TRUE(solver->operators().isLive(n));
  EXPECT_FALSE(solver->operators().isLive(n + 1));
  const Eigen::VectorXd d = solver->distance(SurfacePoint::atVertex(40));
  for (int v = 0; v < n + 2; ++v) EXPECT_TRUE(std::isfinite(d[v])) << v;
  EXPECT_EQ(d[n + 2], kInf);
  const double diag = solver->diagonal();
  auto len = [&](int i, int j) { return (m.positions.row(i) - m.positions.row(j)).norm() / diag; };
  auto line = [&](int v) { return len(v, 40); };
  EXPECT_NEAR(d[n + 1], d[a] + len(a, n + 1), 1e-12);
  EXPECT_GE(d[n], line(n));
  EXPECT_LE(d[n], std::min(d[a] + len(a, n), d[b] + len(b, n)) + 1e-15);
  // The sphere's distances barely notice the extra face: its tufted cover is two copies of the
  // sphere joined through it. Measured: 4e-4 of the diagonal at most.
  auto clean = HeatDistanceSolver::create(s.positions, s.faces);
  ASSERT_TRUE(clean.hasValue());
  EXPECT_EQ(clean->operators().intrinsicStats().tufted_components, 0);
  const Eigen::VectorXd dc = clean->distance(SurfacePoint::atVertex(40));
  EXPECT_LT((d.head(n) * diag - dc * clean->diagonal()).cwiseAbs().maxCoeff(), 2e-3);

  const Eigen::VectorXd from_dead = solver->distance(SurfacePoint::atVertex(n + 1));
  EXPECT_EQ(from_dead[n + 1], 0.0);
  EXPECT_NEAR(from_dead[a], len(a, n + 1), 1e-12);
  for (int v = 0; v < n + 2; ++v) EXPECT_TRUE(std::isfinite(from_dead[v]));
  const Eigen::VectorXd from_lonely = solver->distance(SurfacePoint::atVertex(n + 2));
  EXPECT_EQ(from_lonely[n + 2], 0.0);
  for (int v = 0; v < n + 2; ++v) EXPECT_EQ(from_lonely[v], kInf);
}

TEST(HeatDistance, PartsJoinedOnlyByADegenerateFaceAreReachedByRelaxation) {
  Mesh two = twoSpheres();
  const int na = two.numVertices() / 2;
  // Vertex of sphere A with the largest x, vertex of sphere B with the smallest x.
  Eigen::Index ia, ib;
  two.positions.topRows(na).col(0).maxCoeff(&ia);
  two.positions.bottomRows(na).col(0).minCoeff(&ib);
  ib += na;
  // A zero-area bridge: both vertices plus a third on the segment between them.
  const int mid = two.numVertices();
  two.positions.conservativeResize(mid + 1, 3);
  two.positions.row(mid) = 0.5 * (two.positions.row(ia) + two.positions.row(ib));
  two.faces.conservativeResize(two.faces.rows() + 1, 3);
  two.faces.row(two.faces.rows() - 1) << static_cast<int>(ia), mid, static_cast<int>(ib);
  for (const CotanTriangulation tri : {CotanTriangulation::kInput, CotanTriangulation::kIntrinsicDelaunay}) {
    SCOPED_TRACE(toString(tri));
    HeatDistanceOptions o;
    o.cotan.triangulation = tri;
    auto s = HeatDistanceSolver::create(two.positions, two.faces, o);
    ASSERT_TRUE(s.hasValue());
    EXPECT_EQ(s->components().count, 1);
    const Eigen::VectorXd d = s->distance(SurfacePoint::atVertex(3));
    ASSERT_TRUE(d.allFinite());
    const double gap = (two.positions.row(ia) - two.positions.row(ib)).norm() / s->diagonal();
    // kInput drops the bridge, so B is reached by the relaxation alone: exactly through ia.
    // The intrinsic operators keep it as a mollified sliver through which almost no heat flows
    // (its conductance is ~1e-3 of an ordinary edge's); the bounds put ib within [line, d(ia) + gap].
    std::printf("%s: d(ib) = %.6f, d(ia) + gap = %.6f\n", toString(tri), d[ib], d[ia] + gap);
    if (tri == CotanTriangulation::kInput) {
      EXPECT_NEAR(d[ib], d[ia] + gap, 1e-12);
      for (int v = na; v < 2 * na; ++v) EXPECT_GE(d[v], d[ib] - 1e-12);
    } else {
      EXPECT_LE(d[ib], d[ia] + gap + 1e-12);
      EXPECT_GT(d[ib], 0.9 * (d[ia] + gap));
      // Beyond the bridge: d(ib) + the distance on B alone from ib.
      Mesh b;
      b.positions = two.positions.middleRows(na, na);
      b.faces = two.faces.middleRows(two.faces.rows() / 2, (two.faces.rows() - 1) / 2).array() - na;
      HeatDistanceOptions raw;
      raw.normalize = false;
      auto sb = HeatDistanceSolver::create(b.positions, b.faces, raw);
      ASSERT_TRUE(sb.hasValue());
      const Eigen::VectorXd db = sb->distance(SurfacePoint::atVertex(static_cast<int32_t>(ib - na)));
      double worst = 0.0;
      for (int v = na; v < 2 * na; ++v) {
        const double expect = d[ib] + db[v - na] / s->diagonal();
        worst = std::max(worst, std::abs(d[v] - expect) / expect);
      }
      std::printf("  sphere B beyond the bridge: max relative deviation %.3f%%\n", 100 * worst);
      EXPECT_LT(worst, 0.02);  // measured 0.66%
    }
  }
}

TEST(HeatDistance, MultiColumnSolveEqualsSingleSolves) {
  const Mesh m = makeIcosphere(1.0, 4);
  auto s = HeatDistanceSolver::create(m.positions, m.faces);
  ASSERT_TRUE(s.hasValue());
  std::vector<SurfacePoint> src;
  for (int i = 0; i < 7; ++i) src.push_back(SurfacePoint::atVertex(i * 311));
  src.push_back(SurfacePoint::inFace(77, Eigen::Vector3d(0.25, 0.25, 0.5)));
  const Eigen::MatrixXd D = s->distances(src);
  for (size_t i = 0; i < src.size(); ++i)
    EXPECT_LT((D.col(static_cast<Eigen::Index>(i)) - s->distance(src[i])).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(s->distances({}).cols(), 0);
}

// The 41K-vertex sphere uses the supernodal factor, whose solves go through BLAS; the small
// meshes above use the simplicial one. Both paths are exercised from several threads at once.
TEST(HeatDistance, ConcurrentQueriesAgreeWithSerialOnes) {
  const Mesh small = makeIcosphere(1.0, 4);
  auto s = HeatDistanceSolver::create(small.positions, small.faces);
  ASSERT_TRUE(s.hasValue());
  const std::vector<const HeatDistanceSolver*> solvers = {&*s, &SphereFixture::get().solver};
  for (const HeatDistanceSolver* solver : solvers) {
    std::vector<std::vector<SurfacePoint>> work(4);
    std::vector<Eigen::MatrixXd> serial(4), parallel(4);
    for (int t = 0; t < 4; ++t) {
      for (int i = 0; i < 5; ++i) work[t].push_back(SurfacePoint::atVertex(t * 600 + i * 17));
      work[t].push_back(SurfacePoint::inFace(t * 100 + 3, Eigen::Vector3d(0.5, 0.25, 0.25)));
      serial[t] = solver->distances(work[t]);
    }
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
      threads.emplace_back([&, t] {
        for (int rep = 0; rep < 3; ++rep) parallel[t] = solver->distances(work[t]);
      });
    for (auto& th : threads) th.join();
    for (int t = 0; t < 4; ++t) EXPECT_LT((serial[t] - parallel[t]).cwiseAbs().maxCoeff(), 1e-12);
  }
}

TEST(HeatDistance, ReportsBadInput) {
  const Mesh m = makeIcosphere(1.0, 2);
  EXPECT_EQ(HeatDistanceSolver::create(Positions(0, 3), Triangles(0, 3)).status().code(), StatusCode::kInvalidArgument);
  HeatDistanceOptions bad;
  bad.time_scale = 0.0;
  EXPECT_EQ(HeatDistanceSolver::create(m.positions, m.faces, bad).status().code(), StatusCode::kInvalidArgument);
  bad.time_scale = std::nan("");
  EXPECT_EQ(HeatDistanceSolver::create(m.positions, m.faces, bad).status().code(), StatusCode::kInvalidArgument);

  auto one = heatDistance(m.positions, m.faces, SurfacePoint::atVertex(m.numVertices()));
  EXPECT_EQ(one.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(one.status().message().find("vertex"), std::string::npos);
  auto ok = heatDistance(m.positions, m.faces, SurfacePoint::atVertex(1));
  ASSERT_TRUE(ok.hasValue());
  EXPECT_EQ((*ok)[1], 0.0);

  auto s = HeatDistanceSolver::create(m.positions, m.faces);
  ASSERT_TRUE(s.hasValue());
  EXPECT_FALSE(s->validate(SurfacePoint::inFace(m.numFaces(), Eigen::Vector3d(1, 0, 0))).isOk());
  EXPECT_FALSE(s->validate(SurfacePoint::inFace(0, Eigen::Vector3d(0.5, 0.6, -0.1))).isOk());
  EXPECT_FALSE(s->validate(SurfacePoint::inFace(0, Eigen::Vector3d(0.5, 0.2, 0.2))).isOk());
  EXPECT_FALSE(s->validate(SurfacePoint::inFace(0, Eigen::Vector3d(std::nan(""), 0.5, 0.5))).isOk());
  EXPECT_TRUE(s->validate(SurfacePoint::inFace(0, Eigen::Vector3d(1.0 + 1e-7, -1e-10, 0.0))).isOk());
  EXPECT_THROW(s->distance(SurfacePoint::atVertex(-5 + m.numVertices() * 2)), InvariantError);
}

// ---------------------------------------------------------------------------------------------
// Bad triangulations and real meshes: the two bounds every geodesic distance obeys.

// Exact edge-graph distance (Dijkstra along mesh edges, Euclidean lengths) from a surface point:
// a vertex, or the corners of a face at their straight-line distance from the point.
Eigen::VectorXd edgeGraphDistance(const Positions& V, const VertexAdjacency& adj, const Triangles& F,
                                  const SurfacePoint& p, const Eigen::Vector3d& x) {
  Eigen::VectorXd d = Eigen::VectorXd::Constant(V.rows(), kInf);
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> q;
  if (p.isVertex()) {
    d[p.vertex] = 0.0;
    q.emplace(0.0, p.vertex);
  } else {
    for (int k = 0; k < 3; ++k) {
      const int v = F(p.face, k);
      d[v] = std::min(d[v], (V.row(v).transpose() - x).norm());
      q.emplace(d[v], v);
    }
  }
  while (!q.empty()) {
    const auto [dv, v] = q.top();
    q.pop();
    if (dv > d[v]) continue;
    for (int i = adj.offsets[v]; i < adj.offsets[v + 1]; ++i) {
      const int w = adj.neighbors[i];
      const double nd = dv + (V.row(v) - V.row(w)).norm();
      if (nd < d[w]) {
        d[w] = nd;
        q.emplace(nd, w);
      }
    }
  }
  return d;
}

Eigen::Vector3d pointOf(const Positions& V, const Triangles& F, const SurfacePoint& p) {
  if (p.isVertex()) return V.row(p.vertex).transpose();
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) x += p.bary[k] * V.row(F(p.face, k)).transpose();
  return x;
}

// Vertices (with a finite edge-graph distance, the source excluded) where column d (mesh units)
// is below (1 − 0.005) × the straight-line distance or above 1.01 × the edge-graph distance.
struct BoundCheck {
  int vertices = 0;
  int below = 0;
  int above = 0;
  double worst_below = 1.0;  // min d / straight line
  double worst_above = 1.0;  // max d / edge graph
};
BoundCheck checkBounds(const Positions& V, const VertexAdjacency& adj, const Triangles& F, const SurfacePoint& p,
                       const Eigen::VectorXd& d, double line_tol = DistanceBoundReport::kStraightLineTolerance,
                       double graph_tol = DistanceBoundReport::kEdgeGraphTolerance) {
  const Eigen::Vector3d x = pointOf(V, F, p);
  const Eigen::VectorXd graph = edgeGraphDistance(V, adj, F, p, x);
  BoundCheck c;
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    if (!std::isfinite(graph[v]) || (p.isVertex() && v == p.vertex)) continue;
    ++c.vertices;
    const double line = (V.row(v).transpose() - x).norm();
    if (line > 0.0) c.worst_below = std::min(c.worst_below, d[v] / line);
    if (graph[v] > 0.0) c.worst_above = std::max(c.worst_above, d[v] / graph[v]);
    if (d[v] < (1.0 - line_tol) * line) ++c.below;
    if (d[v] > (1.0 + graph_tol) * graph[v]) ++c.above;
  }
  return c;
}

struct AnalyticCase {
  const char* name;
  testing::BadTriangulation bad;
  std::function<double(const Eigen::Vector3d&, const Eigen::Vector3d&)> exact;
  std::vector<SurfacePoint> sources;
};

// The nearest on-surface vertex to q.
int32_t nearestVertex(const testing::BadTriangulation& b, const Eigen::Vector3d& q) {
  int32_t best = 0;
  double bd = kInf;
  for (int32_t v = 0; v < b.mesh.numVertices(); ++v) {
    if (b.off_surface[static_cast<size_t>(v)]) continue;
    const double d = (b.mesh.positions.row(v).transpose() - q).norm();
    if (d < bd) bd = d, best = v;
  }
  return best;
}

// A face with the given vertex as its first corner (for a face source next to it).
int32_t faceAt(const Mesh& m, int32_t v) {
  for (int32_t f = 0; f < m.numFaces(); ++f)
    if (m.faces(f, 0) == v) return f;
  return 0;
}

AnalyticCase badSphereCase() {
  AnalyticCase c{"sphere",
                 testing::badlyTriangulatedSphere(1.0),
                 [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return testing::sphereDistance(a, b, 1.0); },
                 {}};
  const testing::BadTriangulation& b = c.bad;
  for (const Eigen::Vector3d& q : {b.dense_point, Eigen::Vector3d(-b.dense_point), Eigen::Vector3d(0, 0, 1),
                                   Eigen::Vector3d(Eigen::Vector3d(0.3, 0.9, 0.1).normalized())})
    c.sources.push_back(SurfacePoint::atVertex(nearestVertex(b, q)));
  c.sources.push_back(SurfacePoint::inFace(faceAt(b.mesh, c.sources[0].vertex), Eigen::Vector3d(0.2, 0.3, 0.5)));
  return c;
}

AnalyticCase badCylinderCase() {
  AnalyticCase c{
      "cylinder",
      testing::badlyTriangulatedCylinder(1.0, 2.0),
      [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) { return testing::cylinderDistance(a, b, 1.0); },
      {}};
  const testing::BadTriangulation& b = c.bad;
  // Away from the open ends (z in [0, 2]).
  for (const Eigen::Vector3d& q :
       {b.dense_point, Eigen::Vector3d(-1, 0, 1), Eigen::Vector3d(0, 1, 0.6), Eigen::Vector3d(0.7, -0.7, 1.4)})
    c.sources.push_back(SurfacePoint::atVertex(nearestVertex(b, q)));
  c.sources.push_back(SurfacePoint::inFace(faceAt(b.mesh, c.sources[1].vertex), Eigen::Vector3d(0.6, 0.2, 0.2)));
  return c;
}

struct CaseResult {
  double worst_mean = 0.0, worst_max = 0.0;
  BoundCheck bounds;  // summed over the sources
};

CaseResult runCase(const AnalyticCase& c, const HeatDistanceOptions& options, bool print) {
  CaseResult r;
  const Mesh& m = c.bad.mesh;
  HeatDistanceOptions o = options;
  o.normalize = false;
  auto solver = HeatDistanceSolver::create(m.positions, m.faces, o);
  if (!solver) {
    r.worst_mean = r.worst_max = kInf;
    return r;
  }
  const VertexAdjacency adj = vertexAdjacency(m.numVertices(), m.faces);
  const Eigen::MatrixXd D = solver->distances(c.sources);
  // "Away from the source": beyond three time-step lengths, where the O(h) rounding of the cone
  // no longer dominates the relative error.
  const double exclude = 3.0 * solver->timeStepLength();
  for (size_t i = 0; i < c.sources.size(); ++i) {
    const Eigen::Vector3d p = pointOf(m.positions, m.faces, c.sources[i]);
    double mean = 0.0, mx = 0.0;
    int n = 0;
    for (int v = 0; v < m.numVertices(); ++v) {
      if (c.bad.off_surface[static_cast<size_t>(v)]) continue;
      const double e = c.exact(p, m.positions.row(v).transpose());
      if (e < exclude) continue;
      const double rel = std::abs(D(v, static_cast<Eigen::Index>(i)) - e) / e;
      mean += rel;
      mx = std::max(mx, rel);
      ++n;
    }
    mean /= n;
    const BoundCheck b = checkBounds(m.positions, adj, m.faces, c.sources[i], D.col(static_cast<Eigen::Index>(i)));
    if (print)
      std::printf("  %s %s source %zu: mean %.2f%%, max %.2f%% over %d vertices; bounds broken at %d + %d of %d\n",
                  c.name, toString(o.cotan.triangulation), i, 100 * mean, 100 * mx, n, b.below, b.above, b.vertices);
    r.worst_mean = std::max(r.worst_mean, mean);
    r.worst_max = std::max(r.worst_max, mx);
    r.bounds.vertices += b.vertices;
    r.bounds.below += b.below;
    r.bounds.above += b.above;
    r.bounds.worst_below = std::min(r.bounds.worst_below, b.worst_below);
    r.bounds.worst_above = std::max(r.bounds.worst_above, b.worst_above);
  }
  return r;
}

const AnalyticCase& sphereCase() {
  static const AnalyticCase c = badSphereCase();
  return c;
}
const AnalyticCase& cylinderCase() {
  static const AnalyticCase c = badCylinderCase();
  return c;
}

// The fixtures really are bad: edge lengths spanning > 1000×, slivers under 1°, obtuse and
// zero-area faces, non-manifold edges, thousands of negative cotangent weights.
TEST(HeatDistance, BadTriangulationFixturesHaveTheirDefects) {
  for (const AnalyticCase* c : {&sphereCase(), &cylinderCase()}) {
    SCOPED_TRACE(c->name);
    const Mesh& m = c->bad.mesh;
    double lmin = kInf, lmax = 0.0, amin = kInf;
    int slivers = 0, obtuse = 0, zero = 0;
    for (int f = 0; f < m.numFaces(); ++f) {
      Eigen::Vector3d p[3];
      for (int k = 0; k < 3; ++k) p[k] = m.positions.row(m.faces(f, k)).transpose();
      if ((p[1] - p[0]).cross(p[2] - p[0]).norm() < 1e-13) ++zero;
      for (int k = 0; k < 3; ++k) {
        const Eigen::Vector3d u = p[(k + 1) % 3] - p[k], w = p[(k + 2) % 3] - p[k];
        lmin = std::min(lmin, u.norm());
        lmax = std::max(lmax, u.norm());
        const double angle = std::atan2(u.cross(w).norm(), u.dot(w)) * 180.0 / std::numbers::pi;
        amin = std::min(amin, angle);
        slivers += angle < 1.0;
        obtuse += angle > 90.0;
      }
    }
    auto input = CotanOperators::create(m.positions, m.faces);
    ASSERT_TRUE(input.hasValue());
    int negative = 0;
    const Eigen::SparseMatrix<double>& L = input->laplacian();
    for (int col = 0; col < L.outerSize(); ++col)
      for (Eigen::SparseMatrix<double>::InnerIterator it(L, col); it; ++it)
        negative += it.row() < it.col() && it.value() > 1e-12;
    auto T = IntrinsicTriangulation::create(m.positions, m.faces);
    ASSERT_TRUE(T.hasValue());
    std::printf(
        "%s: %d faces, edges %.2g..%.2g (%.0f×), %d angles < 1°, %d obtuse, %d zero-area faces, %d non-manifold "
        "edges, %d negative cotan weights; %lld flips in %.1f ms\n",
        c->name, m.numFaces(), lmin, lmax, lmax / lmin, slivers, obtuse, zero, T->stats().nonmanifold_edges, negative,
        static_cast<long long>(T->stats().flips), 1e3 * T->stats().seconds);
    EXPECT_GT(lmax / lmin, 1000.0);
    EXPECT_GT(slivers, 100);
    EXPECT_GT(obtuse, 1000);
    EXPECT_GE(zero, 3);
    EXPECT_GE(T->stats().nonmanifold_edges, 4);
    EXPECT_GT(negative, 1000);
  }
}

// Mean relative error ≤ 2%, max ≤ 10% away from the source, both bounds at every vertex — on the
// default solver (intrinsic Delaunay, area-weighted time step, bounds enforced).
TEST(HeatDistance, BadTriangulationsMatchTheAnalyticDistance) {
  for (const AnalyticCase* c : {&sphereCase(), &cylinderCase()}) {
    SCOPED_TRACE(c->name);
    const CaseResult r = runCase(*c, HeatDistanceOptions(), true);
    EXPECT_LT(r.worst_mean, 0.02);
    EXPECT_LT(r.worst_max, 0.10);
    EXPECT_GT(r.bounds.vertices, 20000);
    EXPECT_EQ(r.bounds.below, 0);
    EXPECT_EQ(r.bounds.above, 0);
    // By construction (see the header): exactly, up to rounding.
    EXPECT_GT(r.bounds.worst_below, 1.0 - 1e-12);
    EXPECT_LT(r.bounds.worst_above, 1.0 + 1e-12);
  }
}

// The operator itself, without the bounds: the raw heat-method distances of the intrinsic
// Delaunay operator are already within 2% on average (what the bounds correct is the O(h) error
// near the source and at the open ends, where the raw maximum reaches 8–9%).
TEST(HeatDistance, RawIntrinsicHeatDistancesAreAccurateOnBadTriangulations) {
  HeatDistanceOptions raw;
  raw.enforce_bounds = false;
  for (const AnalyticCase* c : {&sphereCase(), &cylinderCase()}) {
    SCOPED_TRACE(c->name);
    const CaseResult r = runCase(*c, raw, true);
    EXPECT_LT(r.worst_mean, 0.02);
    EXPECT_LT(r.worst_max, 0.15);
    // Gross violations of the bounds (by 10%) are rare: measured 0.12% (sphere, the dense region)
    // and 0.05% (cylinder) of vertex/source pairs; the input operator: see below.
    const CaseResult gross = [&] {
      CaseResult g;
      const Mesh& m = c->bad.mesh;
      HeatDistanceOptions o = raw;
      o.normalize = false;
      auto solver = HeatDistanceSolver::create(m.positions, m.faces, o);
      const VertexAdjacency adj = vertexAdjacency(m.numVertices(), m.faces);
      const Eigen::MatrixXd D = solver->distances(c->sources);
      for (size_t i = 0; i < c->sources.size(); ++i) {
        const BoundCheck b =
            checkBounds(m.positions, adj, m.faces, c->sources[i], D.col(static_cast<Eigen::Index>(i)), 0.1, 0.1);
        g.bounds.vertices += b.vertices;
        g.bounds.below += b.below;
        g.bounds.above += b.above;
      }
      return g;
    }();
    EXPECT_LT(gross.bounds.below + gross.bounds.above, gross.bounds.vertices / 200);
  }
}

// The tests above fail on the plain cotan operator of the input triangles (the operator before
// the intrinsic Delaunay triangulation, with its mean-edge time step): they would catch a
// regression to it, with or without the bounds.
TEST(HeatDistance, InputCotanOperatorFailsOnBadTriangulations) {
  HeatDistanceOptions plain;
  plain.cotan.triangulation = CotanTriangulation::kInput;
  plain.time_step = HeatTimeStep::kMeanEdge;
  HeatDistanceOptions plain_raw = plain;
  plain_raw.enforce_bounds = false;
  const CaseResult sphere = runCase(sphereCase(), plain, true);
  const CaseResult cylinder = runCase(cylinderCase(), plain, true);
  const CaseResult cylinder_raw = runCase(cylinderCase(), plain_raw, false);
  EXPECT_GT(std::max(sphere.worst_mean, cylinder.worst_mean), 0.02);
  EXPECT_GT(cylinder.worst_mean, 0.05);  // measured 8–20% per source
  EXPECT_GT(cylinder_raw.worst_mean, 0.15);
  // And without the bounds the straight-line bound is broken almost everywhere.
  EXPECT_GT(cylinder_raw.bounds.below, cylinder_raw.bounds.vertices / 2);
}

// DistanceBoundReport counts what the bounds correct: raw values below the straight line, and
// raw values above the bounded result.
TEST(HeatDistance, BoundReportCountsTheCorrections) {
  const AnalyticCase& c = cylinderCase();
  const Mesh& m = c.bad.mesh;
  auto bounded = HeatDistanceSolver::create(m.positions, m.faces);
  HeatDistanceOptions raw_options;
  raw_options.enforce_bounds = false;
  auto raw = HeatDistanceSolver::create(m.positions, m.faces, raw_options);
  ASSERT_TRUE(bounded.hasValue());
  ASSERT_TRUE(raw.hasValue());
  std::vector<DistanceBoundReport> rb, rr;
  const Eigen::MatrixXd B = bounded->distances(c.sources, &rb);
  const Eigen::MatrixXd R = raw->distances(c.sources, &rr);
  EXPECT_LT((B - bounded->distances(c.sources)).cwiseAbs().maxCoeff(), 1e-15) << "reports change nothing";
  ASSERT_EQ(rb.size(), c.sources.size());
  for (size_t i = 0; i < c.sources.size(); ++i) {
    SCOPED_TRACE(i);
    const Eigen::Index col = static_cast<Eigen::Index>(i);
    const Eigen::Vector3d p = pointOf(m.positions, m.faces, c.sources[i]);
    DistanceBoundReport expect;
    for (int v = 0; v < m.numVertices(); ++v) {
      if (c.sources[i].isVertex() && v == c.sources[i].vertex) continue;
      ++expect.vertices;
      const double line = (m.positions.row(v).transpose() - p).norm() / bounded->diagonal();
      expect.below_straight_line += R(v, col) < 0.995 * line;
      expect.above_edge_graph += R(v, col) > 1.01 * B(v, col);
      expect.gross_violations += R(v, col) < 0.9 * line || R(v, col) > 1.1 * B(v, col);
      EXPECT_GE(B(v, col), line * (1 - 1e-15));
      EXPECT_LE(B(v, col), R(v, col) > line ? R(v, col) : line) << "bounding only lowers raw values above the line";
    }
    for (const DistanceBoundReport* r : {&rb[i], &rr[i]}) {
      EXPECT_EQ(r->vertices, expect.vertices);
      EXPECT_EQ(r->below_straight_line, expect.below_straight_line);
      EXPECT_EQ(r->above_edge_graph, expect.above_edge_graph);
      EXPECT_EQ(r->gross_violations, expect.gross_violations);
    }
    EXPECT_GT(expect.vertices, 5000);
  }
}

// Every mesh of ../shared/data/meshes (skipped without it): both bounds at every vertex for 12
// sources spread by farthest-point sampling over its largest component; the raw heat-method
// values break them grossly (by 10%) at few vertex/source pairs.
TEST(HeatDistance, SharedMeshesHonourTheBounds) {
  const std::filesystem::path root = std::filesystem::path(FLEXI_SHARED_DATA_DIR) / "meshes";
  if (!std::filesystem::is_directory(root)) GTEST_SKIP() << "shared data not found at " << root;
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::recursive_directory_iterator(root))
    if (e.is_regular_file() && meshFormatFromName(e.path().string()) != MeshFormat::kUnknown) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  ASSERT_FALSE(files.empty());
  for (const std::filesystem::path& path : files) {
    SCOPED_TRACE(path.string());
    auto mesh = readMesh(path.string());
    ASSERT_TRUE(mesh.hasValue()) << mesh.status().toString();
    const WeldedMesh w = weldByPosition(*mesh);
    auto solver = HeatDistanceSolver::create(w.positions, w.faces);
    ASSERT_TRUE(solver.hasValue()) << solver.status().toString();
    const VertexAdjacency adj = vertexAdjacency(w.numVertices(), w.faces);
    const Components comp = connectedComponents(adj);
    std::vector<int> size(static_cast<size_t>(comp.count), 0);
    for (int v = 0; v < w.numVertices(); ++v) ++size[static_cast<size_t>(comp.label[v])];
    const int big = static_cast<int>(std::max_element(size.begin(), size.end()) - size.begin());
    std::vector<SurfacePoint> sources;
    Eigen::VectorXd nearest = Eigen::VectorXd::Constant(w.numVertices(), kInf);
    int next = 0;
    while (comp.label[next] != big) ++next;
    for (int i = 0; i < 12; ++i) {
      sources.push_back(SurfacePoint::atVertex(next));
      double far = -1.0;
      for (int v = 0; v < w.numVertices(); ++v) {
        if (comp.label[v] != big) continue;
        nearest[v] = std::min(nearest[v], (w.positions.row(v) - w.positions.row(sources.back().vertex)).norm());
        if (nearest[v] > far) far = nearest[v], next = v;
      }
    }
    std::vector<DistanceBoundReport> reports;
    const Eigen::MatrixXd D = solver->distances(sources, &reports) * solver->diagonal();
    BoundCheck total;
    DistanceBoundReport raw;
    for (size_t i = 0; i < sources.size(); ++i) {
      const BoundCheck b = checkBounds(w.positions, adj, w.faces, sources[i], D.col(static_cast<Eigen::Index>(i)));
      total.vertices += b.vertices;
      total.below += b.below;
      total.above += b.above;
      raw += reports[i];
    }
    const IntrinsicTriangulationStats& st = solver->operators().intrinsicStats();
    std::printf(
        "%-36s %7d faces: %6lld flips %6.1f ms, tufted %d/%d | bounds broken at %d + %d of %d | raw: below line "
        "%.2f%%, above %.2f%%, gross %.2f%%\n",
        path.filename().string().c_str(), w.numFaces(), static_cast<long long>(st.flips), 1e3 * st.seconds,
        st.tufted_components, st.components, total.below, total.above, total.vertices,
        100.0 * raw.below_straight_line / raw.vertices, 100.0 * raw.above_edge_graph / raw.vertices,
        100.0 * raw.gross_violations / raw.vertices);
    EXPECT_EQ(total.below, 0);
    EXPECT_EQ(total.above, 0);
    // Measured ≤ 0.8% on the meshes, 2.3% on the shoe and 8.2% on the milk truck (CAD parts with
    // sharp creases and faces as large as the features); the input operator gave 44–52% on the
    // human figure and the head scan.
    EXPECT_LT(raw.gross_violations, raw.vertices / 10);
  }
}

}  // namespace
}  // namespace flexi
