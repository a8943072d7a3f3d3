#include "core/io/off_reader.h"

#include <gtest/gtest.h>

#include "core/io/mesh_reader.h"
#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::expectMessage;
using test::fixtureError;
using test::fixturePath;

TEST(OffReader, CubeRoundTrip) {
  const Mesh cube = test::makeCube();
  const Expected<Mesh> m = readOffFromMemory(test::toOff(cube), "cube.off");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, cube.positions);
  EXPECT_EQ(m->faces, cube.faces);
  EXPECT_EQ(m->source_face.size(), 0);
}

TEST(OffReader, ColoursAreIgnoredAndPolygonsTriangulated) {
  const Expected<Mesh> m = readMesh(fixturePath("colored_polygons.off"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 5);
  EXPECT_EQ(m->positions.row(4), Eigen::RowVector3d(2, 0.5, 0));
  EXPECT_EQ(m->faces, (Triangles(3, 3) << 0, 1, 2, 0, 2, 3, 1, 4, 2).finished());
  EXPECT_EQ(m->source_face, (Eigen::VectorXi(3) << 0, 0, 1).finished());
}

TEST(OffReader, NormalsAreIgnoredAndCountsMayFollowTheKeyword) {
  const Expected<Mesh> m = readMesh(fixturePath("normals.off"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, (Positions(3, 3) << 0, 0, 0, 1, 0, 0, 0, 1, 0).finished());
  EXPECT_FALSE(m->hasNormals());
  const Expected<Mesh> same_line = readMesh(fixturePath("face_index_out_of_range.off"));
  expectMessage(same_line.status(),
                "face_index_out_of_range.off:5: face vertex index 3 out of range (the file has 3 vertices)");
}

TEST(OffReader, EmptyZeroFacesAndNaNAreRejected) {
  expectMessage(readOffFromMemory("", "empty.off").status(), "empty.off: empty file");
  expectMessage(readOffFromMemory("# only a comment\n\n", "c.off").status(), "c.off: empty file");
  expectMessage(fixtureError("zero_faces.off"), "zero_faces.off:2: the file declares 0 faces");
  expectMessage(fixtureError("nan_coordinate.off"),
                "nan_coordinate.off:6: vertex coordinate 'NaN' is not a finite number");
}

TEST(OffReader, MalformedFilesNameTheLine) {
  expectMessage(fixtureError("truncated_faces.off"), "truncated_faces.off:7: the file ends after 1 of 2 faces");
  expectMessage(fixtureError("face_with_two_vertices.off"),
                "face_with_two_vertices.off:6: face needs at least 3 vertices, found 2");
  expectMessage(readOffFromMemory("PLY\n", "t.off").status(), "t.off:1: missing OFF header (found 'PLY')");
  expectMessage(readOffFromMemory("OFF\n3\n", "t.off").status(), "t.off:2: expected \"#vertices #faces [#edges]\"");
  expectMessage(readOffFromMemory("OFF\n3 1 0\n0 0 0\n1 0\n", "t.off").status(),
                "t.off:4: vertex needs 3 coordinates, found 2");
  expectMessage(readOffFromMemory("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n4 0 1 2\n", "t.off").status(),
                "t.off:6: face declares 4 vertices but lists 3");
  expectMessage(readOffFromMemory("OFF\n4 1\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n4 0 1 2 3\n", "t.off").status(),
                "t.off:7: face: polygon with 4 corners is degenerate");
  const Expected<Mesh> binary = readOffFromMemory("OFF BINARY\n", "t.off");
  EXPECT_EQ(binary.status().code(), StatusCode::kUnimplemented);
  EXPECT_EQ(readOffFromMemory("4OFF\n1 1 0\n", "t.off").status().code(), StatusCode::kUnimplemented);
}

TEST(OffReader, DeclaredCountsAreCheckedAgainstTheLimits) {
  const Expected<Mesh> m = readOffFromMemory("OFF\n999999999999 1 0\n", "huge.off");
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(), "huge.off:2: the file declares 999999999999 vertices, more than the limit of 50000000");
}

TEST(OffReader, DegenerateFacesAndUnreferencedVerticesArePreserved) {
  const Expected<Mesh> m =
      readMeshFromMemory("OFF\n5 2 0\n0 0 0\n1 0 0\n0 1 0\n1 0 0\n8 8 8\n3 0 1 2\n3 1 3 1\n", "degenerate.off");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 5);
  EXPECT_EQ(m->positions.row(4), Eigen::RowVector3d(8, 8, 8));
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 1, 3, 1).finished());
}

}  // namespace
}  // namespace flexi
