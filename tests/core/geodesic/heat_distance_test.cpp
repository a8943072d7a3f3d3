#include "core/geodesic/heat_distance.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <thread>

#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"

namespace flexi {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Accuracy on a smooth surface is judged against the analytic geodesic distance, excluding the
// vertices within 3h of the source, where the heat method's O(h) rounding of the distance cone
// dominates the relative error (a 0.1h error at distance h is 10%).
//
// Measured with the default t = h² (time_scale 1) on this code (mean relative error, far field):
//   icosphere(1, 6), 81,920 faces, h = 0.0189: vertex sources 0.20% / 0.43% / 0.46%,
//     max 1.9%; face sources 0.39–0.41%.
//   cylinder R = 1, height 2, 128 × 64, uncapped, welded: 1.15% / 1.33% / 1.41%, max 12.7% (a
//     source two stacks from the open boundary, where the Neumann condition bends the level sets).
// Time-step / refinement study (worst of the three sources above, mean relative error):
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

TEST(HeatDistance, SphereVertexSourcesWithinTwoPercent) {
  const auto& fx = SphereFixture::get();
  const HeatDistanceSolver& s = fx.solver;
  ASSERT_EQ(fx.mesh.numFaces(), 81920);
  const double h = s.meanEdgeLength();
  EXPECT_DOUBLE_EQ(s.timeStep(), h * h);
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
    EXPECT_LT(e.mean, 0.02);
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
    EXPECT_LT(e.mean, 0.02);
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

TEST(HeatDistance, DegenerateFacesAndUnreferencedVerticesStayFinite) {
  const Mesh s = makeIcosphere(1.0, 3);
  const int n = s.numVertices();
  Mesh m;
  m.positions.resize(n + 3, 3);
  m.positions.topRows(n) = s.positions;
  const int a = s.faces(0, 0), b = s.faces(0, 1);
  // n: on the segment ab, attached only by a zero-area face; n+1: a spike vertex attached only
  // by a face with a repeated index; n+2: unreferenced.
  m.positions.row(n) = 0.25 * s.positions.row(a) + 0.75 * s.positions.row(b);
  m.positions.row(n + 1) = 1.5 * s.positions.row(a);
  m.positions.row(n + 2) << 9, 9, 9;
  m.faces.resize(s.numFaces() + 2, 3);
  m.faces.topRows(s.numFaces()) = s.faces;
  m.faces.row(s.numFaces()) << a, n, b;
  m.faces.row(s.numFaces() + 1) << a, n + 1, a;
  auto solver = HeatDistanceSolver::create(m.positions, m.faces);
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
  auto clean = HeatDistanceSolver::create(s.positions, s.faces);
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
  auto s = HeatDistanceSolver::create(two.positions, two.faces);
  ASSERT_TRUE(s.hasValue());
  EXPECT_EQ(s->components().count, 1);
  const Eigen::VectorXd d = s->distance(SurfacePoint::atVertex(3));
  ASSERT_TRUE(d.allFinite());
  const double gap = (two.positions.row(ia) - two.positions.row(ib)).norm() / s->diagonal();
  EXPECT_NEAR(d[ib], d[ia] + gap, 1e-12);
  for (int v = na; v < 2 * na; ++v) EXPECT_GE(d[v], d[ib] - 1e-12);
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

}  // namespace
}  // namespace flexi
