#include "core/export/vertex_split.h"

#include <gtest/gtest.h>

#include "core/mesh/primitives.h"
#include "tests/core/export/export_test_util.h"

namespace flexi {
namespace {

TEST(VertexSplit, SplitsOnlyWhereCornerIndicesDifferInOrderOfFirstUse) {
  // Two triangles sharing the edge (1, 2); corner (f1, 2) uses another UV for position 1.
  Triangles faces(2, 3), face_uvs(2, 3);
  faces << 3, 1, 2, 2, 1, 0;
  face_uvs << 0, 1, 2, 2, 4, 3;
  const VertexSplit split = splitVertices(faces, /*num_positions=*/5, face_uvs);
  EXPECT_EQ(split.position, (std::vector<int32_t>{3, 1, 2, 1, 0}));  // position 4 is unreferenced
  EXPECT_EQ(split.uv, (std::vector<int32_t>{0, 1, 2, 4, 3}));
  EXPECT_TRUE(split.normal.empty());
  Triangles expected(2, 3);
  expected << 0, 1, 2, 2, 3, 4;
  EXPECT_EQ(split.faces, expected);
}

TEST(VertexSplit, NormalIndicesSplitToo) {
  Triangles faces(2, 3), face_uvs(2, 3), face_normals(2, 3);
  faces << 0, 1, 2, 2, 1, 3;
  face_uvs << 0, 1, 2, 2, 1, 3;      // UVs agree along the shared edge
  face_normals << 0, 0, 0, 1, 1, 1;  // flat normals do not
  const VertexSplit split = splitVertices(faces, 4, face_uvs, &face_normals);
  EXPECT_EQ(split.numVertices(), 6);
  EXPECT_EQ(split.normal, (std::vector<int32_t>{0, 0, 0, 1, 1, 1}));
  EXPECT_EQ(splitVertices(faces, 4, face_uvs).numVertices(), 4);  // without normals: no split
}

TEST(VertexSplit, CountEqualsDistinctPairsAndEveryCornerKeepsItsAttributes) {
  const Mesh sphere = makeUVSphere(1.0, 12, 16);
  const VertexSplit split = splitVertices(sphere.faces, sphere.numVertices(), sphere.face_uvs);
  EXPECT_EQ(static_cast<size_t>(split.numVertices()), test::distinctCorners(sphere.faces, sphere.face_uvs));
  EXPECT_GT(split.numVertices(), sphere.numVertices());  // seam and poles split
  for (Eigen::Index f = 0; f < sphere.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const size_t s = static_cast<size_t>(split.faces(f, k));
      EXPECT_EQ(split.position[s], sphere.faces(f, k));
      EXPECT_EQ(split.uv[s], sphere.face_uvs(f, k));
    }
}

TEST(VertexSplit, MismatchedTablesAreABug) {
  Triangles faces(1, 3), face_uvs(2, 3);
  faces << 0, 1, 2;
  face_uvs.setZero();
  EXPECT_THROW(splitVertices(faces, 3, face_uvs), InvariantError);
  face_uvs.resize(1, 3);
  face_uvs << 0, 0, 0;
  EXPECT_THROW(splitVertices(faces, 2, face_uvs), InvariantError);  // position 2 out of range
}

}  // namespace
}  // namespace flexi
