#include "core/io/obj_reader.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "core/io/mesh_reader.h"
#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::expectMessage;
using test::fixtureError;
using test::fixturePath;

// The error of reading fixture `name`, which must fail.
TEST(ObjReader, FaceIndexOutOfRangeNamesFileAndLine) {
  const Status s = fixtureError("face_index_out_of_range.obj");
  EXPECT_EQ(s.code(), StatusCode::kParseError);
  expectMessage(s, "face_index_out_of_range.obj:7: face index 5 out of range (file has 4 vertices so far)");
}

TEST(ObjReader, NonFiniteCoordinatesAreRejected) {
  expectMessage(fixtureError("nan_coordinate.obj"),
                "nan_coordinate.obj:2: vertex coordinate 'nan' is not a finite number");
  expectMessage(fixtureError("inf_coordinate.obj"),
                "inf_coordinate.obj:3: vertex coordinate '1e999' is not a finite number");
  expectMessage(readObjFromMemory("vt 0 inf\n", "t.obj").status(),
                "t.obj:1: texture coordinate 'inf' is not a finite number");
  expectMessage(readObjFromMemory("v 0 0 0\nvn -nan 0 1\n", "t.obj").status(),
                "t.obj:2: normal component '-nan' is not a finite number");
}

TEST(ObjReader, MalformedNumbersAndStatementsAreRejected) {
  expectMessage(fixtureError("bad_number.obj"), "bad_number.obj:2: vertex coordinate '0x1' is not a number");
  expectMessage(readObjFromMemory("v 1 2\n", "t.obj").status(), "t.obj:1: vertex needs 3 coordinates, found 2");
  expectMessage(readObjFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 x\n", "t.obj").status(),
                "t.obj:4: face corner 'x' is not a valid vertex reference");
  expectMessage(readObjFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3/1/1/1\n", "t.obj").status(),
                "t.obj:4: texture coordinate index 1 out of range (file has 0 texture coordinates so far)");
  expectMessage(readObjFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1 2 3/1/1\n", "t.obj").status(),
                "t.obj:5: normal index 1 out of range (file has 0 normals so far)");
}

TEST(ObjReader, IndexZeroAndShortFacesAreRejected) {
  expectMessage(fixtureError("face_index_zero.obj"),
                "face_index_zero.obj:4: face index 0 is invalid (OBJ indices start at 1)");
  expectMessage(fixtureError("face_with_two_vertices.obj"),
                "face_with_two_vertices.obj:5: face needs at least 3 vertices, found 2");
  expectMessage(readObjFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n", "t.obj").status(),
                "t.obj:4: face index -4 out of range (file has 3 vertices so far)");
}

TEST(ObjReader, EmptyInputAndZeroFacesAreRejected) {
  expectMessage(readObjFromMemory("", "empty.obj").status(), "empty.obj: no faces (the file has 0 vertices)");
  expectMessage(fixtureError("zero_faces.obj"), "zero_faces.obj: no faces (the file has 3 vertices)");
}

TEST(ObjReader, CollinearAndSelfIntersectingPolygonsNameTheLine) {
  expectMessage(fixtureError("collinear_polygon.obj"),
                "collinear_polygon.obj:8: face: polygon with 4 corners is degenerate: its corners are collinear");
  expectMessage(fixtureError("self_intersecting_polygon.obj"),
                "self_intersecting_polygon.obj:6: face: polygon with 4 corners is self-intersecting");
}

TEST(ObjReader, NegativeIndicesAreRelativeToTheEndSoFar) {
  const Expected<Mesh> m = readMesh(fixturePath("negative_indices.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 0, 2, 3).finished());
  EXPECT_EQ(m->face_uvs, (Triangles(2, 3) << 0, 1, 2, 0, 2, 3).finished());
  EXPECT_EQ(m->face_normals, (Triangles(2, 3) << 0, 0, 0, 0, 0, 0).finished());
  EXPECT_EQ(m->source_face.size(), 0) << "all faces are triangles";
}

TEST(ObjReader, QuadAndPentagonAreFanTriangulatedWithSourceFaces) {
  const Expected<Mesh> m = readMesh(fixturePath("quad_and_pentagon.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 7);
  EXPECT_EQ(m->faces, (Triangles(5, 3) << 0, 1, 2, 0, 2, 3, 1, 4, 5, 1, 5, 6, 1, 6, 2).finished());
  EXPECT_EQ(m->source_face, (Eigen::VectorXi(5) << 0, 0, 1, 1, 1).finished());
}

TEST(ObjReader, NonConvexPolygonIsEarClipped) {
  const Expected<Mesh> m = readMesh(fixturePath("nonconvex_polygon.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_EQ(m->numFaces(), 4);
  double area = 0;
  for (int32_t f = 0; f < 4; ++f) {
    const Eigen::Vector3d a = m->positions.row(m->faces(f, 0)), b = m->positions.row(m->faces(f, 1)),
                          c = m->positions.row(m->faces(f, 2));
    const double signed_area = 0.5 * (b - a).cross(c - a).z();
    EXPECT_GT(signed_area, 0) << "triangle " << f << " is inverted or degenerate";
    area += signed_area;
    const Eigen::Vector3d centroid = (a + b + c) / 3;
    EXPECT_FALSE(centroid.x() > 1 && centroid.y() > 1) << "triangle " << f << " covers the notch";
  }
  EXPECT_DOUBLE_EQ(area, 3.0);
  EXPECT_EQ(m->source_face, Eigen::VectorXi::Zero(4));
}

TEST(ObjReader, DegenerateFacesAndDuplicateOrUnreferencedVerticesArePreserved) {
  const Expected<Mesh> m = readMesh(fixturePath("degenerate_and_unreferenced.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 6);
  EXPECT_EQ(m->positions.row(3), Eigen::RowVector3d(1, 0, 0));
  EXPECT_EQ(m->positions.row(4), Eigen::RowVector3d(9, 9, 9));
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 0, 3, 5).finished());
}

TEST(ObjReader, TextureCoordinatesAreFlippedAndMapKdIsResolved) {
  const Expected<Mesh> m = readMesh(fixturePath("textured_quad.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_EQ(m->uvs.rows(), 4);
  EXPECT_EQ(m->uvs.row(0), Eigen::RowVector2d(0, 1));
  EXPECT_EQ(m->uvs.row(2), Eigen::RowVector2d(1, 0));
  EXPECT_EQ(m->uvs.row(3), Eigen::RowVector2d(0.25, 0.25));
  EXPECT_EQ(m->face_uvs, (Triangles(2, 3) << 0, 1, 2, 0, 2, 3).finished());
  EXPECT_TRUE(m->hasNormals());
  EXPECT_EQ(m->normals.rows(), 1);
  // The material named by usemtl wins over the library's first map_Kd; options are skipped and
  // the file name may contain a space.
  EXPECT_EQ(m->texture_path, fixturePath("textures/checker board.png"));
}

TEST(ObjReader, MissingMaterialLibraryIsNotAnError) {
  const Expected<Mesh> m = readMesh(fixturePath("missing_mtl.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->texture_path, "");
}

TEST(ObjReader, InMemoryInputReadsNoMaterialLibrary) {
  const Expected<Mesh> m = readObjFromMemory(test::readFileBytes(fixturePath("textured_quad.obj")), "upload.obj");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->texture_path, "");
}

TEST(ObjReader, FacesWithoutTexCoordsShareAnExtraZeroUV) {
  const Expected<Mesh> m = readMesh(fixturePath("mixed_uv_faces.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_EQ(m->uvs.rows(), 4);
  EXPECT_EQ(m->uvs.row(3), Eigen::RowVector2d(0, 0));
  EXPECT_EQ(m->face_uvs, (Triangles(2, 3) << 0, 1, 2, 3, 3, 3).finished());
  EXPECT_FALSE(m->hasNormals());
}

TEST(ObjReader, NormalsAreDroppedUnlessEveryCornerHasOne) {
  const Expected<Mesh> m =
      readObjFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\nf 1 3 2\n", "t.obj");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->normals.rows(), 0);
  EXPECT_EQ(m->face_normals.rows(), 0);
  EXPECT_EQ(m->face_uvs.rows(), 0);
}

TEST(ObjReader, LineContinuationJoinsLinesAndKeepsNumbering) {
  const Expected<Mesh> m = readMesh(fixturePath("line_continuation.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 4);
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 1, 3, 2).finished());
  // Errors after a continuation still report the physical line.
  expectMessage(readObjFromMemory("v 0 \\\n0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n", "t.obj").status(), "t.obj:4:");
}

TEST(ObjReader, IgnoredStatementsAndTrailingValues) {
  const Expected<Mesh> m = readMesh(fixturePath("ignored_statements.obj"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 3);
  EXPECT_EQ(m->numFaces(), 1);
  EXPECT_EQ(m->positions.row(1), Eigen::RowVector3d(1, 0, 0));
}

TEST(ObjReader, CrLfLineEndingsAndExactCoordinates) {
  const Expected<Mesh> m =
      readObjFromMemory("v 0.1 -2.5e-3 +7\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\nv 0 0 nan\r\n", "crlf.obj");
  ASSERT_FALSE(m.hasValue());
  expectMessage(m.status(), "crlf.obj:5: vertex coordinate 'nan'");
  const Expected<Mesh> ok = readObjFromMemory("v 0.1 -2.5e-3 +7\r\nv 1 0 0\r\nv 0 1 0\r\nf 1 2 3\r\n", "crlf.obj");
  ASSERT_TRUE(ok.hasValue()) << ok.status().toString();
  EXPECT_EQ(ok->positions.row(0), Eigen::RowVector3d(0.1, -2.5e-3, 7));
}

TEST(ObjReader, LimitsAreEnforced) {
  MeshReadOptions options;
  options.max_vertices = 2;
  const Expected<Mesh> m = readObjFromMemory("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "t.obj", options);
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(), "t.obj:3: more than 2 vertices");
  options = {};
  options.max_faces = 1;
  const Expected<Mesh> q = readObjFromMemory("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", "t.obj", options);
  ASSERT_FALSE(q.hasValue());
  EXPECT_EQ(q.status().code(), StatusCode::kResourceExhausted);
  expectMessage(q.status(), "t.obj:5: more than 1 triangles");
  options = {};
  options.max_polygon_corners = 4;
  const Expected<Mesh> p =
      readObjFromMemory("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 2 0\nf 1 2 3 4 5\n", "t.obj", options);
  EXPECT_EQ(p.status().code(), StatusCode::kResourceExhausted);
  expectMessage(p.status(), "t.obj:6: face has more than 4 vertices (MeshReadOptions::max_polygon_corners)");
}

}  // namespace
}  // namespace flexi
