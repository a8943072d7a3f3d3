// Image module: decoding a 1280 x 960 photo (PNG and JPEG, from memory), building its mip
// pyramid, trilinear sampling (the CPU renderer's per-texel call), and the Image8 conversions.
//
//   cmake -S . -B build-img -G Ninja -DFLEXI_ENABLE_EGL=OFF && ninja -C build-img image_bench
//   ./build-img/bench/image_bench
//
// The test photo is procedural: smooth shading plus per-pixel noise of +-6 codes, so that PNG and
// JPEG have photo-like amounts of entropy to decode (a flat synthetic image decodes unrealistically
// fast). Single-threaded; "CPU" is this process's CPU time.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include "core/image/image_convert.h"
#include "core/image/image_io.h"
#include "core/image/mip_pyramid.h"

namespace flexi {
namespace {

constexpr int kWidth = 1280, kHeight = 960;

const Image8& photo() {
  static const Image8 image = [] {
    Image8 im;
    im.width = kWidth;
    im.height = kHeight;
    im.rgba.resize(static_cast<size_t>(kWidth) * kHeight * 4);
    std::mt19937 rng(1);
    std::uniform_int_distribution<int> noise(-6, 6);
    for (int j = 0; j < kHeight; ++j)
      for (int i = 0; i < kWidth; ++i) {
        uint8_t* p = im.pixel(i, j);
        const double base[3] = {128 + 90 * std::sin(i * 0.011) * std::cos(j * 0.007),
                                120 + 80 * std::cos(i * 0.005 + j * 0.013), 110 + 70 * std::sin((i - j) * 0.009)};
        for (int c = 0; c < 3; ++c) p[c] = static_cast<uint8_t>(std::clamp(base[c] + noise(rng), 0.0, 255.0));
        p[3] = 255;
      }
    return im;
  }();
  return image;
}

const std::vector<uint8_t>& encoded(ImageFileFormat format) {
  static const std::vector<uint8_t> png = *encodeImage(photo());
  static const std::vector<uint8_t> jpeg = *encodeImage(photo(), {ImageFileFormat::kJpeg, 92, 6});
  return format == ImageFileFormat::kPng ? png : jpeg;
}

void BM_Decode(benchmark::State& state, ImageFileFormat format) {
  const std::vector<uint8_t>& bytes = encoded(format);
  for (auto _ : state) {
    Expected<LinearImage> im = readImageFromMemory(bytes, format == ImageFileFormat::kPng ? "p.png" : "p.jpg");
    if (!im) state.SkipWithError(im.status().toString().c_str());
    benchmark::DoNotOptimize(im);
  }
  state.counters["bytes"] = static_cast<double>(bytes.size());
  state.counters["Mpx/s"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * kWidth * kHeight / 1e6, benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_Decode, png_1280x960, ImageFileFormat::kPng)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Decode, jpeg_1280x960, ImageFileFormat::kJpeg)->Unit(benchmark::kMillisecond);

void BM_Encode(benchmark::State& state, ImageFileFormat format) {
  for (auto _ : state) benchmark::DoNotOptimize(encodeImage(photo(), {format, 92, 6}));
}
BENCHMARK_CAPTURE(BM_Encode, png_1280x960, ImageFileFormat::kPng)->Unit(benchmark::kMillisecond);
void BM_EncodePngLevel1(benchmark::State& state) {
  ImageWriteOptions options;
  options.png_compression = 1;
  for (auto _ : state) benchmark::DoNotOptimize(encodeImage(photo(), options));
}
BENCHMARK(BM_EncodePngLevel1)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Encode, jpeg_1280x960, ImageFileFormat::kJpeg)->Unit(benchmark::kMillisecond);

void BM_MipBuild(benchmark::State& state) {
  const LinearImage base = toLinear(photo());
  for (auto _ : state) benchmark::DoNotOptimize(MipPyramid::build(base));  // includes copying level 0
}
BENCHMARK(BM_MipBuild)->Unit(benchmark::kMillisecond);

void BM_MipBuildMove(benchmark::State& state) {
  const LinearImage base = toLinear(photo());
  for (auto _ : state) {
    state.PauseTiming();
    LinearImage copy = base;
    state.ResumeTiming();
    benchmark::DoNotOptimize(MipPyramid::build(std::move(copy)));  // levels 1.. only
  }
}
BENCHMARK(BM_MipBuildMove)->Unit(benchmark::kMillisecond);

// Random positions and lods, as an atlas texel's footprint would give: samples per second.
void BM_Sample(benchmark::State& state) {
  const MipPyramid pyramid = MipPyramid::build(toLinear(photo()));
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> x(0.0f, kWidth), y(0.0f, kHeight), lod(0.0f, 4.0f);
  std::vector<Eigen::Vector3f> queries(4096);
  for (Eigen::Vector3f& q : queries) q = {x(rng), y(rng), lod(rng)};
  size_t k = 0;
  for (auto _ : state) {
    const Eigen::Vector3f& q = queries[k++ & 4095];
    benchmark::DoNotOptimize(pyramid.sample(q.x(), q.y(), q.z()));
  }
  state.SetItemsProcessed(static_cast<int64_t>(state.iterations()));
}
BENCHMARK(BM_Sample);

// Coherent access, as the renderer makes it: an atlas-sized raster walked in rows, each texel
// mapping to a nearby image position (a slightly rotated, 1.25x minified view), lod 0.3.
void BM_SampleCoherent(benchmark::State& state) {
  const MipPyramid pyramid = MipPyramid::build(toLinear(photo()));
  const float c = std::cos(0.1f) * 1.25f, s = std::sin(0.1f) * 1.25f;
  int64_t n = 0;
  for (auto _ : state) {
    Eigen::Vector4f acc = Eigen::Vector4f::Zero();
    for (int j = 0; j < 512; ++j)
      for (int i = 0; i < 512; ++i) acc += pyramid.sample(100 + c * i - s * j, 80 + s * i + c * j, 0.3f);
    benchmark::DoNotOptimize(acc);
    n += 512 * 512;
  }
  state.SetItemsProcessed(n);
}
BENCHMARK(BM_SampleCoherent)->Unit(benchmark::kMillisecond);

void BM_ToLinear(benchmark::State& state) {
  for (auto _ : state) benchmark::DoNotOptimize(toLinear(photo()));
}
BENCHMARK(BM_ToLinear)->Unit(benchmark::kMillisecond);

void BM_ToImage8(benchmark::State& state) {
  const LinearImage l = toLinear(photo());
  for (auto _ : state) benchmark::DoNotOptimize(toImage8(l));
}
BENCHMARK(BM_ToImage8)->Unit(benchmark::kMillisecond);

// A PNG whose valid IHDR claims 100000 x 100000 RGBA8 (80 GB decoded) and holds no pixel data:
// refused from the header (tests/core/image/image_io_test.cpp checks that nothing near the
// claimed size is allocated); this times the refusal.
std::vector<uint8_t> pngBombHeader(uint32_t w, uint32_t h) {
  auto crc32 = [](const uint8_t* p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
      c ^= p[i];
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return c ^ 0xFFFFFFFFu;
  };
  auto be32 = [](std::vector<uint8_t>& out, uint32_t v) {
    for (int s = 24; s >= 0; s -= 8) out.push_back(static_cast<uint8_t>(v >> s));
  };
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  auto chunk = [&](const char* type, const std::vector<uint8_t>& data) {
    be32(png, static_cast<uint32_t>(data.size()));
    const size_t start = png.size();
    png.insert(png.end(), type, type + 4);
    png.insert(png.end(), data.begin(), data.end());
    be32(png, crc32(png.data() + start, png.size() - start));
  };
  std::vector<uint8_t> ihdr;
  be32(ihdr, w);
  be32(ihdr, h);
  ihdr.insert(ihdr.end(), {8, 6, 0, 0, 0});
  chunk("IHDR", ihdr);
  chunk("IEND", {});
  return png;
}

void BM_RefuseHugePngHeader(benchmark::State& state) {
  const std::vector<uint8_t> png = pngBombHeader(100000, 100000);
  for (auto _ : state) {
    Expected<LinearImage> im = readImageFromMemory(png, "bomb.png");
    if (im || im.status().code() != StatusCode::kResourceExhausted) state.SkipWithError("the bomb was not refused");
    benchmark::DoNotOptimize(im);
  }
}
BENCHMARK(BM_RefuseHugePngHeader)->Unit(benchmark::kMicrosecond);

void BM_ResizeTo1000x750(benchmark::State& state) {
  const LinearImage l = toLinear(photo());
  for (auto _ : state) benchmark::DoNotOptimize(resizeLinear(l, 1000, 750));
}
BENCHMARK(BM_ResizeTo1000x750)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace flexi

BENCHMARK_MAIN();
