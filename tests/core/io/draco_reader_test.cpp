#include "core/io/draco_reader.h"

#include <draco/point_cloud/point_cloud.h>
#include <gtest/gtest.h>

#include "core/io/mesh_reader.h"
#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::expectMessage;
TEST(DracoReader, CubeKeepsPointAndFaceOrder) {
  const Mesh cube = test::makeCube();
  const std::filesystem::path dir = test::tempDir("draco_cube");
  test::writeFile(dir / "cube.drc", test::toDrc(cube));
  const Expected<Mesh> m = readMesh((dir / "cube.drc").string());
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, cube.positions);
  EXPECT_EQ(m->faces, cube.faces);
  EXPECT_FALSE(m->hasUVs());
  EXPECT_FALSE(m->hasNormals());
}

TEST(DracoReader, TexCoordsAreFlippedAndNormalsKept) {
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  const Expected<Mesh> m = readDracoFromMemory(test::toDrc(cube), "cube.drc");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_TRUE(m->hasUVs());
  ASSERT_TRUE(m->hasNormals());
  EXPECT_EQ(m->face_uvs, cube.faces);
  EXPECT_EQ(m->face_normals, cube.faces);
  EXPECT_TRUE(m->uvs.isApprox(cube.uvs, 1e-7)) << m->uvs;
  EXPECT_TRUE(m->normals.isApprox(cube.normals, 1e-7));

  // Unflipped (as inside glTF), and selected by unique id.
  DracoAttributeIds ids;
  ids.position = 0;
  ids.texcoord = 1;
  ids.normal = 2;
  const Expected<Mesh> raw = readDracoFromMemory(test::toDrc(cube), "cube.drc", {}, ids, /*flip_v=*/false);
  ASSERT_TRUE(raw.hasValue()) << raw.status().toString();
  EXPECT_NEAR(raw->uvs(7, 1), 1.0 - cube.uvs(7, 1), 1e-7);
  ids.normal = 7;
  expectMessage(readDracoFromMemory(test::toDrc(cube), "cube.drc", {}, ids).status(),
                "cube.drc: the Draco mesh has no NORMAL attribute with id 7");
}

TEST(DracoReader, PointCloudIsRejected) {
  draco::PointCloud pc;
  pc.set_num_points(3);
  draco::GeometryAttribute ga;
  ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, 12, 0);
  const int id = pc.AddAttribute(ga, true, 3);
  for (uint32_t i = 0; i < 3; ++i) {
    const float p[3] = {static_cast<float>(i), 0, 0};
    pc.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(i), p);
  }
  draco::Encoder encoder;
  draco::EncoderBuffer buffer;
  ASSERT_TRUE(encoder.EncodePointCloudToBuffer(pc, &buffer).ok());
  const Expected<Mesh> m = readMeshFromMemory(std::string_view(buffer.data(), buffer.size()), "points.drc");
  ASSERT_FALSE(m.hasValue());
  expectMessage(m.status(), "points.drc: the Draco data is a point cloud, not a mesh");
}

TEST(DracoReader, EmptyGarbageAndTruncatedInputAreRejected) {
  expectMessage(readDracoFromMemory("", "empty.drc").status(), "empty.drc: empty Draco data");
  expectMessage(readMeshFromMemory("DRACO\x02\x02garbage", "garbage.drc").status(), "garbage.drc:");
  const std::string full = test::toDrc(test::makeCube());
  const Expected<Mesh> m = readMeshFromMemory(std::string_view(full).substr(0, full.size() / 2), "half.drc");
  ASSERT_FALSE(m.hasValue());
  expectMessage(m.status(), "half.drc: Draco decoding failed");
}

TEST(DracoReader, NonFiniteCoordinatesAreRejectedByValidation) {
  Mesh cube = test::makeCube();
  cube.positions(5, 1) = std::numeric_limits<double>::quiet_NaN();
  const Expected<Mesh> m = readMeshFromMemory(test::toDrc(cube), "nan.drc");
  ASSERT_FALSE(m.hasValue());
  expectMessage(m.status(), "nan.drc: vertex 5 has a non-finite coordinate");
}

TEST(DracoReader, DegenerateFacesAndUnreferencedPointsArePreserved) {
  Mesh m;
  m.positions.resize(5, 3);
  m.positions << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 0, 0, 4, 4, 4;
  m.faces.resize(2, 3);
  m.faces << 0, 1, 2, 0, 3, 3;
  const Expected<Mesh> r = readMeshFromMemory(test::toDrc(m), "degenerate.drc");
  ASSERT_TRUE(r.hasValue()) << r.status().toString();
  EXPECT_EQ(r->positions, m.positions);
  EXPECT_EQ(r->faces, m.faces);
}

TEST(DracoReader, VertexLimitIsEnforced) {
  MeshReadOptions options;
  options.max_vertices = 7;
  const Expected<Mesh> m = readDracoFromMemory(test::toDrc(test::makeCube()), "cube.drc", options);
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(), "cube.drc: 8 vertices, more than the limit of 7");
}

}  // namespace
}  // namespace flexi
