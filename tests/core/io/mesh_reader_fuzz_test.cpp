// Robustness: truncated and corrupted files of every format must give either a mesh that passes
// validateMesh() or an error naming the input, never a crash (run this under AddressSanitizer
// too). Deterministic: fixed seeds, about 200 cases per format.

#include <gtest/gtest.h>

#include <random>

#include "core/io/mesh_reader.h"
#include "tests/core/io/io_test_util.h"

namespace flexi {
namespace {

using test::PlyEncoding;

struct Seed {
  std::string name;   // also the format hint
  std::string bytes;  // a valid file
};

std::vector<Seed> seeds() {
  const Mesh cube = test::withVertexAttributes(test::makeCube());
  std::vector<Seed> s;
  s.push_back({"seed.obj", test::readFileBytes(test::fixturePath("textured_quad.obj")) +
                               test::readFileBytes(test::fixturePath("negative_indices.obj")) +
                               test::readFileBytes(test::fixturePath("nonconvex_polygon.obj"))});
  s.push_back({"seed_ascii.ply", test::readFileBytes(test::fixturePath("quad_with_uvs_and_normals.ply"))});
  s.push_back({"seed_little_endian.ply", test::toPly(cube, PlyEncoding::kBinaryLittleEndian)});
  s.push_back({"seed_big_endian.ply", test::toPly(cube, PlyEncoding::kBinaryBigEndian)});
  s.push_back({"seed.off", test::readFileBytes(test::fixturePath("colored_polygons.off"))});
  test::GltfDoc doc = test::toGltfDoc(cube);
  doc.json["nodes"].push_back({{"mesh", 0}, {"translation", {1, 2, 3}}, {"rotation", {0, 0.6, 0, 0.8}}});
  doc.json["scenes"][0]["nodes"].push_back(1);
  s.push_back({"seed.glb", test::toGlbBytes(doc)});
  s.push_back({"seed.gltf", test::toGltfJson(doc)});
  s.push_back({"seed.drc", test::toDrc(cube)});
  return s;
}

void expectMeshOrError(const std::string& bytes, const std::string& name, const std::string& what, int* accepted) {
  const Expected<Mesh> m = readMeshFromMemory(bytes, name);
  if (m.hasValue()) {
    const Status s = validateMesh(*m);
    EXPECT_TRUE(s) << what << ": accepted an invalid mesh: " << s.message();
    ++*accepted;
  } else {
    EXPECT_EQ(m.status().message().rfind(name, 0), 0u)
        << what << ": error does not name the input: " << m.status().message();
  }
}

TEST(MeshReaderFuzz, TruncatedAndCorruptedFilesNeverCrash) {
  const std::vector<Seed> all = seeds();
  for (size_t f = 0; f < all.size(); ++f) {
    const Seed& seed = all[f];
    SCOPED_TRACE(seed.name);
    const Expected<Mesh> original = readMeshFromMemory(seed.bytes, seed.name);
    ASSERT_TRUE(original.hasValue()) << original.status().toString();

    int accepted = 0, cases = 0;
    const size_t step = std::max<size_t>(1, seed.bytes.size() / 100);
    for (size_t cut = 0; cut < seed.bytes.size(); cut += step, ++cases)
      expectMeshOrError(seed.bytes.substr(0, cut), seed.name, "truncated at " + std::to_string(cut), &accepted);
    const int truncations_accepted = accepted;

    std::mt19937 rng(static_cast<uint32_t>(1234 + f));
    const char interesting[] = {'\0', '\xff', '\x7f', '\x80', '0', '9', '-', '.', ' ', '\n', '/', 'e', '"', '{', ']'};
    for (int i = 0; i < 100; ++i, ++cases) {
      std::string bytes = seed.bytes;
      const int flips = 1 + static_cast<int>(rng() % 4);
      std::string what = "flipped";
      for (int k = 0; k < flips; ++k) {
        const size_t at = rng() % bytes.size();
        bytes[at] = rng() % 2 ? static_cast<char>(rng() % 256) : interesting[rng() % sizeof interesting];
        what += ' ';
        what += std::to_string(at);
      }
      expectMeshOrError(bytes, seed.name, what, &accepted);
    }
    EXPECT_GE(cases, 150);
    // The cuts must mostly be rejected (a cut text file can still be a smaller valid mesh).
    EXPECT_LT(truncations_accepted, cases / 2) << seed.name;
  }
}

}  // namespace
}  // namespace flexi
