#include "core/mesh/weld.h"

#include <gtest/gtest.h>

#include "core/mesh/primitives.h"
#include "core/mesh/topology.h"

namespace flexi {
namespace {

TEST(Weld, CylinderSeamVerticesBecomeOne) {
  const Mesh m = makeCylinder(1.0, 2.0, 16, 4, /*capped=*/false);
  ASSERT_EQ(m.numVertices(), 17 * 5);
  const WeldedMesh w = weldByPosition(m);
  EXPECT_EQ(w.numVertices(), 16 * 5);
  EXPECT_EQ(w.numFaces(), m.numFaces());
  // Seam column i = 16 maps onto column 0 of the same stack.
  for (int j = 0; j <= 4; ++j)
    EXPECT_EQ(w.weldedOf(InputVertex{j * 17 + 16}), w.weldedOf(InputVertex{j * 17 + 0}));
  // Representatives round-trip.
  for (int32_t v = 0; v < w.numVertices(); ++v) EXPECT_EQ(w.weldedOf(w.firstInputOf(WeldedVertex{v})), WeldedVertex{v});
}

TEST(Weld, NegativeZeroEqualsZero) {
  Mesh m;
  m.positions.resize(4, 3);
  m.positions << 0.0, 0.0, 0.0, 1, 0, 0, 0, 1, 0, -0.0, 0.0, -0.0;
  m.faces.resize(1, 3);
  m.faces << 3, 1, 2;
  const WeldedMesh w = weldByPosition(m);
  EXPECT_EQ(w.numVertices(), 3);
  EXPECT_EQ(w.weldedOf(InputVertex{3}), w.weldedOf(InputVertex{0}));
}

TEST(Topology, ComponentsAndUnreferencedVertices) {
  Mesh a = makeIcosphere(1.0, 1);
  const int32_t na = a.numVertices();
  Mesh two;
  two.positions.resize(2 * na + 1, 3);
  two.positions.topRows(na) = a.positions;
  two.positions.middleRows(na, na) = a.positions.array() + 5.0;
  two.positions.row(2 * na) << 100, 100, 100;  // unreferenced
  two.faces.resize(2 * a.numFaces(), 3);
  two.faces.topRows(a.numFaces()) = a.faces;
  two.faces.bottomRows(a.numFaces()) = a.faces.array() + na;
  const Components c = connectedComponents(vertexAdjacency(two.numVertices(), two.faces));
  EXPECT_EQ(c.count, 3);
  EXPECT_EQ(c.label[0], 0);
  EXPECT_EQ(c.label[na], 1);
  EXPECT_EQ(c.label[2 * na], 2);
}

TEST(Primitives, IcosphereCounts) {
  const Mesh m = makeIcosphere(2.0, 3);
  EXPECT_EQ(m.numFaces(), 20 * 64);
  EXPECT_EQ(m.numVertices(), 10 * 64 + 2);
  for (int32_t v = 0; v < m.numVertices(); ++v) EXPECT_NEAR(m.positions.row(v).norm(), 2.0, 1e-12);
  EXPECT_TRUE(validateMesh(m).isOk());
}

}  // namespace
}  // namespace flexi
