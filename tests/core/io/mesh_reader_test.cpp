#include "core/io/mesh_reader.h"

#include <gtest/gtest.h>

#include <cmath>
#include <functional>

#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::expectMessage;
using test::PlyEncoding;

// The cube plus a duplicate of vertex 0 (index 8), an unreferenced vertex (9) and a zero-area
// face using the duplicate: what every reader must keep exactly as written.
Mesh cubeWithExtras() {
  const Mesh cube = test::makeCube();
  Mesh m;
  m.positions.resize(10, 3);
  m.positions.topRows(8) = cube.positions;
  m.positions.row(8) = cube.positions.row(0);
  m.positions.row(9) << 5, 6, 7;
  m.faces.resize(13, 3);
  m.faces.topRows(12) = cube.faces;
  m.faces.row(12) << 0, 8, 1;
  return m;
}

struct Writer {
  const char* file;  // name of the written file; its extension selects the reader
  std::function<std::string(const Mesh&)> write;
};

const std::vector<Writer>& writers() {
  static const std::vector<Writer> kWriters = {
      {"mesh.obj", test::toObj},
      {"mesh_ascii.ply", [](const Mesh& m) { return test::toPly(m, PlyEncoding::kAscii); }},
      {"mesh_little_endian.ply", [](const Mesh& m) { return test::toPly(m, PlyEncoding::kBinaryLittleEndian); }},
      {"mesh_big_endian.ply", [](const Mesh& m) { return test::toPly(m, PlyEncoding::kBinaryBigEndian); }},
      {"mesh.off", test::toOff},
      {"mesh.glb", test::toGlb},
      {"mesh.gltf", [](const Mesh& m) { return test::toGltfJson(test::toGltfDoc(m)); }},
      {"mesh.drc", test::toDrc},
  };
  return kWriters;
}

TEST(MeshReader, FormatFromName) {
  EXPECT_EQ(meshFormatFromName("a/b/mesh.OBJ"), MeshFormat::kObj);
  EXPECT_EQ(meshFormatFromName(".ply"), MeshFormat::kPly);
  EXPECT_EQ(meshFormatFromName("off"), MeshFormat::kOff);
  EXPECT_EQ(meshFormatFromName("scene.gltf"), MeshFormat::kGltf);
  EXPECT_EQ(meshFormatFromName("Scene.GlB"), MeshFormat::kGlb);
  EXPECT_EQ(meshFormatFromName("x.drc"), MeshFormat::kDraco);
  EXPECT_EQ(meshFormatFromName("mesh.stl"), MeshFormat::kUnknown);
  EXPECT_EQ(meshFormatFromName("dir.obj/mesh"), MeshFormat::kUnknown);
  EXPECT_EQ(meshFormatFromName(""), MeshFormat::kUnknown);
}

TEST(MeshReader, FormatFromMagic) {
  EXPECT_EQ(meshFormatFromMagic("ply\nformat ascii 1.0\n"), MeshFormat::kPly);
  EXPECT_EQ(meshFormatFromMagic("ply\r\nformat ascii 1.0\r\n"), MeshFormat::kPly);
  EXPECT_EQ(meshFormatFromMagic("plyfoo\n"), MeshFormat::kUnknown);
  EXPECT_EQ(meshFormatFromMagic("OFF\n3 1 0\n"), MeshFormat::kOff);
  EXPECT_EQ(meshFormatFromMagic("\n  COFF 3 1 0\n"), MeshFormat::kOff);
  EXPECT_EQ(meshFormatFromMagic("NOFF#x\n"), MeshFormat::kOff);
  EXPECT_EQ(meshFormatFromMagic("OFFICE\n"), MeshFormat::kUnknown);
  EXPECT_EQ(meshFormatFromMagic("glTF\x02"), MeshFormat::kGlb);
  EXPECT_EQ(meshFormatFromMagic("DRACO\x02\x02"), MeshFormat::kDraco);
  EXPECT_EQ(meshFormatFromMagic("v 0 0 0\n"), MeshFormat::kUnknown);
  EXPECT_EQ(meshFormatFromMagic(""), MeshFormat::kUnknown);
}

TEST(MeshReader, EveryFormatRoundTripsTheSameCubeWithDuplicateUnreferencedAndDegenerateElements) {
  const Mesh expected = cubeWithExtras();
  const std::filesystem::path dir = test::tempDir("round_trip");
  for (const Writer& w : writers()) {
    SCOPED_TRACE(w.file);
    test::writeFile(dir / w.file, w.write(expected));
    const Expected<Mesh> m = readMesh((dir / w.file).string());
    ASSERT_TRUE(m.hasValue()) << m.status().toString();
    EXPECT_EQ(m->positions, expected.positions);
    EXPECT_EQ(m->faces, expected.faces);
    EXPECT_EQ(m->source_face.size(), 0);
  }
}

TEST(MeshReader, UnknownExtensionFallsBackToMagicBytes) {
  const Mesh cube = test::makeCube();
  const std::filesystem::path dir = test::tempDir("magic");
  const std::pair<const char*, std::string> files[] = {{"cube.mesh", test::toPly(cube, PlyEncoding::kBinaryBigEndian)},
                                                       {"cube.data", test::toOff(cube)},
                                                       {"cube.bin", test::toGlb(cube)},
                                                       {"cube", test::toDrc(cube)}};
  for (const auto& [file, bytes] : files) {
    test::writeFile(dir / file, bytes);
    const Expected<Mesh> m = readMesh((dir / file).string());
    ASSERT_TRUE(m.hasValue()) << file << ": " << m.status().toString();
    EXPECT_EQ(m->faces, cube.faces) << file;
  }
  test::writeFile(dir / "cube.txt", test::toObj(cube));
  const Expected<Mesh> obj = readMesh((dir / "cube.txt").string());
  ASSERT_FALSE(obj.hasValue());
  EXPECT_EQ(obj.status().code(), StatusCode::kInvalidArgument);
  expectMessage(obj.status(), "cube.txt: unknown mesh format");
  // In memory, with no hint at all.
  const Expected<Mesh> ply = readMeshFromMemory(test::toPly(cube, PlyEncoding::kAscii), "");
  ASSERT_TRUE(ply.hasValue()) << ply.status().toString();
}

TEST(MeshReader, MemoryInputIsNamedByAFileNameHint) {
  expectMessage(readMeshFromMemory("v 0 0 0\nv nan 0 0\n", "uploads/cow.obj").status(),
                "uploads/cow.obj:2: vertex coordinate 'nan'");
  expectMessage(readMeshFromMemory("v 0 0 0\nv nan 0 0\n", "obj").status(), "<memory>:2: vertex coordinate 'nan'");
  expectMessage(readMeshFromMemory("v 0 0 0\nv nan 0 0\n", ".OBJ").status(), "<memory>:2: vertex coordinate 'nan'");
}

TEST(MeshReader, MissingFilesAndDirectoriesAreIoErrors) {
  const std::filesystem::path dir = test::tempDir("missing");
  const Expected<Mesh> m = readMesh((dir / "nope.obj").string());
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kIoError);
  expectMessage(m.status(), (dir / "nope.obj").string() + ": cannot open file (No such file or directory)");
  const Expected<Mesh> d = readMesh(dir.string());
  EXPECT_EQ(d.status().code(), StatusCode::kIoError);
  expectMessage(d.status(), "is a directory");
}

TEST(MeshReader, EveryFormatRejectsEmptyInput) {
  for (const Writer& w : writers()) {
    const Expected<Mesh> m = readMeshFromMemory("", w.file);
    ASSERT_FALSE(m.hasValue()) << w.file;
    EXPECT_EQ(m.status().message(), std::string(w.file) + ": the file is empty");
  }
}

TEST(MeshReader, EveryFormatRejectsNonFiniteCoordinates) {
  for (double bad : {std::nan(""), std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}) {
    Mesh cube = test::makeCube();
    cube.positions(6, 2) = bad;
    for (const Writer& w : writers()) {
      const Expected<Mesh> m = readMeshFromMemory(w.write(cube), w.file);
      ASSERT_FALSE(m.hasValue()) << w.file << " accepted " << bad;
      EXPECT_EQ(m.status().message().rfind(w.file, 0), 0u) << m.status().message();
      // Text formats say where the number is; the others name the vertex.
      const bool text = std::string(w.file) == "mesh.obj" || std::string(w.file) == "mesh.off" ||
                        std::string(w.file) == "mesh_ascii.ply";
      if (!text)
        expectMessage(m.status(), "vertex 6 has a non-finite coordinate");
      else if (std::string(w.file) != "mesh_ascii.ply")
        expectMessage(m.status(), "is not a finite number");
    }
  }
}

TEST(MeshReader, EveryFormatRejectsVerticesWithoutFaces) {
  Mesh cube = test::makeCube();
  Mesh no_faces = cube;
  no_faces.faces.resize(0, 3);
  const std::pair<const char*, std::string> inputs[] = {
      {"zero.obj", test::toObj(no_faces)},
      {"zero.ply", test::toPly(no_faces, PlyEncoding::kBinaryLittleEndian)},
      {"zero.off", test::toOff(no_faces)}};
  for (const auto& [file, bytes] : inputs) {
    const Expected<Mesh> m = readMeshFromMemory(bytes, file);
    ASSERT_FALSE(m.hasValue()) << file;
    EXPECT_EQ(m.status().message().rfind(file, 0), 0u) << m.status().message();
    expectMessage(m.status(), file[6] == 'b' ? "no faces" : "0 faces");
  }
  // glTF: the vertices as a POINTS primitive.
  test::GltfDoc doc = test::toGltfDoc(cube);
  doc.json["meshes"][0]["primitives"][0]["mode"] = 0;
  expectMessage(readMeshFromMemory(test::toGlbBytes(doc), "zero.glb").status(),
                "zero.glb: no triangles (the scene has 0 vertices in triangle primitives)");
  // Draco: the encoder accepts a mesh without faces (required: otherwise this case tests nothing),
  // but what it writes does not decode; the reader must not produce a mesh from it.
  draco::Mesh dm;
  dm.set_num_points(8);
  draco::GeometryAttribute ga;
  ga.Init(draco::GeometryAttribute::POSITION, nullptr, 3, draco::DT_FLOAT32, false, 12, 0);
  dm.AddAttribute(ga, true, 8);
  draco::Encoder encoder;
  encoder.SetEncodingMethod(draco::MESH_SEQUENTIAL_ENCODING);
  draco::EncoderBuffer buffer;
  const draco::Status encoded = encoder.EncodeMeshToBuffer(dm, &buffer);
  ASSERT_TRUE(encoded.ok()) << "the Draco encoder refused a mesh without faces: " << encoded.error_msg_string();
  ASSERT_GT(buffer.size(), 0u);
  const Expected<Mesh> m = readMeshFromMemory(std::string_view(buffer.data(), buffer.size()), "zero.drc");
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().message().rfind("zero.drc: ", 0), 0u) << m.status().message();
}

// ../shared/data meshes with the vertex / triangle counts of ../shared/data/SOURCES.md.
TEST(MeshReader, SharedDataMeshesHaveTheDocumentedCounts) {
  if (!std::filesystem::is_directory(FLEXI_SHARED_DATA_DIR "/meshes"))
    GTEST_SKIP() << "shared data not found at " FLEXI_SHARED_DATA_DIR;
  struct Case {
    const char* file;
    int32_t vertices, triangles;
    bool uvs, normals;
    const char* texture;  // expected texture_path file name, "" for none
  };
  const Case cases[] = {
      {"spot/spot_triangulated.obj", 2930, 5856, true, false, ""},
      {"bob/bob_tri.obj", 5344, 10688, true, true, "bob_diffuse.png"},
      {"duck/Duck.glb", 2399, 4212, true, true, ""},
      {"duck/duck.obj", 2399, 4212, true, true, "duck_texture.png"},
      {"mug/mug.obj", 12272, 24544, true, true, "mug.png"},
      {"cesium_man/CesiumMan.glb", 3273, 4672, true, true, ""},
      {"cesium_man/CesiumMan_bindpose.obj", 3273, 4672, true, true, "CesiumMan_texture.jpg"},
      {"cesium_milk_truck/CesiumMilkTruck.glb", 4823, 3624, true, true, ""},
      {"lee_perry_smith/LeePerrySmith.glb", 9279, 17684, true, true, ""},
      {"lee_perry_smith/LeePerrySmith.obj", 9279, 17684, true, true, ""},
      {"shoe/MaterialsVariantsShoe.obj", 13540, 22700, true, true, ""},
      {"stanford_bunny/stanford-bunny.obj", 35947, 69451, false, false, ""},
      {"igea/igea.ply", 134345, 268686, false, false, ""},
      {"human_figure/man.off", 17495, 34986, false, false, ""},
      {"cow_viewpoint/cow.obj", 2903, 5804, false, false, ""},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.file);
    const std::string path = test::sharedMeshPath(c.file);
    if (!std::filesystem::exists(path)) {
      ADD_FAILURE() << "missing " << path;
      continue;
    }
    const Expected<Mesh> m = readMesh(path);
    ASSERT_TRUE(m.hasValue()) << m.status().toString();
    EXPECT_EQ(m->numVertices(), c.vertices);
    EXPECT_EQ(m->numFaces(), c.triangles);
    EXPECT_EQ(m->hasUVs(), c.uvs);
    EXPECT_EQ(m->hasNormals(), c.normals);
    EXPECT_EQ(std::filesystem::path(m->texture_path).filename().string(), c.texture);
    if (*c.texture) {
      EXPECT_EQ(m->texture_path, (std::filesystem::path(path).parent_path() / c.texture).lexically_normal().string());
    }
  }
}

TEST(MeshReader, DuckObjConversionMatchesTheGlb) {
  // duck.obj was converted from Duck.glb with the node transform applied and vt = (u, 1 - v), so
  // reading both must give the same positions (float precision), faces, and UVs.
  const std::string glb_path = test::sharedMeshPath("duck/Duck.glb");
  if (!std::filesystem::exists(glb_path)) GTEST_SKIP() << "shared data not found";
  const Expected<Mesh> glb = readMesh(glb_path);
  const Expected<Mesh> obj = readMesh(test::sharedMeshPath("duck/duck.obj"));
  ASSERT_TRUE(glb.hasValue()) << glb.status().toString();
  ASSERT_TRUE(obj.hasValue()) << obj.status().toString();
  EXPECT_EQ(glb->faces, obj->faces);
  const double scale = (glb->positions.colwise().maxCoeff() - glb->positions.colwise().minCoeff()).norm();
  EXPECT_LT((glb->positions - obj->positions).cwiseAbs().maxCoeff(), 1e-5 * scale);
  ASSERT_EQ(obj->uvs.rows(), glb->uvs.rows());
  Eigen::MatrixXd obj_corner_uvs(3 * obj->numFaces(), 2), glb_corner_uvs(3 * glb->numFaces(), 2);
  for (int32_t f = 0; f < obj->numFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      obj_corner_uvs.row(3 * f + k) = obj->uvs.row(obj->face_uvs(f, k));
      glb_corner_uvs.row(3 * f + k) = glb->uvs.row(glb->face_uvs(f, k));
    }
  EXPECT_LT((obj_corner_uvs - glb_corner_uvs).cwiseAbs().maxCoeff(), 1e-5);
}

}  // namespace
}  // namespace flexi
