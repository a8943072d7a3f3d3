#pragma once
// Helpers for the core/image tests: temp files, procedural images, and files written directly
// with OpenImageIO (16-bit PNG, TIFF, OpenEXR, orientation tags: what encodeImage does not make).
// They live in their own namespace: other modules' test helpers use the same names (readBytes
// returning std::string, ...), and two inline functions with one signature in one test binary are
// an ODR violation the linker resolves silently.

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/image/image.h"

namespace flexi::image_test {

/// A w x h LinearImage of uniformly random 16-bit channels (premultiplication not enforced).
inline LinearImage randomLinear(int w, int h, uint32_t seed) {
  LinearImage im;
  im.width = w;
  im.height = h;
  im.rgba.resize(static_cast<size_t>(w) * h * 4);
  std::mt19937 rng(seed);
  for (uint16_t& v : im.rgba) v = static_cast<uint16_t>(rng() & 0xffff);
  return im;
}

/// A fresh, empty directory for one test.
inline std::filesystem::path imageTempDir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("flexi_image_" + std::to_string(::getpid())) / name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

inline void writeBytes(const std::filesystem::path& path, std::span<const uint8_t> bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
}

inline std::vector<uint8_t> readBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<uint8_t> bytes(std::filesystem::file_size(path));
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  EXPECT_TRUE(in.good()) << path;
  return bytes;
}

/// Expects the status message to contain `substring`.
inline void expectMessage(const Status& s, const std::string& substring) {
  EXPECT_NE(s.message().find(substring), std::string::npos) << "message: " << s.message();
}

/// Uniformly random RGBA8; alpha random too unless `opaque`.
inline Image8 randomImage8(int w, int h, uint32_t seed, bool opaque = false) {
  Image8 im;
  im.width = w;
  im.height = h;
  im.rgba.resize(static_cast<size_t>(w) * h * 4);
  std::mt19937 rng(seed);
  for (size_t i = 0; i < im.rgba.size(); ++i) im.rgba[i] = static_cast<uint8_t>(rng() & 0xff);
  if (opaque)
    for (size_t i = 3; i < im.rgba.size(); i += 4) im.rgba[i] = 255;
  return im;
}

/// A smooth opaque RGB image (sines of different periods per channel): JPEG-friendly.
inline Image8 smoothImage8(int w, int h) {
  Image8 im;
  im.width = w;
  im.height = h;
  im.rgba.resize(static_cast<size_t>(w) * h * 4);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      uint8_t* p = im.pixel(i, j);
      p[0] = static_cast<uint8_t>(128 + 100 * std::sin(i * 0.05));
      p[1] = static_cast<uint8_t>(128 + 100 * std::cos(j * 0.07));
      p[2] = static_cast<uint8_t>(128 + 90 * std::sin((i + j) * 0.03));
      p[3] = 255;
    }
  return im;
}

/// Writes `pixels` (w x h x channels values of `type`, interleaved) to `path` with OpenImageIO,
/// after `configure` has set attributes on the spec. Returns false (and fails the test) on error.
inline bool writeWithOiio(const std::string& path, int w, int h, int channels, OIIO::TypeDesc type, const void* pixels,
                          const std::function<void(OIIO::ImageSpec&)>& configure = {}) {
  auto out = OIIO::ImageOutput::create(path);
  if (!out) {
    ADD_FAILURE() << "no writer for " << path << ": " << OIIO::geterror();
    return false;
  }
  OIIO::ImageSpec spec(w, h, channels, type);
  if (configure) configure(spec);
  const bool ok = out->open(path, spec) && out->write_image(type, pixels) && out->close();
  if (!ok) ADD_FAILURE() << "writing " << path << ": " << out->geterror();
  return ok;
}

inline uint32_t crc32(const uint8_t* data, size_t n, uint32_t crc = 0) {
  crc = ~crc;
  for (size_t i = 0; i < n; ++i) {
    crc ^= data[i];
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

inline void putBe32(std::vector<uint8_t>& out, uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<uint8_t>(v >> s));
}

/// A PNG chunk with a valid CRC.
inline void appendPngChunk(std::vector<uint8_t>& png, const char type[4], const std::vector<uint8_t>& data) {
  putBe32(png, static_cast<uint32_t>(data.size()));
  const size_t start = png.size();
  png.insert(png.end(), type, type + 4);
  png.insert(png.end(), data.begin(), data.end());
  putBe32(png, crc32(png.data() + start, png.size() - start));
}

/// PNG signature + a valid IHDR claiming w x h RGBA8 + IEND (no pixel data at all).
inline std::vector<uint8_t> pngHeaderOnly(uint32_t w, uint32_t h) {
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<uint8_t> ihdr;
  putBe32(ihdr, w);
  putBe32(ihdr, h);
  ihdr.insert(ihdr.end(), {8, 6, 0, 0, 0});  // 8-bit RGBA, deflate, adaptive filter, no interlace
  appendPngChunk(png, "IHDR", ihdr);
  appendPngChunk(png, "IEND", {});
  return png;
}

}  // namespace flexi::image_test
