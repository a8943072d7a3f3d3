#include "core/geodesic/constraint_distances.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <optional>

#include "core/mesh/primitives.h"

namespace flexi {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

bool bitIdentical(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<size_t>(a.size())) == 0;
}

class ConstraintDistancesTest : public ::testing::Test {
 protected:
  Mesh mesh = makeIcosphere(1.0, 4);
  HeatDistanceSolver solver = *HeatDistanceSolver::create(mesh.positions, mesh.faces);
  std::vector<SurfacePoint> sources = {
      SurfacePoint::atVertex(0), SurfacePoint::inFace(10, Eigen::Vector3d(0.2, 0.3, 0.5)), SurfacePoint::atVertex(1500),
      SurfacePoint::atVertex(2222), SurfacePoint::inFace(4000, Eigen::Vector3d(1.0 / 3, 1.0 / 3, 1.0 / 3))};
};

TEST_F(ConstraintDistancesTest, SetSourcesSolvesAllColumns) {
  ConstraintDistances d(solver);
  EXPECT_EQ(d.columns().rows(), mesh.numVertices());
  EXPECT_EQ(d.columns().cols(), 0);
  ASSERT_TRUE(d.setSources(sources).isOk());
  EXPECT_EQ(d.numSources(), 5);
  EXPECT_EQ(d.columns(), solver.distances(sources));
  EXPECT_EQ(d.columns()(0, 0), 0.0);
}

TEST_F(ConstraintDistancesTest, MoveSourceEqualsFullRecomputeAndTouchesOneColumn) {
  ConstraintDistances d(solver);
  ASSERT_TRUE(d.setSources(sources).isOk());
  const Eigen::MatrixXd before = d.columns();
  const SurfacePoint moved = SurfacePoint::inFace(1234, Eigen::Vector3d(0.6, 0.1, 0.3));
  ASSERT_TRUE(d.moveSource(2, moved).isOk());
  std::vector<SurfacePoint> all = sources;
  all[2] = moved;
  const Eigen::MatrixXd full = solver.distances(all);
  // One column alone and five together differ only in BLAS blocking: rounding, ~1e-16.
  EXPECT_LT((d.columns() - full).cwiseAbs().maxCoeff(), 1e-12);
  for (int i = 0; i < 5; ++i) {
    if (i == 2) {
      EXPECT_FALSE(bitIdentical(d.columns().col(i), before.col(i)));
    } else {
      EXPECT_TRUE(bitIdentical(d.columns().col(i), before.col(i))) << "column " << i << " changed";
    }
  }
  EXPECT_EQ(d.sources()[2].face, 1234);
}

TEST_F(ConstraintDistancesTest, AddAndRemoveSources) {
  ConstraintDistances d(solver);
  ASSERT_TRUE(d.setSources({sources[0], sources[1]}).isOk());
  const Eigen::MatrixXd two = d.columns();
  ASSERT_TRUE(d.addSource(sources[2]).isOk());
  ASSERT_EQ(d.columns().cols(), 3);
  EXPECT_TRUE(bitIdentical(d.columns().col(0), two.col(0)));
  EXPECT_TRUE(bitIdentical(d.columns().col(1), two.col(1)));
  EXPECT_LT((d.columns().col(2) - solver.distance(sources[2])).cwiseAbs().maxCoeff(), 1e-12);
  const Eigen::VectorXd third = d.columns().col(2);
  ASSERT_TRUE(d.removeSource(0).isOk());
  ASSERT_EQ(d.numSources(), 2);
  EXPECT_TRUE(bitIdentical(d.columns().col(0), two.col(1)));
  EXPECT_TRUE(bitIdentical(d.columns().col(1), third));
  EXPECT_EQ(d.sources()[0].face, sources[1].face);
  ASSERT_TRUE(d.removeSource(1).isOk());
  ASSERT_TRUE(d.removeSource(0).isOk());
  EXPECT_EQ(d.columns().cols(), 0);
  EXPECT_EQ(d.columns().rows(), mesh.numVertices());
}

TEST_F(ConstraintDistancesTest, InvalidSourcesAreNamedAndChangeNothing) {
  ConstraintDistances d(solver);
  ASSERT_TRUE(d.setSources(sources).isOk());
  const Eigen::MatrixXd before = d.columns();
  auto expectError = [&](const Status& s, const std::string& a, const std::string& b) {
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(s.message().find(a), std::string::npos) << s.message();
    EXPECT_NE(s.message().find(b), std::string::npos) << s.message();
  };
  std::vector<SurfacePoint> bad = sources;
  bad[3] = SurfacePoint::atVertex(mesh.numVertices());
  expectError(d.setSources(bad), "source 3", "vertex");
  bad = sources;
  bad[1] = SurfacePoint::inFace(-1, Eigen::Vector3d(1, 0, 0));
  expectError(d.setSources(bad), "source 1", "face");
  bad[1] = SurfacePoint::inFace(mesh.numFaces(), Eigen::Vector3d(1, 0, 0));
  expectError(d.setSources(bad), "source 1", "face");
  bad[1] = SurfacePoint::inFace(3, Eigen::Vector3d(0.5, std::nan(""), 0.5));
  expectError(d.setSources(bad), "source 1", "bary[1]");
  bad[1] = SurfacePoint::inFace(3, Eigen::Vector3d(0.6, -0.2, 0.6));
  expectError(d.setSources(bad), "source 1", "bary[1]");
  bad[1] = SurfacePoint::inFace(3, Eigen::Vector3d(0.5, 0.2, 0.2));
  expectError(d.setSources(bad), "source 1", "sums");
  expectError(d.moveSource(4, SurfacePoint::inFace(3, Eigen::Vector3d(0.2, 0.2, kInf))), "source 4", "bary[2]");
  expectError(d.addSource(SurfacePoint::atVertex(mesh.numVertices() + 3)), "source 5", "vertex");
  expectError(d.moveSource(5, sources[0]), "source index 5", "[0, 5)");
  expectError(d.moveSource(-1, sources[0]), "source index -1", "[0, 5)");
  expectError(d.removeSource(7), "source index 7", "[0, 5)");
  EXPECT_EQ(d.numSources(), 5);
  EXPECT_EQ(d.columns(), before);
}

// Each column keeps the bound report it was solved with, through moves, additions and removals.
TEST_F(ConstraintDistancesTest, BoundReportsFollowTheColumns) {
  ConstraintDistances d(solver);
  EXPECT_EQ(d.boundReport().vertices, 0);
  ASSERT_TRUE(d.setSources(sources).isOk());
  auto expectReports = [&](const std::vector<SurfacePoint>& expected) {
    std::vector<DistanceBoundReport> r;
    solver.distances(expected, &r);
    DistanceBoundReport sum;
    for (int i = 0; i < d.numSources(); ++i) {
      EXPECT_EQ(d.columnReport(i).vertices, r[static_cast<size_t>(i)].vertices) << i;
      EXPECT_EQ(d.columnReport(i).below_straight_line, r[static_cast<size_t>(i)].below_straight_line) << i;
      EXPECT_EQ(d.columnReport(i).above_edge_graph, r[static_cast<size_t>(i)].above_edge_graph) << i;
      sum += r[static_cast<size_t>(i)];
    }
    EXPECT_EQ(d.boundReport().vertices, sum.vertices);
    EXPECT_EQ(d.boundReport().violations(), sum.violations());
  };
  expectReports(sources);
  // A vertex source checks the other #V − 1 vertices, a face source all #V.
  EXPECT_EQ(d.columnReport(0).vertices, mesh.numVertices() - 1);
  EXPECT_EQ(d.columnReport(1).vertices, mesh.numVertices());
  std::vector<SurfacePoint> now = sources;
  ASSERT_TRUE(d.moveSource(3, SurfacePoint::atVertex(7)).isOk());
  now[3] = SurfacePoint::atVertex(7);
  expectReports(now);
  ASSERT_TRUE(d.addSource(SurfacePoint::inFace(99, Eigen::Vector3d(0.5, 0.5, 0.0))).isOk());
  now.push_back(SurfacePoint::inFace(99, Eigen::Vector3d(0.5, 0.5, 0.0)));
  expectReports(now);
  ASSERT_TRUE(d.removeSource(1).isOk());
  now.erase(now.begin() + 1);
  expectReports(now);
  // On this regular sphere the heat method needs almost no correction.
  EXPECT_EQ(d.boundReport().gross_violations, 0);
}

TEST(ConstraintDistances, DistanceSumSkipsUnreachableSources) {
  const Mesh a = makeIcosphere(1.0, 2);
  const int na = a.numVertices();
  Mesh two;
  two.positions.resize(2 * na, 3);
  two.positions.topRows(na) = a.positions;
  two.positions.bottomRows(na) = a.positions.rowwise() + Eigen::RowVector3d(3.0, 0.0, 0.0);
  two.faces.resize(2 * a.numFaces(), 3);
  two.faces.topRows(a.numFaces()) = a.faces;
  two.faces.bottomRows(a.numFaces()) = a.faces.array() + na;
  auto solver = HeatDistanceSolver::create(two.positions, two.faces);
  ASSERT_TRUE(solver.hasValue());
  ConstraintDistances d(*solver);
  for (int v = 0; v < 2 * na; ++v) EXPECT_EQ(d.distanceSum()[v], kInf) << "no sources: nothing is reached";

  ASSERT_TRUE(d.setSources({SurfacePoint::atVertex(1), SurfacePoint::atVertex(2)}).isOk());
  Eigen::VectorXd F = d.distanceSum();
  for (int v = 0; v < na; ++v) {
    EXPECT_DOUBLE_EQ(F[v], d.columns()(v, 0) + d.columns()(v, 1));
    EXPECT_EQ(F[na + v], kInf);
  }
  ASSERT_TRUE(d.addSource(SurfacePoint::atVertex(na + 4)).isOk());
  F = d.distanceSum();
  for (int v = 0; v < na; ++v) {
    EXPECT_DOUBLE_EQ(F[v], d.columns()(v, 0) + d.columns()(v, 1));  // the third source is unreachable here
    EXPECT_DOUBLE_EQ(F[na + v], d.columns()(na + v, 2));
  }
}

TEST(ConstraintDistances, OutlivesTheSolverItWasGiven) {
  const Mesh m = makeIcosphere(1.0, 2);
  std::optional<ConstraintDistances> d;
  Eigen::VectorXd expected;
  {
    auto solver = HeatDistanceSolver::create(m.positions, m.faces);
    ASSERT_TRUE(solver.hasValue());
    expected = solver->distance(SurfacePoint::atVertex(9));
    d.emplace(*solver);
  }
  ASSERT_TRUE(d->addSource(SurfacePoint::atVertex(9)).isOk());
  EXPECT_LT((d->columns().col(0) - expected).cwiseAbs().maxCoeff(), 1e-12);
}

}  // namespace
}  // namespace flexi
