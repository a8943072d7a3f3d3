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

// ---------------------------------------------------------------------------------------------
// Counts declared before the data: Draco allocates from them before reading what they describe,
// so they are read and checked first (see readDeclaredCounts in draco_reader.cpp).

TEST(DracoReader, LyingEdgebreakerCountsAreRefusedBeforeDracoAllocates) {
  // 58 bytes claiming 90 million faces (under max_faces): the corner table Draco sized from the
  // claim took 2.2 GB and 1.5 s; 1.4 billion faces took more than 13 GB. Run under a 1 GB cap.
  auto readCapped = [](const std::string& bytes) {
    const test::CappedRun r = test::runWithMemoryCap([&] { return readMeshFromMemory(bytes, "bomb.drc").status(); });
    EXPECT_TRUE(r.exited) << r.how;
    return r.status();
  };
  Status s = readCapped(test::dracoEdgebreakerClaiming(45000000, 90000000));
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted) << s.message();
  expectMessage(s, "bomb.drc: the Draco header declares 90000000 faces in 32 bytes of data, more than 256 per byte");
  s = readCapped(test::dracoEdgebreakerClaiming(1000000000, 1400000000));
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted) << s.message();
  expectMessage(s,
                "bomb.drc: 1000000000 vertices, more than the limit of 50000000 (MeshReadOptions::max_vertices), "
                "declared in the Draco header");
  // Within the ratio, Draco runs and finds the data missing.
  s = readCapped(test::dracoEdgebreakerClaiming(3, 1));
  EXPECT_EQ(s.code(), StatusCode::kParseError) << s.message();
  expectMessage(s, "bomb.drc: ");
  // Cut inside the counts.
  const std::string cut = test::dracoEdgebreakerClaiming(45000000, 90000000).substr(0, 15);
  expectMessage(readMeshFromMemory(cut, "cut.drc").status(),
                "cut.drc: Draco decoding failed: the header or the connectivity counts are truncated or invalid");
}

TEST(DracoReader, FaceLimitIsCheckedOnTheDeclaredCounts) {
  MeshReadOptions options;
  options.max_faces = 11;
  const std::string drc = test::toDrcWith(test::makeCube(), draco::MESH_EDGEBREAKER_ENCODING);
  const Expected<Mesh> m = readDracoFromMemory(drc, "cube.drc", options);
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(),
                "cube.drc: 12 faces, more than the limit of 11 (MeshReadOptions::max_faces), declared in "
                "the Draco header");
}

TEST(DracoReader, EveryEncodingStillDecodesAfterTheCountCheck) {
  // Standard and valence edgebreaker, sequential, and metadata before the counts: the pre-check
  // must read each the way Draco does.
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  struct Case {
    const char* what;
    draco::MeshEncoderMethod method;
    int traversal;
    bool metadata;
  };
  constexpr int kStandard = draco::MESH_EDGEBREAKER_STANDARD_ENCODING;
  constexpr int kValence = draco::MESH_EDGEBREAKER_VALENCE_ENCODING;
  for (const Case& c : {Case{"edgebreaker standard", draco::MESH_EDGEBREAKER_ENCODING, kStandard, false},
                        Case{"edgebreaker valence", draco::MESH_EDGEBREAKER_ENCODING, kValence, false},
                        Case{"edgebreaker with metadata", draco::MESH_EDGEBREAKER_ENCODING, kValence, true},
                        Case{"sequential with metadata", draco::MESH_SEQUENTIAL_ENCODING, -1, true}}) {
    SCOPED_TRACE(c.what);
    const std::string drc = test::toDrcWith(cube, c.method, c.traversal, c.metadata);
    ASSERT_GT(drc.size(), 11u);
    EXPECT_EQ(drc[8], c.method == draco::MESH_EDGEBREAKER_ENCODING ? 1 : 0);
    EXPECT_EQ((static_cast<uint8_t>(drc[10]) & 0x80) != 0, c.metadata);  // flags, big byte of a little-endian uint16
    if (c.method == draco::MESH_EDGEBREAKER_ENCODING && !c.metadata) {   // the traversal follows the header
      EXPECT_EQ(drc[11], c.traversal);
    }
    const Expected<Mesh> m = readDracoFromMemory(drc, "cube.drc");
    ASSERT_TRUE(m.hasValue()) << m.status().toString();
    EXPECT_EQ(m->numVertices(), 8);
    EXPECT_EQ(m->numFaces(), 12);
    EXPECT_TRUE(m->hasUVs());
    EXPECT_TRUE(m->hasNormals());
  }
}

}  // namespace
}  // namespace flexi
