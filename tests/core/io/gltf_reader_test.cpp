#include "core/io/gltf_reader.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "core/io/mesh_reader.h"
#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::expectMessage;
using test::GltfDoc;

Expected<Mesh> readGlb(const GltfDoc& doc) { return readMeshFromMemory(test::toGlbBytes(doc), "model.glb"); }

GltfDoc cubeDoc(bool attributes = false) {
  const Mesh cube = test::makeCube();
  return test::toGltfDoc(attributes ? test::withVertexAttributes(cube) : cube);
}

nlohmann::json& primitive0(GltfDoc& doc) { return doc.json["meshes"][0]["primitives"][0]; }

// The faces with the winding of every triangle reversed.
Triangles reversed(const Triangles& faces) {
  Triangles r = faces;
  r.col(1) = faces.col(2);
  r.col(2) = faces.col(1);
  return r;
}

TEST(GltfReader, GlbCubeRoundTrip) {
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  const Expected<Mesh> m = readGlb(cubeDoc(true));
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, cube.positions);
  EXPECT_EQ(m->faces, cube.faces);
  ASSERT_TRUE(m->hasUVs());
  ASSERT_TRUE(m->hasNormals());
  EXPECT_EQ(m->face_uvs, cube.faces);
  EXPECT_TRUE(m->uvs.isApprox(cube.uvs, 1e-7));
  EXPECT_TRUE(m->normals.isApprox(cube.normals, 1e-7));
  EXPECT_EQ(m->texture_path, "");
}

TEST(GltfReader, DeeplyNestedJsonIsRefusedBeforeAnyTreeExists) {
  // An `extras` nested 100,000 arrays deep: the parse stops at level 65 (core/common/json_parse.h),
  // so nothing recurses on it later (destroying it was enough to overflow the stack).
  std::string text = test::toGltfJson(cubeDoc());
  const size_t brace = text.rfind('}');
  ASSERT_NE(brace, std::string::npos);
  text.insert(brace, ",\"extras\":" + std::string(100000, '[') + std::string(100000, ']'));
  const Expected<Mesh> deep = readMeshFromMemory(text, "deep.gltf");
  ASSERT_FALSE(deep);
  expectMessage(deep.status(), "deep.gltf: invalid JSON: JSON nested deeper than 64 levels");
  // Duplicate keys are tolerated in glTF (last one wins), as before.
  std::string dup = test::toGltfJson(cubeDoc());
  dup.insert(dup.find('{') + 1, "\"scene\":7,");
  EXPECT_TRUE(readMeshFromMemory(dup, "dup.gltf")) << "a repeated \"scene\" key refused";
}

TEST(GltfReader, JsonWithDataUriBuffer) {
  const Expected<Mesh> m = readMeshFromMemory(test::toGltfJson(cubeDoc()), "model.gltf");
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, test::makeCube().positions);
  EXPECT_EQ(m->faces, test::makeCube().faces);
}

TEST(GltfReader, ExternalBufferAndImageFromAFile) {
  GltfDoc doc = cubeDoc(true);
  doc.json["images"] = {{{"uri", "textures/albedo%20map.png"}}};
  doc.json["textures"] = {{{"source", 0}}};
  doc.json["materials"] = {{{"pbrMetallicRoughness", {{"baseColorTexture", {{"index", 0}}}}}}};
  primitive0(doc)["material"] = 0;
  const std::filesystem::path dir = test::tempDir("gltf_external");
  const std::string json = test::toGltfJson(doc, "cube%20data.bin");
  test::writeFile(dir / "cube.gltf", json);
  test::writeFile(dir / "cube data.bin", doc.bin);

  const Expected<Mesh> m = readMesh((dir / "cube.gltf").string());
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, test::makeCube().faces);
  EXPECT_EQ(m->texture_path, (dir / "textures/albedo map.png").string());

  // The same JSON uploaded in memory does not reach the file system.
  const Expected<Mesh> upload = readMeshFromMemory(json, "upload.gltf");
  ASSERT_FALSE(upload.hasValue());
  EXPECT_EQ(upload.status().code(), StatusCode::kParseError);
  expectMessage(
      upload.status(),
      "upload.gltf: buffers[0].uri refers to the external file 'cube%20data.bin', which in-memory input cannot read");

  std::filesystem::remove(dir / "cube data.bin");
  const Expected<Mesh> missing = readMesh((dir / "cube.gltf").string());
  EXPECT_EQ(missing.status().code(), StatusCode::kIoError);
  expectMessage(missing.status(), "cube.gltf: cannot read buffers[0] file");
}

TEST(GltfReader, NodeTrsTransformsPositionsAndNormals) {
  GltfDoc doc = cubeDoc(true);
  doc.json["nodes"][0]["translation"] = {1, 2, 3};
  doc.json["nodes"][0]["rotation"] = {0, 0, std::sin(M_PI / 4), std::cos(M_PI / 4)};  // 90 degrees about z
  doc.json["nodes"][0]["scale"] = {2, 2, 2};
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  for (int v = 0; v < 8; ++v) {
    const Eigen::RowVector3d p = cube.positions.row(v);
    EXPECT_LT((m->positions.row(v) - Eigen::RowVector3d(1 - 2 * p.y(), 2 + 2 * p.x(), 3 + 2 * p.z())).norm(), 1e-12)
        << "vertex " << v << ": " << m->positions.row(v);
    const Eigen::RowVector3d n = cube.normals.row(v).cast<float>().cast<double>();
    EXPECT_LT((m->normals.row(v) - Eigen::RowVector3d(-n.y(), n.x(), n.z())).norm(), 1e-6) << "normal " << v;
  }
  EXPECT_EQ(m->faces, cube.faces);
}

TEST(GltfReader, ParentAndMirroringMatrixComposeAndReverseWinding) {
  GltfDoc doc = cubeDoc(true);
  doc.json["nodes"][0]["matrix"] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, -1, 0, 0, 5, 0, 1};  // column-major: mirror z, move y
  doc.json["nodes"].push_back({{"translation", {10, 0, 0}}, {"children", {0}}});
  doc.json["scenes"][0]["nodes"] = {1};
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  for (int v = 0; v < 8; ++v) {
    const Eigen::RowVector3d p = cube.positions.row(v);
    EXPECT_EQ(m->positions.row(v), Eigen::RowVector3d(10 + p.x(), 5 + p.y(), -p.z()));
    const Eigen::RowVector3d n = cube.normals.row(v).cast<float>().cast<double>();
    EXPECT_LT((m->normals.row(v) - Eigen::RowVector3d(n.x(), n.y(), -n.z())).norm(), 1e-6);
  }
  EXPECT_EQ(m->faces, reversed(cube.faces));
}

TEST(GltfReader, MeshUsedByTwoNodesAppearsTwice) {
  GltfDoc doc = cubeDoc();
  doc.json["nodes"].push_back({{"mesh", 0}, {"translation", {0, 0, 5}}});
  doc.json["scenes"][0]["nodes"] = {0, 1};
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_EQ(m->numVertices(), 16);
  ASSERT_EQ(m->numFaces(), 24);
  const Mesh cube = test::makeCube();
  EXPECT_EQ(m->faces.bottomRows(12), (cube.faces.array() + 8).matrix());
  EXPECT_EQ(m->positions.row(8 + 6), Eigen::RowVector3d(1, 1, 6));
}

TEST(GltfReader, StripsAndFansAreConvertedAndNonIndexedPrimitivesWork) {
  GltfDoc doc = cubeDoc();
  primitive0(doc).erase("indices");
  primitive0(doc)["mode"] = 5;  // TRIANGLE_STRIP
  Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, (Triangles(6, 3) << 0, 1, 2, 1, 3, 2, 2, 3, 4, 3, 5, 4, 4, 5, 6, 5, 7, 6).finished());
  primitive0(doc)["mode"] = 6;  // TRIANGLE_FAN
  m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, (Triangles(6, 3) << 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 5, 0, 5, 6, 0, 6, 7, 0).finished());
  primitive0(doc).erase("mode");  // default: TRIANGLES
  m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, (Triangles(2, 3) << 0, 1, 2, 3, 4, 5).finished());
}

TEST(GltfReader, PointsAndLinesAreSkipped) {
  GltfDoc doc = cubeDoc();
  nlohmann::json points = primitive0(doc);
  points["mode"] = 0;
  auto& primitives = doc.json["meshes"][0]["primitives"];
  primitives.insert(primitives.begin(), points);
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 8);
  EXPECT_EQ(m->faces, test::makeCube().faces);
  primitives[1]["mode"] = 1;  // LINES
  expectMessage(readGlb(doc).status(), "model.glb: no triangles (the scene has 0 vertices in triangle primitives)");
}

TEST(GltfReader, MissingPositionAndOutOfRangeReferencesAreErrors) {
  GltfDoc doc = cubeDoc();
  primitive0(doc)["attributes"].erase("POSITION");
  expectMessage(readGlb(doc).status(), "model.glb: meshes[0].primitives[0] has no POSITION attribute");

  doc = cubeDoc();
  const uint32_t eight = 8;
  std::memcpy(doc.bin.data() + doc.json["bufferViews"][1]["byteOffset"].get<size_t>() + 4 * 5, &eight, 4);
  expectMessage(readGlb(doc).status(),
                "model.glb: meshes[0].primitives[0]: index 8 out of range (the primitive has 8 vertices)");

  doc = cubeDoc();
  doc.json["accessors"][0]["byteOffset"] = 4;
  expectMessage(readGlb(doc).status(),
                "model.glb: accessors[0] (8 elements from byte 4) extends past the end of bufferViews[0]");

  doc = cubeDoc();
  doc.json["bufferViews"][1]["byteLength"] = 1000;
  expectMessage(readGlb(doc).status(),
                "model.glb: bufferViews[1] (bytes 96 + 1000) extends past the end of buffers[0] (240 bytes)");

  doc = cubeDoc();
  primitive0(doc)["indices"] = 17;
  expectMessage(readGlb(doc).status(),
                "model.glb: meshes[0].primitives[0].indices refers to accessors[17], but the file has 2");

  doc = cubeDoc();
  doc.json["accessors"][0]["type"] = "VEC2";
  expectMessage(readGlb(doc).status(), "accessors[0] has 2 components per element, expected 3");

  doc = cubeDoc();
  doc.json["accessors"][0]["count"] = -3;
  expectMessage(readGlb(doc).status(), "model.glb: accessors[0].count must be a non-negative integer");

  doc = cubeDoc();
  doc.json["accessors"][1]["componentType"] = 5126;
  expectMessage(readGlb(doc).status(), "indices: accessors[1] must have unsigned byte, short or int components");
}

TEST(GltfReader, NormalizedIntegerTexCoordsAndQuantizedPositions) {
  GltfDoc doc = cubeDoc();
  const uint8_t uv[16] = {0, 255, 51, 102, 255, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10};
  primitive0(doc)["attributes"]["TEXCOORD_0"] = doc.addAccessor(doc.addView(uv, 16), 5121, "VEC2", 8, true);
  // KHR_mesh_quantization: positions as plain (not normalized) int16.
  const int16_t xyz[24] = {0, 0, 0, 2, 0, 0, 2, 2, 0, 0, 2, 0, 0, 0, 2, 2, 0, 2, 2, 2, 2, 0, 2, -2};
  primitive0(doc)["attributes"]["POSITION"] = doc.addAccessor(doc.addView(xyz, 48), 5122, "VEC3", 8);
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_TRUE(m->hasUVs());
  EXPECT_EQ(m->uvs.row(0), Eigen::RowVector2d(0, 1));
  EXPECT_EQ(m->uvs.row(1), Eigen::RowVector2d(0.2, 0.4));
  EXPECT_EQ(m->uvs.row(2), Eigen::RowVector2d(1, 0));
  EXPECT_EQ(m->positions.row(6), Eigen::RowVector3d(2, 2, 2));
  EXPECT_EQ(m->positions.row(7), Eigen::RowVector3d(0, 2, -2));
}

TEST(GltfReader, PrimitivesWithoutUVsGetZeroUVsAndNormalsNeedEveryPrimitive) {
  GltfDoc doc = cubeDoc(true);
  nlohmann::json bare = primitive0(doc);
  bare["attributes"].erase("TEXCOORD_0");
  bare["attributes"].erase("NORMAL");
  doc.json["meshes"][0]["primitives"].push_back(bare);
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_EQ(m->numVertices(), 16);
  ASSERT_TRUE(m->hasUVs());
  EXPECT_EQ(m->face_uvs, m->faces);
  EXPECT_EQ(m->uvs.bottomRows(8), TexCoords::Zero(8, 2));
  EXPECT_TRUE(m->uvs.topRows(8).isApprox(test::withVertexAttributes(test::makeCube()).uvs, 1e-7));
  EXPECT_FALSE(m->hasNormals());
}

TEST(GltfReader, DracoCompressedPrimitiveIsDecoded) {
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  Mesh stored = cube;
  stored.uvs.col(1) = (1.0 - cube.uvs.col(1).array()).matrix();  // toDrc flips v; glTF keeps it as is
  const std::string drc = test::toDrc(stored);                   // unique ids: position 0, texcoord 1, normal 2
  GltfDoc doc;
  doc.json = {{"asset", {{"version", "2.0"}}},
              {"extensionsUsed", {"KHR_draco_mesh_compression"}},
              {"extensionsRequired", {"KHR_draco_mesh_compression"}},
              {"scene", 0},
              {"scenes", {{{"nodes", {0}}}}},
              {"nodes", {{{"mesh", 0}, {"translation", {0, 0, 2}}}}}};
  const int view = doc.addView(drc.data(), drc.size());
  // Accessors without bufferView: the data is in the Draco stream (index accessor included).
  const int position = doc.addAccessor(-1, 5126, "VEC3", 8);
  const int texcoord = doc.addAccessor(-1, 5126, "VEC2", 8);
  const int normal = doc.addAccessor(-1, 5126, "VEC3", 8);
  const int indices = doc.addAccessor(-1, 5125, "SCALAR", 36);
  nlohmann::json draco = {{"bufferView", view}, {"attributes", {{"POSITION", 0}, {"TEXCOORD_0", 1}, {"NORMAL", 2}}}};
  nlohmann::json primitive = {{"attributes", {{"POSITION", position}, {"TEXCOORD_0", texcoord}, {"NORMAL", normal}}},
                              {"indices", indices},
                              {"extensions", {{"KHR_draco_mesh_compression", draco}}}};
  doc.json["meshes"] = {{{"primitives", {primitive}}}};

  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->positions, (cube.positions.array().rowwise() + Eigen::Array3d(0, 0, 2).transpose()).matrix());
  EXPECT_EQ(m->faces, cube.faces);
  ASSERT_TRUE(m->hasUVs());
  EXPECT_TRUE(m->uvs.isApprox(cube.uvs, 1e-7)) << m->uvs;
  ASSERT_TRUE(m->hasNormals());
  EXPECT_TRUE(m->normals.isApprox(cube.normals, 1e-6));

  doc.json["bufferViews"][0]["byteLength"] = drc.size() / 2;
  expectMessage(readGlb(doc).status(), "model.glb: meshes[0].primitives[0]: Draco decoding failed");
  doc.json["bufferViews"][0]["byteLength"] = drc.size();
  doc.json["meshes"][0]["primitives"][0]["extensions"]["KHR_draco_mesh_compression"]["attributes"]["NORMAL"] = 9;
  expectMessage(readGlb(doc).status(),
                "model.glb: meshes[0].primitives[0]: the Draco mesh has no NORMAL attribute with id 9");
}

TEST(GltfReader, EmptyGarbageTruncatedAndNonFiniteInputAreRejected) {
  expectMessage(readGltfFromMemory("", "empty.glb").status(), "empty.glb: empty glTF data");
  expectMessage(readMeshFromMemory("", "empty.glb").status(), "empty.glb: the file is empty");
  expectMessage(readMeshFromMemory(std::string("glTF\x02\0\0\0garbage", 15), "short.glb").status(),
                "short.glb: GLB file of 15 bytes is too short");
  const std::string glb = test::toGlb(test::makeCube());
  expectMessage(readMeshFromMemory(std::string_view(glb).substr(0, glb.size() - 10), "cut.glb").status(),
                "cut.glb: GLB header declares " + std::to_string(glb.size()) + " bytes, but the file has " +
                    std::to_string(glb.size() - 10));
  expectMessage(readMeshFromMemory("{\"asset\": {\"version\": \"2.0\"}", "broken.gltf").status(),
                "broken.gltf: invalid JSON: ");
  expectMessage(readMeshFromMemory("{\"asset\": {\"version\": \"1.0\"}}", "old.gltf").status(),
                "old.gltf: glTF version 1.0 is not supported");
  expectMessage(readMeshFromMemory("{\"asset\": {\"version\": \"2.0\"}}", "nothing.gltf").status(),
                "nothing.gltf: no triangles");
  expectMessage(readMeshFromMemory("[1, 2]", "array.gltf").status(), "array.gltf: the glTF JSON is not an object");
  const std::string deep = std::string(200000, '[') + std::string(200000, ']');
  expectMessage(readMeshFromMemory(deep, "deep.gltf").status(), "deep.gltf: invalid JSON: JSON nested deeper than 64");

  Mesh cube = test::makeCube();
  cube.positions(3, 0) = std::numeric_limits<double>::infinity();
  expectMessage(readMeshFromMemory(test::toGlb(cube), "inf.glb").status(),
                "inf.glb: vertex 3 has a non-finite coordinate");
}

TEST(GltfReader, SparseAccessorsAndMeshoptAreNotSupported) {
  GltfDoc doc = cubeDoc();
  doc.json["accessors"][0]["sparse"] = {
      {"count", 1}, {"indices", {{"bufferView", 1}, {"componentType", 5125}}}, {"values", {{"bufferView", 0}}}};
  Expected<Mesh> m = readGlb(doc);
  EXPECT_EQ(m.status().code(), StatusCode::kUnimplemented);
  expectMessage(m.status(), "model.glb: accessors[0] is sparse, which is not supported");
  doc = cubeDoc();
  doc.json["extensionsRequired"] = {"EXT_meshopt_compression"};
  m = readGlb(doc);
  EXPECT_EQ(m.status().code(), StatusCode::kUnimplemented);
  expectMessage(m.status(), "model.glb: required extension EXT_meshopt_compression is not supported");
}

TEST(GltfReader, SceneSelection) {
  GltfDoc doc = cubeDoc();
  doc.json["nodes"].push_back({{"mesh", 0}, {"translation", {3, 0, 0}}});
  doc.json["scenes"].push_back({{"nodes", {1}}});
  doc.json["scene"] = 1;
  Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 8);
  EXPECT_EQ(m->positions(0, 0), 3);
  doc.json.erase("scene");  // no default: every scene
  m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 16);
  doc.json.erase("scenes");  // no scenes: every root node
  doc.json["nodes"][0]["children"] = {1};
  m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->numVertices(), 16);
  EXPECT_EQ(m->positions(8, 0), 3);
}

TEST(GltfReader, NodeCyclesAndBadReferencesAreErrors) {
  GltfDoc doc = cubeDoc();
  doc.json["nodes"][0]["children"] = {0};
  expectMessage(readGlb(doc).status(), "model.glb: nodes[0] is reached twice");
  doc = cubeDoc();
  doc.json["nodes"][0]["mesh"] = 4;
  expectMessage(readGlb(doc).status(), "model.glb: nodes[0] refers to meshes[4], but the file has 1");
  doc = cubeDoc();
  doc.json["nodes"][0]["matrix"] = {1, 2, 3};
  expectMessage(readGlb(doc).status(), "model.glb: nodes[0].matrix must be an array of 16 numbers");
}

// ---------------------------------------------------------------------------------------------
// Hostile files: counts that lie about the bytes behind them, and structure that repeats. The
// reads run under test::runWithMemoryCap (1 GB of address space beyond the test process), so a
// reader that allocates from a lying count fails with "out of memory" instead of the refusal.

Status readCapped(const std::string& bytes, const std::string& name, const MeshReadOptions& options = {}) {
  const test::CappedRun r = test::runWithMemoryCap([&] { return readMeshFromMemory(bytes, name, options).status(); });
  EXPECT_TRUE(r.exited) << r.how;
  return r.status();
}

TEST(GltfReader, IndexCountWithoutBufferViewIsCheckedAgainstTheInputBeforeAllocating) {
  // The reported file: indices without a bufferView (all zeros by the spec) claiming 300 million
  // elements, under 3 * max_faces + 2. The reader allocated 2.4 GB of doubles, then accepted 100
  // million degenerate triangles (5.6 GB and 57 s for 500 bytes).
  GltfDoc doc = cubeDoc();
  doc.json["accessors"][1].erase("bufferView");
  doc.json["accessors"][1]["count"] = 300000000;
  const std::string glb = test::toGlbBytes(doc);
  const Status s = readCapped(glb, "model.glb");
  EXPECT_EQ(s.code(), StatusCode::kParseError) << s.message();
  expectMessage(s,
                "model.glb: accessors[1] has no bufferView but claims 300000000 elements (1200000000 bytes), "
                "more than the whole " +
                    std::to_string(glb.size()) + "-byte input could hold");

  // POSITION likewise (49 million vertices, under max_vertices).
  doc = cubeDoc();
  doc.json["accessors"][0].erase("bufferView");
  doc.json["accessors"][0]["count"] = 49000000;
  expectMessage(readCapped(test::toGlbBytes(doc), "model.glb"),
                "model.glb: accessors[0] has no bufferView but claims 49000000 elements (588000000 bytes)");

  // What the spec means by it still works: a small accessor without bufferView reads as zeros.
  doc = cubeDoc();
  primitive0(doc)["attributes"]["TEXCOORD_0"] = doc.addAccessor(-1, 5126, "VEC2", 8);
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->uvs, TexCoords::Zero(8, 2));
}

TEST(GltfReader, AccessorCountIsCheckedAgainstItsBufferViewBeforeAllocating) {
  // The same lie with a bufferView: the count was checked against it only after allocating
  // count x components doubles (2.5 GB and 5 s for the indices, 1.3 GB for 49M positions).
  GltfDoc doc = cubeDoc();
  doc.json["accessors"][1]["count"] = 300000000;
  Status s = readCapped(test::toGlbBytes(doc), "model.glb");
  EXPECT_EQ(s.code(), StatusCode::kParseError) << s.message();
  expectMessage(s,
                "model.glb: accessors[1] (300000000 elements from byte 0) extends past the end of "
                "bufferViews[1] (144 bytes)");
  doc = cubeDoc();
  doc.json["accessors"][0]["count"] = 49000000;
  s = readCapped(test::toGlbBytes(doc), "model.glb");
  EXPECT_EQ(s.code(), StatusCode::kParseError) << s.message();
  expectMessage(s, "model.glb: accessors[0] (49000000 elements from byte 0) extends past the end of bufferViews[0]");
}

TEST(GltfReader, IndexLimitIsWhatRemainsOfMaxFaces) {
  // The second cube's 36 indices cannot fit in the 3 triangles left under max_faces = 15, and
  // are refused before they are read (they were read against 3 * 15 + 2 before).
  GltfDoc doc = cubeDoc();
  doc.json["meshes"][0]["primitives"].push_back(primitive0(doc));
  MeshReadOptions options;
  options.max_faces = 15;
  const Expected<Mesh> m = readMeshFromMemory(test::toGlbBytes(doc), "model.glb", options);
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(), "model.glb: accessors[1] has 36 elements, more than the limit of 11 (MeshReadOptions)");
  options.max_faces = 24;
  EXPECT_TRUE(readMeshFromMemory(test::toGlbBytes(doc), "model.glb", options).hasValue());
}

// The cube at the end of a chain of `n` nodes, each the only child of the previous one
// and each moving its subtree by (1, 0, 0).
GltfDoc chainDoc(int n) {
  GltfDoc doc = cubeDoc();
  doc.json["nodes"] = nlohmann::json::array();
  for (int i = 0; i < n; ++i) {
    nlohmann::json node = {{"translation", {1, 0, 0}}};
    if (i + 1 < n) node["children"] = {i + 1};
    doc.json["nodes"].push_back(node);
  }
  doc.json["nodes"][n - 1]["mesh"] = 0;
  return doc;
}

TEST(GltfReader, DeepNodeChainIsWalkedWithoutRecursion) {
  // 200,000 nested nodes overflowed the stack of the recursive walk (SIGSEGV); the child process
  // keeps a crash from taking the test binary down.
  const int n = 200000;
  const std::string glb = test::toGlbBytes(chainDoc(n));
  const test::CappedRun r = test::runWithMemoryCap([&]() -> Status {
    const Expected<Mesh> m = readMeshFromMemory(glb, "chain.glb");
    if (!m.hasValue()) return m.status();
    // Every translation of the chain composes into the world transform.
    if (m->numVertices() != 8 || m->positions(6, 0) != n + 1.0 || m->positions(6, 1) != 1.0)
      return invalidArgument("wrong positions: vertex 6 at x = " + std::to_string(m->positions(6, 0)));
    return Status::ok();
  });
  ASSERT_TRUE(r.exited) << r.how;
  EXPECT_EQ(r.code, StatusCode::kOk) << r.message;

  GltfDoc cycle = chainDoc(n);
  cycle.json["nodes"][n - 1]["children"] = {0};
  const Status s = readCapped(test::toGlbBytes(cycle), "cycle.glb");
  expectMessage(s, "cycle.glb: nodes[0] is reached twice (glTF nodes must form trees)");
}

TEST(GltfReader, PrimitivesFollowTheNodesInDepthFirstPreOrder) {
  // 0 -> (1 -> 2), 3, each node with the cube: its block of 8 vertices shows where each node went.
  GltfDoc doc = cubeDoc();
  doc.json["nodes"] = {{{"mesh", 0}, {"translation", {1, 0, 0}}, {"children", {1, 3}}},
                       {{"mesh", 0}, {"translation", {0, 10, 0}}, {"children", {2}}},
                       {{"mesh", 0}, {"translation", {0, 0, 100}}},
                       {{"mesh", 0}, {"translation", {0, 20, 0}}}};
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  ASSERT_EQ(m->numVertices(), 32);
  EXPECT_EQ(m->positions.row(0), Eigen::RowVector3d(1, 0, 0));
  EXPECT_EQ(m->positions.row(8), Eigen::RowVector3d(1, 10, 0));
  EXPECT_EQ(m->positions.row(16), Eigen::RowVector3d(1, 10, 100));
  EXPECT_EQ(m->positions.row(24), Eigen::RowVector3d(1, 20, 0));
  doc.json["nodes"][1]["children"] = {2, "two"};  // checked where the walk gets to it
  expectMessage(readGlb(doc).status(), "model.glb: nodes[1].children must hold node indices");
}

TEST(GltfReader, ScenesReusingOneTreeAreRefusedInsteadOfWalkedQuadratically) {
  // 2,000 scenes (no default scene: all are walked) listing node 0, whose 1,999 children are
  // empty: 4 million visits from 30 KB. 20,000 x 20,000 (450 KB) took 242 s.
  GltfDoc doc = cubeDoc();
  doc.json.erase("scene");
  doc.json["scenes"] = nlohmann::json::array();
  for (int i = 0; i < 2000; ++i) doc.json["scenes"].push_back({{"nodes", {0}}});
  for (int i = 1; i < 2000; ++i) {
    doc.json["nodes"][0]["children"].push_back(i);
    doc.json["nodes"].push_back(nlohmann::json::object());
  }
  const Expected<Mesh> m = readGlb(doc);
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(), "model.glb: the scenes reach nodes and primitives more than ");
  // Reuse that produces geometry is paid for by it (and bounded by MeshReadOptions).
  doc.json["nodes"][0].erase("children");
  const Expected<Mesh> instanced = readGlb(doc);
  ASSERT_TRUE(instanced.hasValue()) << instanced.status().toString();
  EXPECT_EQ(instanced->numVertices(), 2000 * 8);
}

TEST(GltfReader, ExternalBuffersAreReadOnlyUpToTheirByteLength) {
  GltfDoc doc = cubeDoc();
  const std::filesystem::path dir = test::tempDir("gltf_external_length");
  test::writeFile(dir / "cube.gltf", test::toGltfJson(doc, "cube.bin"));
  test::writeFile(dir / "cube.bin", doc.bin + std::string(1000, 'x'));  // longer than byteLength
  Expected<Mesh> m = readMesh((dir / "cube.gltf").string());
  ASSERT_TRUE(m.hasValue()) << m.status().toString();
  EXPECT_EQ(m->faces, test::makeCube().faces);

  test::writeFile(dir / "cube.bin", doc.bin.substr(0, 100));
  m = readMesh((dir / "cube.gltf").string());
  EXPECT_EQ(m.status().code(), StatusCode::kParseError);
  expectMessage(m.status(), "cube.gltf: buffers[0] file '" + (dir / "cube.bin").string() +
                                "' has 100 bytes, fewer than its byteLength 240");

  // A device that never ends was read until memory ran out.
  test::writeFile(dir / "zero.gltf", test::toGltfJson(doc, "/dev/zero"));
  const test::CappedRun r = test::runWithMemoryCap([&] { return readMesh((dir / "zero.gltf").string()).status(); });
  ASSERT_TRUE(r.exited) << r.how;
  EXPECT_EQ(r.code, StatusCode::kIoError) << r.message;
  expectMessage(r.status(), "zero.gltf: cannot read buffers[0] file '/dev/zero'");
}

TEST(GltfReader, DracoPrimitiveDeclaringHugeCountsIsRefusedBeforeDecoding) {
  // 58 bytes of Draco claiming 90 million faces: Draco's edgebreaker decoder sized its corner
  // table from the claim (2.2 GB) before finding no data.
  GltfDoc doc = cubeDoc();
  const std::string drc = test::dracoEdgebreakerClaiming(45000000, 90000000);
  const int view = doc.addView(drc.data(), drc.size());
  primitive0(doc)["extensions"]["KHR_draco_mesh_compression"] = {{"bufferView", view},
                                                                 {"attributes", {{"POSITION", 0}}}};
  const Status s = readCapped(test::toGlbBytes(doc), "model.glb");
  EXPECT_EQ(s.code(), StatusCode::kResourceExhausted) << s.message();
  expectMessage(s,
                "model.glb: meshes[0].primitives[0]: the Draco header declares 90000000 faces in 32 bytes of "
                "data, more than 256 per byte");
}

}  // namespace
}  // namespace flexi
