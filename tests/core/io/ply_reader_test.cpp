#include "core/io/ply_reader.h"

#include <gtest/gtest.h>

#include "core/io/mesh_reader.h"
#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::expectMessage;
using test::fixtureError;
using test::fixturePath;
using test::PlyEncoding;

// A binary PLY body assembled value by value.
struct Bytes {
  bool big_endian = false;
  std::string s;
  template <typename T>
  Bytes& put(T v) {
    char b[sizeof v];
    std::memcpy(b, &v, sizeof v);
    if (big_endian) std::reverse(b, b + sizeof v);
    s.append(b, sizeof v);
    return *this;
  }
};

TEST(PlyReader, AsciiBinaryLittleAndBigEndianGiveTheSameCube) {
  const Mesh cube = test::makeCube();
  for (PlyEncoding e : {PlyEncoding::kAscii, PlyEncoding::kBinaryLittleEndian, PlyEncoding::kBinaryBigEndian}) {
    const Expected<Mesh> m = readPlyFromMemory(test::toPly(cube, e), "cube.ply");
    ASSERT_TRUE(m.hasValue()) << m.status().toString();
    EXPECT_EQ(m->positions, cube.positions);
    EXPECT_EQ(m->faces, cube.faces);
    EXPECT_FALSE(m->hasUVs());
    EXPECT_FALSE(m->hasNormals());
  }
}

TEST(PlyReader, BigEndianBinaryWithAttributes) {
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  const std::filesystem::path dir = test::tempDir("ply_big_endian");
  test::writeFile(dir / "big_endian.ply", test::toPly(cube, PlyEncoding::kBinaryBigEndian));
  const Expected<Mesh> m = readMesh((dir / "big_endian.ply").string());
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, cube.positions);
  EXPECT_EQ(m->faces, cube.faces);
  ASSERT_TRUE(m->hasUVs());
  ASSERT_TRUE(m->hasNormals());
  EXPECT_EQ(m->face_uvs, cube.faces);
  EXPECT_EQ(m->face_normals, cube.faces);
  // s t were written as (u, 1 - v) in float.
  EXPECT_TRUE(m->uvs.isApprox(cube.uvs, 1e-7)) << m->uvs;
  EXPECT_TRUE(m->normals.isApprox(cube.normals, 1e-7));
}

TEST(PlyReader, EveryScalarTypeNameIsAccepted) {
  // One vertex property of each type (coordinates in three of them), in both naming schemes.
  const char* types[] = {"char", "uchar", "short", "ushort", "int",   "uint",   "float",   "double",
                         "int8", "uint8", "int16", "uint16", "int32", "uint32", "float32", "float64"};
  std::string header = "ply\nformat binary_little_endian 1.0\nelement vertex 3\n";
  for (int i = 0; i < 16; ++i) header += std::string("property ") + types[i] + " p" + std::to_string(i) + "\n";
  header += "property int16 x\nproperty uint32 y\nproperty float64 z\n";
  header += "element face 1\nproperty list int32 uint16 vertex_indices\nend_header\n";
  Bytes body;
  for (int v = 0; v < 3; ++v) {
    body.put<int8_t>(-1).put<uint8_t>(2).put<int16_t>(-3).put<uint16_t>(4).put<int32_t>(-5).put<uint32_t>(6);
    body.put<float>(7.5f).put<double>(8.5).put<int8_t>(1).put<uint8_t>(1).put<int16_t>(1).put<uint16_t>(1);
    body.put<int32_t>(1).put<uint32_t>(1).put<float>(1).put<double>(1);
    body.put<int16_t>(static_cast<int16_t>(-v)).put<uint32_t>(static_cast<uint32_t>(10 * v)).put<double>(0.25 * v);
  }
  body.put<int32_t>(3).put<uint16_t>(0).put<uint16_t>(1).put<uint16_t>(2);
  const Expected<Mesh> m = readPlyFromMemory(header + body.s, "types.ply");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, (Positions(3, 3) << 0, 0, 0, -1, 10, 0.25, -2, 20, 0.5).finished());
  EXPECT_EQ(m->faces, (Triangles(1, 3) << 0, 1, 2).finished());
}

TEST(PlyReader, PolygonsUnknownPropertiesAndExtraElements) {
  const Expected<Mesh> m = readMesh(fixturePath("quad_with_uvs_and_normals.ply"));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 4);
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 0, 2, 3).finished());
  EXPECT_EQ(m->source_face, (Eigen::VectorXi(2) << 0, 0).finished());
  ASSERT_TRUE(m->hasUVs());
  EXPECT_EQ(m->uvs.row(0), Eigen::RowVector2d(0, 1));
  EXPECT_EQ(m->uvs.row(3), Eigen::RowVector2d(0.25, 0.25));
  ASSERT_TRUE(m->hasNormals());
  EXPECT_EQ(m->normals.row(2), Eigen::RowVector3d(0, 0, 1));
}

TEST(PlyReader, FacesMayComeBeforeVertices) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement face 1\nproperty list uchar int vertex_indices\n"
      "element vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
      "4 0 1 2 3\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n";
  const Expected<Mesh> m = readPlyFromMemory(ply, "order.ply");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 0, 2, 3).finished());
}

TEST(PlyReader, AbsurdCountsAreRejectedBeforeAllocating) {
  const Status s = fixtureError("absurd_vertex_count.ply");
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted);
  expectMessage(s, "absurd_vertex_count.ply: the header declares 999999999999 vertices, more than the limit");

  // Within the limits, but more faces than the bytes after the header can hold.
  std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 90000000\nproperty list uchar int vertex_indices\nend_header\n";
  const Expected<Mesh> m = readPlyFromMemory(header + std::string(36 + 13, '\0'), "absurd_face_count.ply");
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kParseError);
  expectMessage(m.status(),
                "absurd_face_count.ply: the header declares 90000000 'face' elements, needing at least 13 bytes each, "
                "but only 49 bytes follow the header");

  MeshReadOptions options;
  options.max_faces = 10;
  const Expected<Mesh> limited =
      readPlyFromMemory(test::toPly(test::makeCube(), PlyEncoding::kAscii), "cube.ply", options);
  ASSERT_FALSE(limited.hasValue());
  expectMessage(limited.status(), "cube.ply: the header declares 12 faces, more than the limit of 10");
}

TEST(PlyReader, TruncatedBinaryReportsTheByteOffset) {
  const std::string full = test::toPly(test::makeCube(), PlyEncoding::kBinaryLittleEndian);
  const size_t header = full.find("end_header\n") + 11;
  // The vertex element takes 8 * 26 bytes; cut inside face 5 (each face is 13 bytes).
  const size_t cut = header + 8 * 26 + 5 * 13 + 6;
  const std::filesystem::path dir = test::tempDir("ply_truncated");
  test::writeFile(dir / "truncated_binary.ply", full.substr(0, cut));
  const Expected<Mesh> m = readMesh((dir / "truncated_binary.ply").string());
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kParseError);
  // The size check of the header catches it first: 12 faces cannot fit.
  expectMessage(m.status(), "truncated_binary.ply: the header declares 12 'face' elements");

  // A header that fits but a body cut short: the unknown trailing element is missing.
  const size_t short_cut = full.size() - 3;
  const Expected<Mesh> t = readPlyFromMemory(full.substr(0, short_cut), "truncated_binary.ply");
  ASSERT_FALSE(t.hasValue());
  expectMessage(t.status(), "truncated_binary.ply: unexpected end of data in note 0 of 1 (byte offset " +
                                std::to_string(short_cut - 2) + ")");

  // Cut inside a face list: the header check passes because the trailing element is counted
  // with zero list items.
  std::string two =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";
  const size_t body = two.size();
  Bytes b;
  for (int i = 0; i < 9; ++i) b.put<float>(static_cast<float>(i));
  b.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  b.put<uint8_t>(4).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);  // a quad missing its last index
  const Expected<Mesh> f = readPlyFromMemory(two + b.s, "truncated_binary.ply");
  ASSERT_FALSE(f.hasValue());
  expectMessage(f.status(), "truncated_binary.ply: unexpected end of data in face 1 of 2 (byte offset " +
                                std::to_string(body + b.s.size()) + ")");
}

TEST(PlyReader, HugeListCountsEndInAnErrorNotAnAllocation) {
  std::string ply =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uint int vertex_indices\n"
      "element extra 1\nproperty list uint double values\nend_header\n";
  Bytes b;
  for (int i = 0; i < 9; ++i) b.put<float>(static_cast<float>(i));
  b.put<uint32_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  b.put<uint32_t>(4294967295u);
  const Expected<Mesh> m = readPlyFromMemory(ply + b.s, "huge_list.ply");
  ASSERT_FALSE(m.hasValue());
  expectMessage(m.status(), "huge_list.ply: unexpected end of data in extra 0 of 1");
  MeshReadOptions options;
  options.max_polygon_corners = 100;
  Bytes f;
  for (int i = 0; i < 9; ++i) f.put<float>(static_cast<float>(i));
  f.put<uint32_t>(4294967295u).s += std::string(16, '\0');
  const Expected<Mesh> big = readPlyFromMemory(ply + f.s, "huge_face.ply", options);
  EXPECT_EQ(big.status().code(), StatusCode::kResourceExhausted);
  expectMessage(big.status(), "huge_face.ply: face 0 has 4294967295 vertices, more than the limit of 100");
}

TEST(PlyReader, TruncatedAsciiReportsTheLine) {
  expectMessage(fixtureError("truncated_ascii.ply"), "truncated_ascii.ply:12: unexpected end of data in vertex 2 of 3");
}

TEST(PlyReader, BadFacesNameTheFaceIndex) {
  expectMessage(fixtureError("face_with_two_vertices.ply"), "face 1 has 2 vertices; a face needs at least 3");
  for (int count : {0, 1, 2}) {
    std::string ply =
        "ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";
    Bytes b;
    b.big_endian = true;
    for (int i = 0; i < 9; ++i) b.put<float>(static_cast<float>(i));
    b.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
    b.put<uint8_t>(static_cast<uint8_t>(count));
    for (int k = 0; k < count; ++k) b.put<int32_t>(k);
    b.s += std::string(12, '\0');
    const Expected<Mesh> m = readPlyFromMemory(ply + b.s, "short_face.ply");
    ASSERT_FALSE(m.hasValue());
    expectMessage(m.status(),
                  "short_face.ply: face 1 has " + std::to_string(count) + " vertices; a face needs at least 3");
  }
  expectMessage(fixtureError("face_index_out_of_range.ply"),
                "face_index_out_of_range.ply:14: face 1: vertex index 3 out of range (the file has 3 vertices)");
}

TEST(PlyReader, EmptyZeroFacesPointCloudAndNaNAreRejected) {
  expectMessage(readPlyFromMemory("", "empty.ply").status(), "empty.ply: empty file");
  expectMessage(fixtureError("zero_faces.ply"), "zero_faces.ply: the header declares 0 faces");
  expectMessage(fixtureError("point_cloud.ply"), "point_cloud.ply: the header declares no 'face' element");
  expectMessage(fixtureError("nan_coordinate.ply"), "nan_coordinate.ply: vertex 2 has a non-finite coordinate");
  Bytes b;
  b.put<float>(0).put<float>(0).put<float>(0).put<float>(1).put<float>(0).put<float>(0);
  b.put<float>(0).put<float>(std::numeric_limits<float>::infinity()).put<float>(0);
  b.put<uint8_t>(3).put<int32_t>(0).put<int32_t>(1).put<int32_t>(2);
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
      "property float y\nproperty float z\nelement face 1\n"
      "property list uchar int vertex_indices\nend_header\n";
  expectMessage(readPlyFromMemory(header + b.s, "inf.ply").status(), "inf.ply: vertex 2 has a non-finite coordinate");
}

TEST(PlyReader, HeaderErrorsNameTheLine) {
  expectMessage(fixtureError("unknown_property_type.ply"),
                "unknown_property_type.ply:4: unknown property type 'float17'");
  expectMessage(readPlyFromMemory("ply\nformat ascii 1.0\nelement vertex 3\n", "t.ply").status(),
                "t.ply:4: the header has no end_header line");
  expectMessage(readPlyFromMemory("plyx\n", "t.ply").status(), "t.ply:1: not a PLY file");
  expectMessage(readPlyFromMemory("ply\nformat ascii 2.0\nend_header\n", "t.ply").status(),
                "t.ply:2: unsupported format version '2.0'");
  expectMessage(
      readPlyFromMemory("ply\nformat ascii 1.0\nelement vertex 1\nproperty list float int x\nend_header\n", "t.ply")
          .status(),
      "t.ply:4: list count type 'float' is not an integer type");
  expectMessage(readPlyFromMemory("ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\n"
                                  "element face 1\nproperty list uchar int vertex_indices\nend_header\n",
                                  "t.ply")
                    .status(),
                "t.ply: element 'vertex' has no scalar property 'x'");
}

TEST(PlyReader, DegenerateFacesAndUnreferencedVerticesArePreserved) {
  const std::string ply =
      "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\n"
      "element face 2\nproperty list uchar int vertex_indices\nend_header\n"
      "0 0 0\n1 0 0\n0 1 0\n1 0 0\n7 7 7\n3 0 1 2\n3 0 3 3\n";
  const Expected<Mesh> m = readMeshFromMemory(ply, "degenerate.ply");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 5);
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 0, 3, 3).finished());
}

}  // namespace
}  // namespace flexi
