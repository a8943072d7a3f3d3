#include "core/export/textured_obj_writer.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <random>

#include "core/mesh/smooth_normals.h"
#include "core/io/mesh_reader.h"
#include "core/mesh/primitives.h"
#include "tests/core/export/export_test_util.h"

namespace flexi {
namespace {

using test::encodeTestImage;
using test::readBytes;
using test::TempDir;

const EncodedImage& png() {
  static const EncodedImage image = encodeTestImage("image/png");
  return image;
}

// A welded cylinder whose coordinates have no short decimal form: shortest printing must still
// round-trip every bit.
Mesh noisyCylinder() {
  Mesh mesh = test::weldedCylinder(16, 4);
  std::mt19937 random(7);
  std::uniform_real_distribution<double> noise(-1e-3, 1e-3);
  for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v)
    for (int k = 0; k < 3; ++k)
      mesh.positions(v, k) = mesh.positions(v, k) * 1.1 + noise(random) + (k == 0 ? 4096.3 : 0.0);
  return mesh;
}

TEST(TexturedObjWriter, RoundTripKeepsPositionsUvsFacesAndReferencesTheTexture) {
  const TempDir dir("round_trip");
  const Mesh mesh = noisyCylinder();
  // Dyadic UVs (i / 16, j / 4): 1 - v is exact, so the UVs come back bit for bit.
  const std::string obj = (dir.path() / "model.obj").string();
  const Status written = writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(written.isOk()) << written.toString();

  ASSERT_TRUE(std::filesystem::exists(dir.path() / "model.mtl"));
  ASSERT_TRUE(std::filesystem::exists(dir.path() / "model.png"));
  const std::string texture = readBytes(dir.path() / "model.png");
  EXPECT_TRUE(std::vector<uint8_t>(texture.begin(), texture.end()) == png().bytes);

  const auto read = readMesh(obj);
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(read->positions, mesh.positions);  // exact: every double round-trips
  EXPECT_EQ(read->faces, mesh.faces);
  EXPECT_EQ(read->face_uvs, mesh.face_uvs);
  EXPECT_EQ(read->uvs, mesh.uvs);
  EXPECT_EQ(std::filesystem::path(read->texture_path), (dir.path() / "model.png").lexically_normal());

  // No normals in the mesh: smooth normals, one per vertex, printed exactly.
  ASSERT_TRUE(read->hasNormals());
  EXPECT_EQ(read->normals, smoothVertexNormals(mesh));
  EXPECT_EQ(read->face_normals, mesh.faces);
}

TEST(TexturedObjWriter, UvsComeBackWithinOneRoundingOfOneMinusV) {
  const TempDir dir("uv_rounding");
  Mesh mesh = makeGrid(1.0, 1.0, 3, 7);
  mesh.uvs.col(1) *= 0.3;  // v in [0, 0.3], not dyadic: 1 - v rounds
  const std::string obj = (dir.path() / "grid.obj").string();
  ASSERT_TRUE(writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, png()).isOk());
  const auto read = readMesh(obj);
  ASSERT_TRUE(read) << read.status().toString();
  ASSERT_EQ(read->uvs.rows(), mesh.uvs.rows());
  int inexact = 0;
  for (Eigen::Index i = 0; i < mesh.uvs.rows(); ++i) {
    EXPECT_EQ(read->uvs(i, 0), mesh.uvs(i, 0));
    EXPECT_EQ(read->uvs(i, 1), 1.0 - (1.0 - mesh.uvs(i, 1)));  // what the two conversions give exactly
    EXPECT_LE(std::abs(read->uvs(i, 1) - mesh.uvs(i, 1)), std::ldexp(1.0, -53));
    inexact += read->uvs(i, 1) != mesh.uvs(i, 1);
  }
  EXPECT_GT(inexact, 0);  // the bound above was exercised
}

TEST(TexturedObjWriter, WritesTheMeshsOwnNormalsAsGivenAndJpegTextures) {
  const TempDir dir("own_normals");
  Mesh mesh = makeIcosphere(2.0, 1);
  mesh.normals = mesh.positions * 0.7;  // not unit length: written as they are
  mesh.face_normals = mesh.faces;
  const TexCoords uvs = (mesh.positions.leftCols(2).array() * 0.25 + 0.5).matrix();
  const EncodedImage jpeg = encodeTestImage("image/jpeg");
  ASSERT_FALSE(jpeg.bytes.empty());
  const std::string obj = (dir.path() / "ball.OBJ").string();
  const Status written = writeTexturedObj(obj, mesh, uvs, mesh.faces, jpeg);
  ASSERT_TRUE(written.isOk()) << written.toString();
  ASSERT_TRUE(std::filesystem::exists(dir.path() / "ball.jpg"));
  const std::string mtl = readBytes(dir.path() / "ball.mtl");
  EXPECT_NE(mtl.find("newmtl atlas\n"), std::string::npos) << mtl;
  EXPECT_NE(mtl.find("map_Kd ball.jpg\n"), std::string::npos) << mtl;
  const std::string text = readBytes(obj);
  EXPECT_NE(text.find("mtllib ball.mtl\n"), std::string::npos);
  EXPECT_NE(text.find("usemtl atlas\n"), std::string::npos);

  const auto read = readMesh(obj);
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(read->positions, mesh.positions);
  EXPECT_EQ(read->normals, mesh.normals);
  EXPECT_EQ(read->face_normals, mesh.face_normals);
  EXPECT_EQ(std::filesystem::path(read->texture_path), (dir.path() / "ball.jpg").lexically_normal());

  TexturedObjOptions no_normals;
  no_normals.normals = false;
  no_normals.material_name = "paint";
  ASSERT_TRUE(writeTexturedObj(obj, mesh, uvs, mesh.faces, jpeg, no_normals).isOk());
  const auto plain = readMesh(obj);
  ASSERT_TRUE(plain) << plain.status().toString();
  EXPECT_FALSE(plain->hasNormals());
  EXPECT_NE(readBytes(dir.path() / "ball.mtl").find("newmtl paint\n"), std::string::npos);
  EXPECT_EQ(std::filesystem::path(plain->texture_path), (dir.path() / "ball.jpg").lexically_normal());
}

TEST(TexturedObjWriter, RejectsBadInputAndReportsUnwritablePaths) {
  const TempDir dir("errors");
  const Mesh mesh = makeGrid(1.0, 1.0, 2, 2);
  auto expectStatus = [](const Status& s, StatusCode code, const std::string& substring) {
    EXPECT_EQ(s.code(), code) << s.toString();
    EXPECT_NE(s.message().find(substring), std::string::npos) << s.message();
  };
  const std::string obj = (dir.path() / "m.obj").string();
  expectStatus(writeTexturedObj((dir.path() / "m.ply").string(), mesh, mesh.uvs, mesh.face_uvs, png()),
               StatusCode::kInvalidArgument, "must name a file ending in .obj");
  expectStatus(writeTexturedObj((dir.path() / ".obj").string(), mesh, mesh.uvs, mesh.face_uvs, png()),
               StatusCode::kInvalidArgument, "ending in .obj");
  expectStatus(writeTexturedObj(obj, Mesh{}, mesh.uvs, mesh.face_uvs, png()), StatusCode::kInvalidArgument,
               "empty mesh");
  expectStatus(writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs.topRows(1), png()), StatusCode::kInvalidArgument,
               "face_uvs has 1 rows");
  expectStatus(writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, EncodedImage{{1, 2, 3}, "image/bmp"}),
               StatusCode::kInvalidArgument, "'image/bmp' is not supported");
  expectStatus(writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, EncodedImage{{}, "image/jpeg"}),
               StatusCode::kInvalidArgument, "texture image is empty");
  TexturedObjOptions spaced;
  spaced.material_name = "my atlas";
  expectStatus(writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, png(), spaced), StatusCode::kInvalidArgument,
               "material name");
  EXPECT_FALSE(std::filesystem::exists(obj));  // nothing written for bad input
  const std::string missing = (dir.path() / "no_such_dir" / "m.obj").string();
  expectStatus(writeTexturedObj(missing, mesh, mesh.uvs, mesh.face_uvs, png()), StatusCode::kIoError,
               "cannot open for writing");
}

// At scale (how fast, also at 1M faces: bench/export_bench): the OBJ has one v line per vertex, one vt line per UV,
// one vn line per normal and one f line per face, and names its MTL; the PNG beside it is the
// texture's bytes.
void expectLinesFollowFromTheCounts(const Mesh& mesh, const std::string& name) {
  const TempDir dir(name);
  const std::string obj = (dir.path() / "mesh.obj").string();
  const Status written = writeTexturedObj(obj, mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(written.isOk()) << written.toString();
  const std::string text = readBytes(obj);
  std::map<std::string, size_t> lines;
  for (size_t at = 0; at < text.size();) {
    const size_t end = std::min(text.find('\n', at), text.size());
    const size_t space = text.find(' ', at);
    lines[text.substr(at, std::min(space, end) - at)]++;
    at = end + 1;
  }
  EXPECT_EQ(lines["v"], static_cast<size_t>(mesh.numVertices()));
  // The mesh's own normals as they are, else one smooth normal per vertex.
  EXPECT_EQ(lines["vn"], static_cast<size_t>(mesh.normals.rows() > 0 ? mesh.normals.rows() : mesh.numVertices()));
  EXPECT_EQ(lines["vt"], static_cast<size_t>(mesh.uvs.rows()));
  EXPECT_EQ(lines["f"], static_cast<size_t>(mesh.numFaces()));
  EXPECT_EQ(lines["mtllib"], 1u);
  EXPECT_EQ(readBytes(dir.path() / "mesh.png"), std::string(png().bytes.begin(), png().bytes.end()));
  const auto read = readMesh(obj);
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(read->numFaces(), mesh.numFaces());
  std::printf("[ obj ] %d faces, %d vertices: %ju bytes\n", mesh.numFaces(), mesh.numVertices(),
              static_cast<uintmax_t>(std::filesystem::file_size(obj)));
}

TEST(TexturedObjWriterSize, LinesFollowFromTheCounts24kFaces) {
  expectLinesFollowFromTheCounts(makeUVSphere(1.0, 101, 120), "lines24k");
}

}  // namespace
}  // namespace flexi
