#pragma once
// Helpers for the core/export tests: small real PNG/JPEG textures (encoded by OpenImageIO), GLB
// chunk parsing, temp directories, test meshes and running external tools.

#include <OpenImageIO/filesystem.h>
#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "core/export/encoded_image.h"
#include "core/mesh/mesh.h"
#include "core/mesh/primitives.h"
#include "core/mesh/weld.h"

// Where the external checkers are (tests/CMakeLists.txt); empty: the test that needs one skips.
#ifndef FLEXI_NODE_EXECUTABLE
#define FLEXI_NODE_EXECUTABLE ""
#endif
#ifndef FLEXI_EXPORT_TESTS_DIR
#define FLEXI_EXPORT_TESTS_DIR ""
#endif
#ifndef FLEXI_DRACO_DECODER_EXECUTABLE
#define FLEXI_DRACO_DECODER_EXECUTABLE ""
#endif

namespace flexi::test {

/// A `width` x `height` RGB gradient encoded as `mime_type` ("image/png" or "image/jpeg") by
/// OpenImageIO. Empty bytes when encoding failed (the caller's ASSERT reports it).
inline EncodedImage encodeTestImage(const std::string& mime_type, int width = 16, int height = 8) {
  EncodedImage image;
  image.mime_type = mime_type;
  std::vector<uint8_t> pixels(static_cast<size_t>(width) * height * 3);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      uint8_t* p = &pixels[(static_cast<size_t>(y) * width + x) * 3];
      p[0] = static_cast<uint8_t>(255 * x / std::max(1, width - 1));
      p[1] = static_cast<uint8_t>(255 * y / std::max(1, height - 1));
      p[2] = 128;
    }
  const std::string name = mime_type == "image/png" ? "texture.png" : "texture.jpg";
  OIIO::Filesystem::IOVecOutput memory(image.bytes);
  auto out = OIIO::ImageOutput::create(name, &memory);
  if (!out) return image;
  const OIIO::ImageSpec spec(width, height, 3, OIIO::TypeDesc::UINT8);
  if (!out->open(name, spec) || !out->write_image(OIIO::TypeDesc::UINT8, pixels.data()) || !out->close())
    image.bytes.clear();
  return image;
}

/// A fresh, empty directory for one test; removed by the destructor.
class TempDir {
 public:
  explicit TempDir(const std::string& name)
      : path_(std::filesystem::temp_directory_path() / ("flexi_export_" + std::to_string(::getpid())) / name) {
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    if (std::getenv("FLEXI_KEEP_TEST_FILES") != nullptr) return;
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

inline void writeBytes(const std::filesystem::path& path, const void* data, size_t size) {
  std::ofstream out(path, std::ios::binary);
  out.write(static_cast<const char*>(data), static_cast<std::streamsize>(size));
}

inline std::string readBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline uint32_t load32(const uint8_t* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}

/// The two chunks of a GLB, parsed independently of the reader under test.
struct GlbChunks {
  uint32_t declared_length = 0;  // header length field
  std::string json_text;         // JSON chunk with its padding
  nlohmann::json json;
  std::vector<uint8_t> bin;  // BIN chunk with its padding
};

/// Splits a GLB into header, JSON and BIN chunks, failing the test on a malformed layout.
inline GlbChunks parseGlbChunks(const std::vector<uint8_t>& glb) {
  GlbChunks c;
  EXPECT_GE(glb.size(), 28u);
  if (glb.size() < 28) return c;
  EXPECT_EQ(load32(glb.data()), 0x46546C67u) << "magic";
  EXPECT_EQ(load32(glb.data() + 4), 2u) << "version";
  c.declared_length = load32(glb.data() + 8);
  const uint32_t json_length = load32(glb.data() + 12);
  EXPECT_EQ(load32(glb.data() + 16), 0x4E4F534Au) << "first chunk must be JSON";
  EXPECT_LE(20u + json_length + 8u, glb.size());
  if (20u + json_length + 8u > glb.size()) return c;
  c.json_text.assign(reinterpret_cast<const char*>(glb.data() + 20), json_length);
  const size_t bin_header = 20 + json_length;
  const uint32_t bin_length = load32(glb.data() + bin_header);
  EXPECT_EQ(load32(glb.data() + bin_header + 4), 0x004E4942u) << "second chunk must be BIN";
  EXPECT_EQ(bin_header + 8 + bin_length, glb.size()) << "BIN chunk must end the file";
  if (bin_header + 8 + bin_length > glb.size()) return c;
  c.bin.assign(glb.begin() + static_cast<std::ptrdiff_t>(bin_header + 8), glb.end());
  c.json = nlohmann::json::parse(c.json_text, nullptr, /*allow_exceptions=*/false);
  return c;
}

/// The capped cylinder of makeCylinder() with positions welded (one vertex per point, as a mesh
/// from the engine has) but its UVs kept: the side's seam column has two UVs per position.
inline Mesh weldedCylinder(int segments, int stacks) {
  const Mesh cylinder = makeCylinder(0.5, 2.0, segments, stacks, /*capped=*/true);
  const WeldedMesh welded = weldByPosition(cylinder);
  Mesh mesh;
  mesh.positions = welded.positions;
  mesh.faces = welded.faces;
  mesh.uvs = cylinder.uvs;
  mesh.face_uvs = cylinder.face_uvs;
  return mesh;
}

/// Number of distinct (position index, uv index) pairs used by the faces' corners.
inline size_t distinctCorners(const Triangles& faces, const Triangles& face_uvs) {
  std::set<std::pair<int32_t, int32_t>> pairs;
  for (Eigen::Index f = 0; f < faces.rows(); ++f)
    for (int k = 0; k < 3; ++k) pairs.emplace(faces(f, k), face_uvs(f, k));
  return pairs.size();
}

/// Why the Khronos glTF Validator (node + tests/export/node_modules/gltf-validator) cannot run
/// here, for GTEST_SKIP; empty when it can. ctest's tools.installed fails where this skips.
inline std::string missingGltfValidator() {
  const std::filesystem::path node = FLEXI_NODE_EXECUTABLE, dir = FLEXI_EXPORT_TESTS_DIR;
  if (node.empty() || !std::filesystem::exists(node))
    return "node not found: install Node.js, then run `npm ci --prefix tests/export`";
  if (dir.empty() || !std::filesystem::exists(dir / "node_modules" / "gltf-validator" / "package.json"))
    return "the Khronos glTF Validator is not installed: run `npm ci --prefix tests/export`";
  return {};
}

/// Why Debian's draco_decoder cannot run here, for GTEST_SKIP; empty when it can.
inline std::string missingDracoDecoder() {
  const std::filesystem::path decoder = FLEXI_DRACO_DECODER_EXECUTABLE;
  if (decoder.empty() || !std::filesystem::exists(decoder)) return "draco_decoder not found (Debian package `draco`)";
  return {};
}

/// Runs a shell command, returning its exit status and (in *output) its stdout and stderr.
inline int runCommand(const std::string& command, std::string* output) {
  output->clear();
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = std::fread(buffer.data(), 1, buffer.size(), pipe)) > 0) output->append(buffer.data(), n);
  const int status = ::pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

/// Wall-clock and process CPU time since construction (CPU time is the steadier number on a
/// shared machine).
class Stopwatch {
 public:
  Stopwatch() : wall_(std::chrono::steady_clock::now()), cpu_(cpuNow()) {}
  std::pair<double, double> seconds() const {
    return {std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_).count(), cpuNow() - cpu_};
  }

 private:
  static double cpuNow() {
    timespec t{};
    ::clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
  }
  std::chrono::steady_clock::time_point wall_;
  double cpu_;
};

/// Single-quoted for /bin/sh.
inline std::string shellQuote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

}  // namespace flexi::test
