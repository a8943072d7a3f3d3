#include "core/export/glb_writer.h"

#include <draco/compression/decode.h>
#include <draco/compression/encode.h>
#include <draco/mesh/mesh.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>
#include <numbers>
#include <set>

#include "core/io/mesh_reader.h"
#include "core/mesh/primitives.h"
#include "core/mesh/smooth_normals.h"
#include "tests/core/export/export_test_util.h"

namespace flexi {
namespace {

using test::distinctCorners;
using test::encodeTestImage;
using test::parseGlbChunks;
using test::weldedCylinder;

constexpr int kUnsignedShort = 5123, kUnsignedInt = 5125, kFloat = 5126;

double toFloat(double x) { return static_cast<double>(static_cast<float>(x)); }

Expected<Mesh> readBack(const std::vector<uint8_t>& glb) {
  return readMeshFromMemory(std::string_view(reinterpret_cast<const char*>(glb.data()), glb.size()), "export.glb");
}

const EncodedImage& png() {
  static const EncodedImage image = encodeTestImage("image/png");
  return image;
}

// The split vertices a correct writer must produce, in order of first use.
struct ExpectedSplit {
  std::vector<std::pair<int32_t, int32_t>> vertices;  // (position, uv) per output vertex
  Triangles faces;
};

ExpectedSplit expectedSplit(const Mesh& mesh, const Triangles& face_uvs) {
  ExpectedSplit e;
  std::map<std::pair<int32_t, int32_t>, int32_t> index;
  e.faces.resize(mesh.numFaces(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const auto key = std::make_pair(mesh.faces(f, k), face_uvs(f, k));
      const auto [it, inserted] = index.try_emplace(key, static_cast<int32_t>(e.vertices.size()));
      if (inserted) e.vertices.push_back(key);
      e.faces(f, k) = it->second;
    }
  return e;
}

// ---------------------------------------------------------------------------------------------
// Plain GLB

TEST(GlbWriter, RoundTripKeepsPositionsUvsAndFacesAndSplitsOnlyAtTheUvSeam) {
  const int segments = 24, stacks = 6;
  const Mesh mesh = weldedCylinder(segments, stacks);
  ASSERT_EQ(mesh.numVertices(), segments * (stacks + 1) + 2);
  ASSERT_FALSE(png().bytes.empty());
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();

  EXPECT_EQ(read->numFaces(), mesh.numFaces());
  // The side's seam column (stacks + 1 positions) is the only place with two UVs per position.
  EXPECT_EQ(read->numVertices(), mesh.numVertices() + stacks + 1);
  EXPECT_EQ(static_cast<size_t>(read->numVertices()), distinctCorners(mesh.faces, mesh.face_uvs));
  ASSERT_TRUE(read->hasUVs());
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const auto p = mesh.positions.row(mesh.faces(f, k));
      const auto q = read->positions.row(read->faces(f, k));
      for (int c = 0; c < 3; ++c) ASSERT_EQ(q[c], toFloat(p[c])) << "face " << f << " corner " << k;
      const auto uv = mesh.uvs.row(mesh.face_uvs(f, k));
      const auto read_uv = read->uvs.row(read->face_uvs(f, k));
      for (int c = 0; c < 2; ++c) ASSERT_EQ(read_uv[c], toFloat(uv[c])) << "face " << f << " corner " << k;
    }
}

TEST(GlbWriter, PositionsKeepTheirCoordinatesAndUnitsRoundedToFloat) {
  // Far from the origin and not in metres: nothing may be recentred or rescaled.
  Mesh mesh = makeGrid(3.0, 2.0, 3, 2);
  mesh.positions.col(0).array() += 123456.789;
  mesh.positions.col(2).array() = -0.1;
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) {
        const double written = mesh.positions(mesh.faces(f, k), c), read_back = read->positions(read->faces(f, k), c);
        EXPECT_EQ(read_back, toFloat(written));
        // The documented bound: relative error at most 2^-24.
        EXPECT_LE(std::abs(read_back - written), std::ldexp(std::abs(written), -24));
      }
}

TEST(GlbWriter, VerticesAreNumberedByFirstUseAndUnreferencedOnesDropped) {
  Mesh grid = makeGrid(2.0, 1.0, 4, 2);
  // Two unreferenced vertices in front, one at the end, and faces that use vertices out of order.
  Mesh mesh;
  mesh.positions.resize(grid.positions.rows() + 3, 3);
  mesh.positions.row(0) << 9, 9, 9;
  mesh.positions.row(1) << 8, 8, 8;
  mesh.positions.middleRows(2, grid.positions.rows()) = grid.positions;
  mesh.positions.row(mesh.positions.rows() - 1) << 7, 7, 7;
  mesh.faces = grid.faces.colwise().reverse().eval();
  mesh.faces.array() += 2;
  const Triangles face_uvs = grid.face_uvs.colwise().reverse().eval();

  const auto glb = writeTexturedGlb(mesh, grid.uvs, face_uvs, png());
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  const ExpectedSplit expected = expectedSplit(mesh, face_uvs);
  ASSERT_EQ(read->numVertices(), grid.numVertices());
  ASSERT_EQ(static_cast<size_t>(read->numVertices()), expected.vertices.size());
  EXPECT_EQ(read->faces, expected.faces);
  for (size_t s = 0; s < expected.vertices.size(); ++s)
    for (int c = 0; c < 3; ++c)
      EXPECT_EQ(read->positions(static_cast<Eigen::Index>(s), c),
                toFloat(mesh.positions(expected.vertices[s].first, c)));
}

TEST(GlbWriter, OwnNormalsSplitVerticesAndAreNormalised) {
  Mesh mesh = makeIcosphere(1.0, 1);
  const TexCoords uvs = (mesh.positions.leftCols(2).array() * 0.5 + 0.5).matrix();
  const Triangles face_uvs = mesh.faces;
  // Flat normals, three times too long: one normal per face, so every corner is its own vertex.
  mesh.normals.resize(mesh.numFaces(), 3);
  mesh.face_normals.resize(mesh.numFaces(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::RowVector3d a = mesh.positions.row(mesh.faces(f, 0)), b = mesh.positions.row(mesh.faces(f, 1)),
                             c = mesh.positions.row(mesh.faces(f, 2));
    mesh.normals.row(f) = 3.0 * (b - a).cross(c - a).normalized();
    mesh.face_normals.row(f).setConstant(static_cast<int32_t>(f));
  }
  const auto glb = writeTexturedGlb(mesh, uvs, face_uvs, png());
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  ASSERT_TRUE(read->hasNormals());
  EXPECT_EQ(read->numVertices(), 3 * mesh.numFaces());
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const Eigen::RowVector3d n = read->normals.row(read->face_normals(f, k));
      EXPECT_NEAR((n - mesh.normals.row(f) / 3.0).norm(), 0.0, 1e-7) << "face " << f;
    }

  GlbOptions no_normals;
  no_normals.normals = false;
  const auto plain = writeTexturedGlb(mesh, uvs, face_uvs, png(), no_normals);
  ASSERT_TRUE(plain) << plain.status().toString();
  const auto read_plain = readBack(*plain);
  ASSERT_TRUE(read_plain) << read_plain.status().toString();
  EXPECT_FALSE(read_plain->hasNormals());
  EXPECT_EQ(read_plain->numVertices(), mesh.numVertices());  // normals no longer split anything
}

TEST(GlbWriter, SmoothNormalsAreSharedAcrossTheSeamOfDuplicatedPositions) {
  // makeCylinder duplicates the seam column's positions: welding must give both copies one normal.
  const int segments = 16, stacks = 4;
  const Mesh mesh = makeCylinder(1.0, 2.0, segments, stacks, /*capped=*/false);
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  ASSERT_TRUE(read->hasNormals());
  ASSERT_EQ(read->numVertices(), mesh.numVertices());                         // already split: nothing to add
  std::vector<int32_t> written(static_cast<size_t>(mesh.numVertices()), -1);  // input -> output vertex
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) written[static_cast<size_t>(mesh.faces(f, k))] = read->faces(f, k);
  for (int j = 1; j < stacks; ++j) {
    const int first = j * (segments + 1), seam = first + segments;  // same point, two vertices
    EXPECT_EQ(read->normals.row(written[first]), read->normals.row(written[seam])) << "ring " << j;
    for (int i = 0; i <= segments; ++i) {
      // Inner rings: the symmetric fan of side faces gives the exact radial direction.
      const Eigen::RowVector3d n = read->normals.row(written[first + i]);
      const Eigen::RowVector3d p = read->positions.row(written[first + i]);
      const Eigen::RowVector3d radial(p[0], p[1], 0.0);
      EXPECT_NEAR((n - radial.normalized()).norm(), 0.0, 1e-6) << "ring " << j << " column " << i;
    }
  }
}

TEST(GlbWriter, LayoutFollowsTheGlbAndGltfRules) {
  const Mesh mesh = weldedCylinder(12, 3);
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(glb) << glb.status().toString();
  const test::GlbChunks c = parseGlbChunks(*glb);
  ASSERT_FALSE(c.json.is_discarded()) << c.json_text;
  EXPECT_EQ(c.declared_length, glb->size());
  EXPECT_EQ(glb->size() % 4, 0u);
  EXPECT_EQ(c.json_text.size() % 4, 0u);
  const size_t json_end = c.json_text.find_last_of('}');
  EXPECT_EQ(c.json_text.find_first_not_of(' ', json_end + 1), std::string::npos) << "JSON is padded with spaces";
  EXPECT_EQ(c.bin.size() % 4, 0u);
  const nlohmann::json& j = c.json;
  EXPECT_EQ(j["asset"]["version"], "2.0");
  EXPECT_EQ(j["asset"]["generator"], "FlexiStickers");
  EXPECT_FALSE(j.contains("extensionsUsed"));
  EXPECT_FALSE(j.contains("extensionsRequired"));
  const size_t byte_length = j["buffers"][0]["byteLength"];
  EXPECT_LE(byte_length, c.bin.size());
  EXPECT_GT(byte_length + 4, c.bin.size());
  for (size_t i = byte_length; i < c.bin.size(); ++i) EXPECT_EQ(c.bin[i], 0) << "BIN is padded with zeros";
  for (const auto& view : j["bufferViews"]) {
    const size_t offset = view["byteOffset"], length = view["byteLength"];
    EXPECT_EQ(offset % 4, 0u);
    EXPECT_LE(offset + length, byte_length);
  }

  const auto& primitive = j["meshes"][0]["primitives"][0];
  EXPECT_EQ(primitive["mode"], 4);
  EXPECT_EQ(primitive["material"], 0);
  const auto& accessors = j["accessors"];
  const auto& views = j["bufferViews"];
  const auto& indices = accessors[primitive["indices"].get<int>()];
  EXPECT_EQ(indices["componentType"], kUnsignedShort);
  EXPECT_EQ(indices["count"], 3 * mesh.numFaces());
  EXPECT_EQ(views[indices["bufferView"].get<int>()]["target"], 34963);
  const auto& position = accessors[primitive["attributes"]["POSITION"].get<int>()];
  EXPECT_EQ(position["componentType"], kFloat);
  EXPECT_EQ(position["type"], "VEC3");
  EXPECT_EQ(views[position["bufferView"].get<int>()]["target"], 34962);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(position["min"][k].get<double>(), toFloat(mesh.positions.col(k).minCoeff()));
    EXPECT_EQ(position["max"][k].get<double>(), toFloat(mesh.positions.col(k).maxCoeff()));
  }
  EXPECT_EQ(accessors[primitive["attributes"]["TEXCOORD_0"].get<int>()]["type"], "VEC2");
  EXPECT_EQ(accessors[primitive["attributes"]["NORMAL"].get<int>()]["type"], "VEC3");

  const auto& pbr = j["materials"][0]["pbrMetallicRoughness"];
  EXPECT_EQ(pbr["baseColorTexture"]["index"], 0);
  EXPECT_EQ(pbr["metallicFactor"], 0.0);
  EXPECT_EQ(pbr["roughnessFactor"], 1.0);
  const auto& sampler = j["samplers"][j["textures"][0]["sampler"].get<int>()];
  EXPECT_EQ(sampler["magFilter"], 9729);
  EXPECT_EQ(sampler["minFilter"], 9987);
  EXPECT_EQ(sampler["wrapS"], 33071);
  EXPECT_EQ(sampler["wrapT"], 33071);
  const auto& image = j["images"][j["textures"][0]["source"].get<int>()];
  EXPECT_EQ(image["mimeType"], "image/png");
  const auto& image_view = views[image["bufferView"].get<int>()];
  const size_t image_offset = image_view["byteOffset"];
  ASSERT_EQ(image_view["byteLength"].get<size_t>(), png().bytes.size());
  EXPECT_TRUE(
      std::equal(png().bytes.begin(), png().bytes.end(), c.bin.begin() + static_cast<std::ptrdiff_t>(image_offset)));
}

TEST(GlbWriter, IndexTypeIsUnsignedShortBelow65536VerticesElseUnsignedInt) {
  for (const auto& [nx, ny, vertices, type] :
       {std::tuple{254, 256, 65535, kUnsignedShort}, std::tuple{255, 255, 65536, kUnsignedInt}}) {
    const Mesh grid = makeGrid(1.0, 1.0, nx, ny);
    ASSERT_EQ(grid.numVertices(), vertices);
    GlbOptions options;
    options.normals = false;
    const auto glb = writeTexturedGlb(grid, grid.uvs, grid.face_uvs, png(), options);
    ASSERT_TRUE(glb) << glb.status().toString();
    const test::GlbChunks c = parseGlbChunks(*glb);
    const auto& primitive = c.json["meshes"][0]["primitives"][0];
    EXPECT_EQ(c.json["accessors"][primitive["indices"].get<int>()]["componentType"], type) << vertices;
    const auto read = readBack(*glb);
    ASSERT_TRUE(read) << read.status().toString();
    EXPECT_EQ(read->numVertices(), vertices);
    EXPECT_EQ(read->faces, expectedSplit(grid, grid.face_uvs).faces);  // the largest index (65534 / 65535) survives
  }
}

// ---------------------------------------------------------------------------------------------
// Draco

// Largest error of Draco's uniform quantization with `bits` over a box whose longest side is
// `extent`: half a step, plus float32 rounding of the dequantized value.
double quantizationBound(double extent, double magnitude, int bits) {
  return extent / ((1 << bits) - 1) / 2.0 + std::ldexp(magnitude + extent, -23);
}

struct DracoCheck {
  double max_position_error = 0, max_uv_error = 0, max_normal_angle = 0;
};

// Matches every decoded vertex to the one split vertex within the quantization bounds, then
// compares faces as sets of corner triples (Draco reorders vertices and faces and may rotate a
// face's corners, but keeps its orientation).
DracoCheck checkDracoRoundTrip(const Mesh& mesh, const Mesh& read, const GlbOptions& options) {
  DracoCheck out;
  const ExpectedSplit split = expectedSplit(mesh, mesh.face_uvs);
  EXPECT_EQ(read.numFaces(), mesh.numFaces());
  EXPECT_EQ(static_cast<size_t>(read.numVertices()), split.vertices.size());
  if (read.numFaces() != mesh.numFaces() || static_cast<size_t>(read.numVertices()) != split.vertices.size())
    return out;
  const Eigen::RowVector3d lo = mesh.positions.colwise().minCoeff(), hi = mesh.positions.colwise().maxCoeff();
  const double position_tol = quantizationBound((hi - lo).maxCoeff(), lo.cwiseAbs().cwiseMax(hi.cwiseAbs()).maxCoeff(),
                                                options.draco_position_bits);
  const double uv_extent = (mesh.uvs.colwise().maxCoeff() - mesh.uvs.colwise().minCoeff()).maxCoeff();
  const double uv_tol = quantizationBound(uv_extent, mesh.uvs.cwiseAbs().maxCoeff(), options.draco_texcoord_bits);
  const Normals smooth = smoothVertexNormals(mesh);

  std::vector<int32_t> to_split(static_cast<size_t>(read.numVertices()), -1);
  std::vector<int> hits(split.vertices.size(), 0);
  for (Eigen::Index r = 0; r < read.numVertices(); ++r) {
    int matches = 0;
    for (size_t s = 0; s < split.vertices.size(); ++s) {
      const double dp = (read.positions.row(r) - mesh.positions.row(split.vertices[s].first)).cwiseAbs().maxCoeff();
      const double du = (read.uvs.row(r) - mesh.uvs.row(split.vertices[s].second)).cwiseAbs().maxCoeff();
      if (dp <= position_tol && du <= uv_tol) {
        ++matches;
        to_split[static_cast<size_t>(r)] = static_cast<int32_t>(s);
        out.max_position_error = std::max(out.max_position_error, dp);
        out.max_uv_error = std::max(out.max_uv_error, du);
      }
    }
    EXPECT_EQ(matches, 1) << "decoded vertex " << r << " at " << read.positions.row(r) << " uv " << read.uvs.row(r);
    if (matches != 1) return out;
    ++hits[static_cast<size_t>(to_split[static_cast<size_t>(r)])];
    if (read.hasNormals()) {
      const Eigen::RowVector3d expected = smooth.row(split.vertices[static_cast<size_t>(to_split[r])].first);
      const double cosine = std::clamp(read.normals.row(r).normalized().dot(expected), -1.0, 1.0);
      out.max_normal_angle = std::max(out.max_normal_angle, std::acos(cosine));
    }
  }
  for (size_t s = 0; s < hits.size(); ++s) EXPECT_EQ(hits[s], 1) << "split vertex " << s;

  auto canonical = [](int32_t a, int32_t b, int32_t c) {  // rotation with the smallest index first
    if (b < a && b < c) return std::array<int32_t, 3>{b, c, a};
    if (c < a && c < b) return std::array<int32_t, 3>{c, a, b};
    return std::array<int32_t, 3>{a, b, c};
  };
  std::multiset<std::array<int32_t, 3>> expected_faces, read_faces;
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    expected_faces.insert(canonical(split.faces(f, 0), split.faces(f, 1), split.faces(f, 2)));
    read_faces.insert(canonical(to_split[static_cast<size_t>(read.faces(f, 0))],
                                to_split[static_cast<size_t>(read.faces(f, 1))],
                                to_split[static_cast<size_t>(read.faces(f, 2))]));
  }
  EXPECT_TRUE(expected_faces == read_faces) << "faces differ after Draco";
  return out;
}

TEST(GlbWriterDraco, RoundTripIsWithinTheQuantizationError) {
  const int segments = 24, stacks = 6;
  const Mesh mesh = weldedCylinder(segments, stacks);
  GlbOptions options;
  options.draco = true;
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(read->numVertices(), mesh.numVertices() + stacks + 1);
  ASSERT_TRUE(read->hasNormals());
  const DracoCheck check = checkDracoRoundTrip(mesh, *read, options);
  // Quantization really happened (so the bounds above are what was tested) ...
  EXPECT_GT(check.max_position_error, 0.0);
  EXPECT_GT(check.max_uv_error, 0.0);
  // ... and 10-bit octahedral normals stay within half a degree.
  EXPECT_LT(check.max_normal_angle, 0.5 * std::numbers::pi / 180.0);
  std::printf("[ draco ] max position error %.3g (extent 2), uv error %.3g, normal angle %.3g rad\n",
              check.max_position_error, check.max_uv_error, check.max_normal_angle);
}

TEST(GlbWriterDraco, CoarseQuantizationStillMatchesItsOwnBound) {
  // 8-bit positions on a grid whose spacing (1/10 of the extent) is far above the error bound, so
  // matching stays unambiguous while the error is large enough to tell a wrong bound apart.
  const Mesh mesh = makeGrid(10.0, 10.0, 10, 10);
  GlbOptions options;
  options.draco = true;
  options.draco_position_bits = 8;
  options.draco_texcoord_bits = 8;
  options.draco_speed = 0;
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  const DracoCheck check = checkDracoRoundTrip(mesh, *read, options);
  EXPECT_GT(check.max_position_error, 10.0 / 255 / 8);
}

TEST(GlbWriterDraco, ExtensionAccessorsHaveNoBufferViewAndKeepCountsAndBounds) {
  const Mesh mesh = weldedCylinder(12, 3);
  GlbOptions options;
  options.draco = true;
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
  ASSERT_TRUE(glb) << glb.status().toString();
  const test::GlbChunks c = parseGlbChunks(*glb);
  ASSERT_FALSE(c.json.is_discarded());
  const nlohmann::json& j = c.json;
  EXPECT_EQ(j["extensionsUsed"], nlohmann::json::array({"KHR_draco_mesh_compression"}));
  EXPECT_EQ(j["extensionsRequired"], nlohmann::json::array({"KHR_draco_mesh_compression"}));
  const auto& primitive = j["meshes"][0]["primitives"][0];
  const auto& extension = primitive["extensions"]["KHR_draco_mesh_compression"];
  ASSERT_TRUE(extension.contains("bufferView"));
  const auto& view = j["bufferViews"][extension["bufferView"].get<int>()];
  EXPECT_FALSE(view.contains("target"));
  const size_t vertices = distinctCorners(mesh.faces, mesh.face_uvs);
  for (const char* name : {"POSITION", "NORMAL", "TEXCOORD_0"}) {
    ASSERT_TRUE(extension["attributes"].contains(name)) << name;
    const auto& a = j["accessors"][primitive["attributes"][name].get<int>()];
    EXPECT_FALSE(a.contains("bufferView")) << name;
    EXPECT_EQ(a["count"], vertices) << name;
    EXPECT_EQ(a["componentType"], kFloat) << name;
  }
  const auto& indices = j["accessors"][primitive["indices"].get<int>()];
  EXPECT_FALSE(indices.contains("bufferView"));
  EXPECT_EQ(indices["count"], 3 * mesh.numFaces());
  EXPECT_EQ(indices["componentType"], kUnsignedShort);
  // min/max are those of the positions a viewer decodes.
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  const auto& position = j["accessors"][primitive["attributes"]["POSITION"].get<int>()];
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(position["min"][k].get<double>(), read->positions.col(k).minCoeff());
    EXPECT_EQ(position["max"][k].get<double>(), read->positions.col(k).maxCoeff());
  }
}

// With vertex_ids every output vertex names the input vertex it came from, and with Draco the
// decoded faces keep their order: face f's corners carry exactly mesh.faces row f.
TEST(GlbWriterDraco, VertexIdsNameTheInputVertexOfEveryCornerInFaceOrder) {
  const Mesh mesh = weldedCylinder(16, 5);
  for (const bool use_draco : {false, true}) {
    SCOPED_TRACE(use_draco ? "draco" : "plain");
    GlbOptions options;
    options.draco = use_draco;
    options.vertex_ids = true;
    options.draco_speed = 0;  // would pick edgebreaker, which reorders faces: vertex_ids must override it
    const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
    ASSERT_TRUE(glb) << glb.status().toString();
    const test::GlbChunks c = parseGlbChunks(*glb);
    ASSERT_FALSE(c.json.is_discarded());
    const auto& primitive = c.json["meshes"][0]["primitives"][0];
    ASSERT_TRUE(primitive["attributes"].contains("_VERTEX_ID"));
    const auto& accessor = c.json["accessors"][primitive["attributes"]["_VERTEX_ID"].get<int>()];
    EXPECT_EQ(accessor["componentType"], kFloat);
    EXPECT_EQ(accessor["type"], "SCALAR");
    std::vector<std::array<float, 3>> corner_ids;  // per decoded face
    if (use_draco) {
      const auto& extension = primitive["extensions"]["KHR_draco_mesh_compression"];
      const auto& view = c.json["bufferViews"][extension["bufferView"].get<int>()];
      draco::DecoderBuffer buffer;
      buffer.Init(reinterpret_cast<const char*>(c.bin.data()) + view["byteOffset"].get<size_t>(),
                  view["byteLength"].get<size_t>());
      draco::Decoder decoder;
      auto decoded = decoder.DecodeMeshFromBuffer(&buffer);
      ASSERT_TRUE(decoded.ok()) << decoded.status().error_msg_string();
      const draco::Mesh& dm = *decoded.value();
      const draco::PointAttribute* id =
          dm.GetAttributeByUniqueId(extension["attributes"]["_VERTEX_ID"].get<uint32_t>());
      ASSERT_NE(id, nullptr);
      ASSERT_EQ(id->attribute_type(), draco::GeometryAttribute::GENERIC);
      for (draco::FaceIndex f(0); f < dm.num_faces(); ++f) {
        std::array<float, 3> ids{};
        for (int k = 0; k < 3; ++k) id->ConvertValue<float>(id->mapped_index(dm.face(f)[k]), 1, &ids[k]);
        corner_ids.push_back(ids);
      }
    } else {
      const auto& view = c.json["bufferViews"][accessor["bufferView"].get<int>()];
      const auto& index_accessor = c.json["accessors"][primitive["indices"].get<int>()];
      const auto& index_view = c.json["bufferViews"][index_accessor["bufferView"].get<int>()];
      ASSERT_EQ(index_accessor["componentType"], kUnsignedShort);
      const uint8_t* values = c.bin.data() + view["byteOffset"].get<size_t>();
      const uint8_t* indices = c.bin.data() + index_view["byteOffset"].get<size_t>();
      for (Eigen::Index f = 0; f < mesh.numFaces(); ++f) {
        std::array<float, 3> ids{};
        for (int k = 0; k < 3; ++k) {
          uint16_t vertex;
          std::memcpy(&vertex, indices + 2 * (3 * f + k), 2);
          std::memcpy(&ids[k], values + 4 * vertex, 4);
        }
        corner_ids.push_back(ids);
      }
    }
    ASSERT_EQ(static_cast<Eigen::Index>(corner_ids.size()), mesh.numFaces());
    for (Eigen::Index f = 0; f < mesh.numFaces(); ++f)
      for (int k = 0; k < 3; ++k)
        ASSERT_EQ(corner_ids[f][k], static_cast<float>(mesh.faces(f, k))) << "face " << f << " corner " << k;
  }
}

// Three triangles on the edge (0, 1) (a non-manifold fin), a degenerate triangle, and an
// isolated triangle.
Mesh finAndDegenerateMesh() {
  Mesh mesh;
  mesh.positions.resize(8, 3);
  mesh.positions << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0, 0.5, 0, 1, 3, 0, 0, 4, 0, 0, 3, 1, 0;
  mesh.faces.resize(5, 3);
  mesh.faces << 0, 1, 2, 1, 0, 3, 0, 1, 4, 5, 6, 5, 5, 6, 7;
  mesh.uvs = (mesh.positions.leftCols(2).array() / 4.0 + 0.25).matrix();
  mesh.face_uvs = mesh.faces;
  return mesh;
}

TEST(GlbWriterDraco, EdgebreakerAloneWouldChangeTheCountsOfTheFinMesh) {
  // The premise of the next test: Draco's default (edgebreaker) coder splits the non-manifold
  // vertices and drops the degenerate face, so the writer has to notice and recode.
  const Mesh mesh = finAndDegenerateMesh();
  draco::Mesh dm;
  dm.set_num_points(static_cast<uint32_t>(mesh.numVertices()));
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f)
    dm.AddFace({draco::PointIndex(static_cast<uint32_t>(mesh.faces(f, 0))),
                draco::PointIndex(static_cast<uint32_t>(mesh.faces(f, 1))),
                draco::PointIndex(static_cast<uint32_t>(mesh.faces(f, 2)))});
  draco::GeometryAttribute attribute;
  attribute.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, 12, 0);
  const int id = dm.AddAttribute(attribute, true, static_cast<uint32_t>(mesh.numVertices()));
  for (Eigen::Index v = 0; v < mesh.positions.rows(); ++v) {
    const Eigen::RowVector3f p = mesh.positions.row(v).cast<float>();
    dm.attribute(id)->SetAttributeValue(draco::AttributeValueIndex(static_cast<uint32_t>(v)), p.data());
  }
  draco::Encoder encoder;
  encoder.SetAttributeQuantization(draco::GeometryAttribute::POSITION, 16);
  encoder.SetEncodingMethod(draco::MESH_EDGEBREAKER_ENCODING);
  draco::EncoderBuffer buffer;
  ASSERT_TRUE(encoder.EncodeMeshToBuffer(dm, &buffer).ok());
  draco::DecoderBuffer in;
  in.Init(buffer.data(), buffer.size());
  draco::Decoder decoder;
  auto decoded = decoder.DecodeMeshFromBuffer(&in);
  ASSERT_TRUE(decoded.ok());
  EXPECT_TRUE(decoded.value()->num_points() != dm.num_points() || decoded.value()->num_faces() != dm.num_faces());
}

TEST(GlbWriterDraco, KeepsVertexAndFaceCountsOfNonManifoldAndDegenerateMeshes) {
  const Mesh mesh = finAndDegenerateMesh();
  GlbOptions options;
  options.draco = true;
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
  ASSERT_TRUE(glb) << glb.status().toString();
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  checkDracoRoundTrip(mesh, *read, options);
}

TEST(GlbWriterDraco, UsesUnsignedIntIndicesFrom65536Vertices) {
  const Mesh grid = makeGrid(1.0, 1.0, 255, 255);
  GlbOptions options;
  options.draco = true;
  options.normals = false;
  const auto glb = writeTexturedGlb(grid, grid.uvs, grid.face_uvs, png(), options);
  ASSERT_TRUE(glb) << glb.status().toString();
  const test::GlbChunks c = parseGlbChunks(*glb);
  const auto& primitive = c.json["meshes"][0]["primitives"][0];
  EXPECT_EQ(c.json["accessors"][primitive["indices"].get<int>()]["componentType"], kUnsignedInt);
  const auto read = readBack(*glb);
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(read->numVertices(), 65536);
  EXPECT_EQ(read->numFaces(), grid.numFaces());
}

// ---------------------------------------------------------------------------------------------
// Errors

void expectInvalid(const Expected<std::vector<uint8_t>>& result, const std::string& substring) {
  ASSERT_FALSE(result);
  EXPECT_EQ(result.status().code(), StatusCode::kInvalidArgument) << result.status().toString();
  EXPECT_NE(result.status().message().find(substring), std::string::npos) << result.status().message();
}

TEST(GlbWriter, RejectsBadInputWithClearMessages) {
  const Mesh mesh = makeGrid(1.0, 1.0, 2, 2);
  expectInvalid(writeTexturedGlb(Mesh{}, mesh.uvs, mesh.face_uvs, png()), "empty mesh");
  expectInvalid(writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs.topRows(3), png()), "face_uvs has 3 rows");
  expectInvalid(writeTexturedGlb(mesh, TexCoords(), mesh.face_uvs, png()), "uvs is empty");
  Triangles bad_index = mesh.face_uvs;
  bad_index(2, 1) = 99;
  expectInvalid(writeTexturedGlb(mesh, mesh.uvs, bad_index, png()), "face_uvs(2, 1) = 99 is out of range");
  TexCoords nan_uv = mesh.uvs;
  nan_uv(4, 0) = std::numeric_limits<double>::quiet_NaN();
  expectInvalid(writeTexturedGlb(mesh, nan_uv, mesh.face_uvs, png()), "atlas UV 4 is not finite");
  Mesh huge = mesh;
  huge.positions(3, 1) = 1e39;
  expectInvalid(writeTexturedGlb(huge, mesh.uvs, mesh.face_uvs, png()), "beyond the float32 range");
  Mesh broken = mesh;
  broken.faces(0, 0) = 100;
  expectInvalid(writeTexturedGlb(broken, mesh.uvs, mesh.face_uvs, png()), "mesh to export");

  EncodedImage gif = png();
  gif.mime_type = "image/gif";
  expectInvalid(writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, gif), "MIME type 'image/gif' is not supported");
  expectInvalid(writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, EncodedImage{{}, "image/png"}),
                "texture image is empty");
  EncodedImage mislabelled = png();
  mislabelled.mime_type = "image/jpeg";
  expectInvalid(writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, mislabelled), "JPEG signature");

  for (const auto& [field, value, name] : {std::tuple{&GlbOptions::draco_position_bits, 0, "draco_position_bits"},
                                           std::tuple{&GlbOptions::draco_texcoord_bits, 31, "draco_texcoord_bits"},
                                           std::tuple{&GlbOptions::draco_normal_bits, 1, "draco_normal_bits"},
                                           std::tuple{&GlbOptions::draco_speed, 11, "draco_speed"}}) {
    GlbOptions options;
    options.draco = true;
    options.*field = value;
    expectInvalid(writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options), name);
  }
}

// ---------------------------------------------------------------------------------------------
// External validators

TEST(GlbWriterValidation, KhronosValidatorReportsNoErrors) {
  // Skips without node or the validator (ctest's tools.installed fails then).
  if (const std::string missing = test::missingGltfValidator(); !missing.empty()) GTEST_SKIP() << missing;
  const std::filesystem::path node = FLEXI_NODE_EXECUTABLE, dir = FLEXI_EXPORT_TESTS_DIR;

  const test::TempDir temp("validator");
  const Mesh sphere = makeUVSphere(1.0, 24, 32);
  const Mesh big = makeGrid(3.0, 3.0, 300, 300);  // 90601 vertices: UNSIGNED_INT indices
  ASSERT_GT(big.numVertices(), 65535);
  const EncodedImage jpeg = encodeTestImage("image/jpeg");
  ASSERT_FALSE(jpeg.bytes.empty());
  GlbOptions draco;
  draco.draco = true;
  GlbOptions no_normals;
  no_normals.normals = false;
  GlbOptions ids, draco_ids = draco;
  ids.vertex_ids = draco_ids.vertex_ids = true;
  Mesh flat = makeIcosphere(1.0, 2);
  flat.normals = flat.positions;  // the mesh's own per-vertex normals, not unit length
  flat.normals *= 2.0;
  flat.face_normals = flat.faces;
  const TexCoords flat_uvs = (flat.positions.leftCols(2).array() * 0.5 + 0.5).matrix();
  struct Case {
    const char* name;
    const Mesh* mesh;
    const TexCoords* uvs;
    const Triangles* face_uvs;
    const EncodedImage* image;
    GlbOptions options;
  };
  const std::vector<Case> cases = {
      {"plain.glb", &sphere, &sphere.uvs, &sphere.face_uvs, &png(), {}},
      {"draco.glb", &sphere, &sphere.uvs, &sphere.face_uvs, &png(), draco},
      {"jpeg.glb", &sphere, &sphere.uvs, &sphere.face_uvs, &jpeg, {}},
      {"big.glb", &big, &big.uvs, &big.face_uvs, &png(), no_normals},
      {"big_draco.glb", &big, &big.uvs, &big.face_uvs, &png(), draco},
      {"own_normals.glb", &flat, &flat_uvs, &flat.faces, &png(), {}},
      {"vertex_ids.glb", &sphere, &sphere.uvs, &sphere.face_uvs, &png(), ids},
      {"vertex_ids_draco.glb", &sphere, &sphere.uvs, &sphere.face_uvs, &png(), draco_ids},
  };
  std::string command = test::shellQuote(node.string()) + " " + test::shellQuote((dir / "validate_gltf.mjs").string());
  for (const Case& c : cases) {
    const std::filesystem::path path = temp.path() / c.name;
    ASSERT_TRUE(writeTexturedGlbFile(path.string(), *c.mesh, *c.uvs, *c.face_uvs, *c.image, c.options).isOk())
        << c.name;
    command += " " + test::shellQuote(path.string());
  }
  std::string output;
  const int rc = test::runCommand(command, &output);
  const nlohmann::json report = nlohmann::json::parse(output, nullptr, false);
  ASSERT_FALSE(report.is_discarded()) << "validator output is not JSON (exit " << rc << "):\n" << output;
  ASSERT_EQ(report["files"].size(), cases.size()) << output;
  for (const auto& file : report["files"]) {
    const std::string name = std::filesystem::path(file["file"].get<std::string>()).filename().string();
    ASSERT_FALSE(file.contains("failure")) << name << ": " << file["failure"];
    EXPECT_EQ(file["errors"], 0) << name << ": " << file["messages"].dump(1);
    std::string codes;
    for (const auto& m : file["messages"]) codes += " " + m["code"].get<std::string>();
    std::printf("[ gltf-validator %s ] %s: %d errors, %d warnings, %d infos, %d hints%s\n",
                report["validator"].get<std::string>().c_str(), name.c_str(), file["errors"].get<int>(),
                file["warnings"].get<int>(), file["infos"].get<int>(), file["hints"].get<int>(), codes.c_str());
  }
  EXPECT_EQ(rc, 0) << output;
}

TEST(GlbWriterValidation, DracoDecoderToolDecodesTheEmbeddedDracoData) {
  if (const std::string missing = test::missingDracoDecoder(); !missing.empty()) GTEST_SKIP() << missing;
  const std::filesystem::path decoder = FLEXI_DRACO_DECODER_EXECUTABLE;
  const test::TempDir temp("draco_decoder");
  const int segments = 20, stacks = 5;
  const Mesh mesh = weldedCylinder(segments, stacks);
  GlbOptions options;
  options.draco = true;
  const auto glb = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
  ASSERT_TRUE(glb) << glb.status().toString();
  const test::GlbChunks c = parseGlbChunks(*glb);
  const int view_index = c.json["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["bufferView"];
  const auto& view = c.json["bufferViews"][view_index];
  const size_t offset = view["byteOffset"], length = view["byteLength"];
  ASSERT_LE(offset + length, c.bin.size());
  const std::filesystem::path drc = temp.path() / "mesh.drc";
  test::writeBytes(drc, c.bin.data() + offset, length);

  for (const char* format : {"obj", "ply"}) {
    const std::filesystem::path decoded = temp.path() / (std::string("mesh.") + format);
    std::string output;
    const int rc = test::runCommand(test::shellQuote(decoder.string()) + " -i " + test::shellQuote(drc.string()) +
                                        " -o " + test::shellQuote(decoded.string()),
                                    &output);
    ASSERT_EQ(rc, 0) << output;
    const auto read = readMesh(decoded.string());
    ASSERT_TRUE(read) << read.status().toString();
    EXPECT_EQ(read->numFaces(), mesh.numFaces()) << format;
    // One vertex (OBJ: one v and one vt; Draco's PLY has no UVs) per Draco point: the split
    // vertices, seam included.
    EXPECT_EQ(read->numVertices(), mesh.numVertices() + stacks + 1) << format;
    if (std::string(format) == "obj") {
      EXPECT_EQ(read->uvs.rows(), read->numVertices()) << format;
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Sizes at scale (how fast they are written: bench/export_bench)

// A plain GLB's size follows from the counts: per output vertex (a distinct (position, UV) pair)
// 12 bytes of POSITION, 12 of NORMAL and 8 of TEXCOORD_0, per face 3 indices of 2 bytes below
// 65536 vertices and 4 from there, and the texture's bytes, each bufferView starting at a 4-byte
// boundary (at most 3 bytes of padding each), under a small JSON chunk. The Draco GLB of the same
// mesh keeps the counts in its accessors, reads back with the same faces, and is much smaller.
void expectSizesFollowFromTheCounts(const Mesh& mesh) {
  const size_t F = static_cast<size_t>(mesh.numFaces()), V = distinctCorners(mesh.faces, mesh.face_uvs);
  const size_t payload = 3 * F * (V < 65536 ? 2 : 4) + (12 + 12 + 8) * V + png().bytes.size();
  const auto plain = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png());
  ASSERT_TRUE(plain) << plain.status().toString();
  const test::GlbChunks c = parseGlbChunks(*plain);
  ASSERT_TRUE(c.json.is_object());
  const auto& primitive = c.json["meshes"][0]["primitives"][0];
  const auto& accessors = c.json["accessors"];
  EXPECT_EQ(accessors[primitive["attributes"]["POSITION"].get<size_t>()]["count"], V);
  EXPECT_EQ(accessors[primitive["attributes"]["NORMAL"].get<size_t>()]["count"], V);
  EXPECT_EQ(accessors[primitive["attributes"]["TEXCOORD_0"].get<size_t>()]["count"], V);
  EXPECT_EQ(accessors[primitive["indices"].get<size_t>()]["count"], 3 * F);
  EXPECT_EQ(accessors[primitive["indices"].get<size_t>()]["componentType"], V < 65536 ? kUnsignedShort : kUnsignedInt);
  EXPECT_GE(c.bin.size(), payload);
  EXPECT_LE(c.bin.size(), payload + 3 * c.json["bufferViews"].size() + 3) << "more than alignment padding";
  EXPECT_LT(c.json_text.size(), 4096u);
  EXPECT_EQ(plain->size(), 12 + 8 + c.json_text.size() + 8 + c.bin.size());
  const auto read = readBack(*plain);
  ASSERT_TRUE(read) << read.status().toString();
  EXPECT_EQ(static_cast<size_t>(read->numFaces()), F);

  GlbOptions options;
  options.draco = true;
  const auto draco = writeTexturedGlb(mesh, mesh.uvs, mesh.face_uvs, png(), options);
  ASSERT_TRUE(draco) << draco.status().toString();
  const test::GlbChunks d = parseGlbChunks(*draco);
  ASSERT_TRUE(d.json.is_object());
  const auto& dp = d.json["meshes"][0]["primitives"][0];
  EXPECT_EQ(d.json["accessors"][dp["attributes"]["POSITION"].get<size_t>()]["count"], V);
  EXPECT_EQ(d.json["accessors"][dp["indices"].get<size_t>()]["count"], 3 * F);
  EXPECT_LT(draco->size(), plain->size() / 3);
  const auto decoded = readBack(*draco);
  ASSERT_TRUE(decoded) << decoded.status().toString();
  EXPECT_EQ(static_cast<size_t>(decoded->numFaces()), F);
  std::printf("[ glb ] %zu faces, %zu vertices: plain %zu bytes (%.2f bytes/face), draco %zu bytes (%.2f bytes/face)\n",
              F, V, plain->size(), static_cast<double>(plain->size()) / F, draco->size(),
              static_cast<double>(draco->size()) / F);
}

TEST(GlbWriterSize, SizesFollowFromTheCounts24kFaces) { expectSizesFollowFromTheCounts(makeUVSphere(1.0, 101, 120)); }

TEST(GlbWriterSize, SizesFollowFromTheCounts1MFaces) { expectSizesFollowFromTheCounts(makeUVSphere(1.0, 501, 1000)); }

}  // namespace
}  // namespace flexi
