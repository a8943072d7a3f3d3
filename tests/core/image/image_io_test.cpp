#include "core/image/image_io.h"

#include <gtest/gtest.h>
#include <sys/resource.h>

#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <thread>

#include "core/image/image_convert.h"
#include "tests/core/image/image_test_util.h"
#include "tests/core/io/memory_cap_util.h"

namespace flexi {
namespace {

using image_test::expectMessage;
using image_test::imageTempDir;
using image_test::readBytes;
using image_test::writeBytes;
using image_test::writeWithOiio;

LinearImage readOk(const std::string& path, const ImageReadOptions& options = {}) {
  Expected<LinearImage> im = readImage(path, options);
  EXPECT_TRUE(im.hasValue()) << im.status().toString();
  return im.hasValue() ? std::move(im).value() : LinearImage{};
}

LinearImage readMemoryOk(std::span<const uint8_t> bytes, const std::string& name,
                         const ImageReadOptions& options = {}) {
  Expected<LinearImage> im = readImageFromMemory(bytes, name, options);
  EXPECT_TRUE(im.hasValue()) << im.status().toString();
  return im.hasValue() ? std::move(im).value() : LinearImage{};
}

std::vector<uint8_t> encodeOk(const Image8& image, const ImageWriteOptions& options = {}) {
  Expected<std::vector<uint8_t>> bytes = encodeImage(image, options);
  EXPECT_TRUE(bytes.hasValue()) << bytes.status().toString();
  return bytes.hasValue() ? std::move(bytes).value() : std::vector<uint8_t>{};
}

bool sameImage(const LinearImage& a, const LinearImage& b) {
  return a.width == b.width && a.height == b.height && a.rgba == b.rgba;
}

int64_t peakRssKb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss;
}

bool readerAvailable(const std::string& format) {
  const std::string list = OIIO::get_string_attribute("input_format_list");
  for (const std::string& f : OIIO::Strutil::splits(list, ","))
    if (f == format) return true;
  return false;
}

// Offset of the SOF0 segment's payload (precision byte) in a baseline JPEG, walking the markers.
size_t sof0Payload(const std::vector<uint8_t>& jpeg) {
  size_t pos = 2;
  while (pos + 4 <= jpeg.size() && jpeg[pos] == 0xff) {
    const uint8_t marker = jpeg[pos + 1];
    const size_t length = (size_t{jpeg[pos + 2]} << 8) | jpeg[pos + 3];
    if (marker == 0xc0) return pos + 4;
    pos += 2 + length;
  }
  ADD_FAILURE() << "no SOF0 in the JPEG";
  return 0;
}

// ---------------------------------------------------------------------------------------------
// Round trips.

// png_fast (the server's frames) changes how the bytes are compressed, not what they decode to:
// the same pixels as the default encoding, bit for bit, on noise and on an atlas-like image (flat
// regions with a few edges), where the fast encoding must also stay compact.
TEST(ImageIo, FastPngDecodesToTheSamePixels) {
  Image8 atlas_like;
  atlas_like.width = 512;
  atlas_like.height = 384;
  atlas_like.rgba.resize(size_t{512} * 384 * 4);
  for (int j = 0; j < 384; ++j)
    for (int i = 0; i < 512; ++i) {
      uint8_t* p = &atlas_like.rgba[(static_cast<size_t>(j) * 512 + i) * 4];
      const bool chart = (i / 64 + j / 48) % 3 == 0;
      p[0] = chart ? static_cast<uint8_t>(40 * (i / 64)) : 128;  // flat charts on a flat gutter
      p[1] = chart ? static_cast<uint8_t>(30 * (j / 48)) : 128;
      p[2] = 128;
      p[3] = chart ? 255 : 0;
    }
  for (const Image8& original : {image_test::randomImage8(300, 200, 3), atlas_like}) {
    ImageWriteOptions fast;
    fast.png_compression = 1;
    fast.png_fast = true;
    ImageWriteOptions plain;
    plain.png_compression = 1;
    const std::vector<uint8_t> a = encodeOk(original, fast), b = encodeOk(original, plain);
    EXPECT_TRUE(sameImage(readMemoryOk(a, "fast.png"), readMemoryOk(b, "plain.png")));
    EXPECT_TRUE(sameImage(readMemoryOk(a, "fast.png"), toLinear(original)));
  }
  // Flat regions become runs of zeros, which Z_RLE takes: far below the raw pixels. (It finds no
  // longer-distance repeats: a smooth gradient, e.g., comes out several times the default's size.)
  ImageWriteOptions fast;
  fast.png_compression = 1;
  fast.png_fast = true;
  EXPECT_LT(encodeOk(atlas_like, fast).size(), atlas_like.rgba.size() / 50);
}

TEST(ImageIo, PngRoundTripOfAnImage8IsExact) {
  // 600 x 500 RGBA8 is 1.2 MB of native rows: decoded in two strips.
  const Image8 original = image_test::randomImage8(600, 500, 7);
  const std::vector<uint8_t> png = encodeOk(original);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(std::memcmp(png.data(), "\x89PNG", 4), 0);

  const LinearImage decoded = readMemoryOk(png, "upload.png");
  // The decode of 8-bit sRGB is toLinear's arithmetic, bit for bit (alpha kept: a8 * 257).
  EXPECT_TRUE(sameImage(decoded, toLinear(original)));
  // Opaque pixels come back to the same 8-bit values; PNG stored the straight alpha untouched.
  const Image8 back = toImage8(decoded);
  int opaque = 0;
  for (size_t p = 0; p < original.rgba.size(); p += 4) {
    ASSERT_EQ(back.rgba[p + 3], original.rgba[p + 3]) << "pixel " << p / 4;
    if (original.rgba[p + 3] != 255) continue;
    ++opaque;
    for (int c = 0; c < 3; ++c) ASSERT_EQ(back.rgba[p + c], original.rgba[p + c]) << "pixel " << p / 4;
  }
  EXPECT_GT(opaque, 500);  // about 1 in 256 of 300000 pixels

  const auto path = imageTempDir("png_round_trip") / "atlas.png";
  ASSERT_TRUE(writeImage(original, path.string()).isOk());
  EXPECT_TRUE(sameImage(readOk(path.string()), decoded));
}

TEST(ImageIo, SixteenBitPngKeepsSixteenBitPrecision) {
  // A 16-bit RGB ramp: the decode must follow the sRGB curve on the 16-bit codes (an 8-bit
  // truncation would be off by up to ~130 codes).
  const int w = 256, h = 3;
  std::vector<uint16_t> px(static_cast<size_t>(w) * h * 3);
  for (size_t i = 0; i < px.size(); ++i) px[i] = static_cast<uint16_t>((i * 77) % 65536);
  const auto path = (imageTempDir("png16") / "ramp16.png").string();
  ASSERT_TRUE(writeWithOiio(path, w, h, 3, OIIO::TypeDesc::UINT16, px.data()));
  const LinearImage im = readOk(path);
  ASSERT_EQ(im.width, w);
  ASSERT_EQ(im.height, h);
  int worst = 0;
  for (size_t p = 0; p < px.size() / 3; ++p)
    for (int c = 0; c < 3; ++c) {
      const double s = px[p * 3 + c] / 65535.0;
      const double lin = s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
      worst = std::max(worst, static_cast<int>(std::abs(im.rgba[p * 4 + c] - lin * 65535.0)));
      ASSERT_EQ(im.rgba[p * 4 + 3], 65535);
    }
  EXPECT_LE(worst, 1);  // float evaluation of the curve, rounded to 16 bits
}

TEST(ImageIo, SrgbDecodeValues) {
  // sRGB 128 is 0.21586 in linear light; gray is copied to R, G, B; no alpha is alpha 1.
  std::vector<uint8_t> gray = {0, 128, 255, 10};
  const auto dir = imageTempDir("srgb_values");
  ASSERT_TRUE(writeWithOiio((dir / "gray.png").string(), 4, 1, 1, OIIO::TypeDesc::UINT8, gray.data()));
  const LinearImage im = readOk((dir / "gray.png").string());
  ASSERT_EQ(im.width, 4);
  const float expected[4] = {0.0f, 0.21586f, 1.0f, 0.0030353f};
  for (int i = 0; i < 4; ++i) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(im.pixel(i, 0)[c] / 65535.0, expected[i], 2e-5) << i;  // 16-bit rounding
    EXPECT_EQ(im.pixel(i, 0)[3], 65535);
  }

  // Gray + alpha: colour premultiplied in linear light.
  std::vector<uint8_t> ga = {128, 128, 255, 0};
  ASSERT_TRUE(writeWithOiio((dir / "ga.png").string(), 2, 1, 2, OIIO::TypeDesc::UINT8, ga.data(),
                            [](OIIO::ImageSpec& s) { s.attribute("oiio:UnassociatedAlpha", 1); }));
  const LinearImage g = readOk((dir / "ga.png").string());
  ASSERT_EQ(g.width, 2);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(g.pixel(0, 0)[c] / 65535.0, 0.21586 * 128 / 255, 2e-5);
  EXPECT_EQ(g.pixel(0, 0)[3], 128 * 257);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(g.pixel(1, 0)[c], 0);  // alpha 0 premultiplies colour away
}

TEST(ImageIo, LinearTaggedPngIsNotSrgbDecoded) {
  // oiio:ColorSpace "linear" makes OpenImageIO write gAMA 1.0; reading it gives v / 255.
  std::vector<uint8_t> rgb = {128, 64, 255};
  const auto path = (imageTempDir("linear_png") / "linear.png").string();
  ASSERT_TRUE(writeWithOiio(path, 1, 1, 3, OIIO::TypeDesc::UINT8, rgb.data(),
                            [](OIIO::ImageSpec& s) { s.attribute("oiio:ColorSpace", "linear"); }));
  const LinearImage im = readOk(path);
  ASSERT_EQ(im.width, 1);
  EXPECT_EQ(im.pixel(0, 0)[0], 128 * 257);
  EXPECT_EQ(im.pixel(0, 0)[1], 64 * 257);
  EXPECT_EQ(im.pixel(0, 0)[2], 65535);
}

TEST(ImageIo, JpegRoundTripIsWithinJpegError) {
  const Image8 original = image_test::smoothImage8(320, 240);
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  jpeg.jpeg_quality = 95;
  const std::vector<uint8_t> bytes = encodeOk(original, jpeg);
  ASSERT_GT(bytes.size(), 3u);
  EXPECT_EQ(bytes[0], 0xff);
  EXPECT_EQ(bytes[1], 0xd8);
  const Image8 back = toImage8(readMemoryOk(bytes, "photo.jpg"));
  ASSERT_EQ(back.width, 320);
  ASSERT_EQ(back.height, 240);
  double sum = 0;
  int worst = 0;
  for (size_t i = 0; i < back.rgba.size(); ++i) {
    const int d = std::abs(int{back.rgba[i]} - int{original.rgba[i]});
    sum += d;
    worst = std::max(worst, d);
  }
  // Quality 95 on a smooth image: DCT quantization and 4:2:0 chroma leave a mean error well under
  // one code and no channel more than a few codes off.
  EXPECT_LT(sum / back.rgba.size(), 1.0);
  EXPECT_LE(worst, 8);
}

TEST(ImageIo, JpegDropsAlpha) {
  Image8 im = image_test::smoothImage8(16, 16);
  for (size_t i = 3; i < im.rgba.size(); i += 4) im.rgba[i] = 0;
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  const LinearImage back = readMemoryOk(encodeOk(im, jpeg), "a.jpg");
  ASSERT_EQ(back.width, 16);
  for (size_t i = 3; i < back.rgba.size(); i += 4) ASSERT_EQ(back.rgba[i], 65535);
  // The colour was written as stored, not composited over black.
  EXPECT_GT(back.pixel(8, 8)[0], 1000);
}

TEST(ImageIo, TiffRoundTripsExactlyScanlineAndTiled) {
  const Image8 original = image_test::randomImage8(37, 29, 11);
  const LinearImage expected = toLinear(original);
  const auto dir = imageTempDir("tiff");
  for (const bool tiled : {false, true}) {
    const std::string path = (dir / (tiled ? "tiled.tif" : "strips.tif")).string();
    ASSERT_TRUE(writeWithOiio(path, 37, 29, 4, OIIO::TypeDesc::UINT8, original.rgba.data(), [&](OIIO::ImageSpec& s) {
      s.attribute("oiio:UnassociatedAlpha", 1);      // ExtraSamples = unassociated alpha
      if (tiled) s.tile_width = s.tile_height = 16;  // partial tiles at the right and bottom
    }));
    Expected<ImageInfo> info = probeImage(path);
    ASSERT_TRUE(info.hasValue()) << info.status().toString();
    EXPECT_EQ(info->format, "tiff");
    EXPECT_EQ(info->width, 37);
    EXPECT_EQ(info->height, 29);
    EXPECT_EQ(info->channels, 4);
    EXPECT_TRUE(sameImage(readOk(path), expected)) << path;
  }
  // 16-bit gray, tiled.
  std::vector<uint16_t> gray(20 * 10);
  for (size_t i = 0; i < gray.size(); ++i) gray[i] = static_cast<uint16_t>(i * 300);
  const std::string path16 = (dir / "gray16.tif").string();
  ASSERT_TRUE(writeWithOiio(path16, 20, 10, 1, OIIO::TypeDesc::UINT16, gray.data(),
                            [](OIIO::ImageSpec& s) { s.tile_width = s.tile_height = 16; }));
  const LinearImage g = readOk(path16);
  ASSERT_EQ(g.width, 20);
  for (size_t i = 0; i < gray.size(); ++i) {
    const uint16_t v = static_cast<uint16_t>(srgbToLinear(gray[i] / 65535.0f) * 65535.0f + 0.5f);
    ASSERT_EQ(g.rgba[i * 4], v) << i;
    ASSERT_EQ(g.rgba[i * 4 + 2], v) << i;
  }
}

TEST(ImageIo, AssociatedAlphaTiffIsUnpremultipliedBeforeTheSrgbDecode) {
  // Associated 8-bit sRGB colour 64 at alpha 128 is straight colour 127.5 / 255.
  std::vector<uint8_t> px = {64, 64, 64, 128};
  const auto path = (imageTempDir("tiff_assoc") / "assoc.tif").string();
  ASSERT_TRUE(writeWithOiio(path, 1, 1, 4, OIIO::TypeDesc::UINT8, px.data()));  // associated (OIIO default)
  const LinearImage im = readOk(path);
  ASSERT_EQ(im.width, 1);
  const double a = 128.0 / 255.0;
  const double straight = (64.0 / 255.0) / a;
  const double lin = std::pow((straight + 0.055) / 1.055, 2.4);
  EXPECT_NEAR(im.pixel(0, 0)[0] / 65535.0, lin * a, 2e-5);
  EXPECT_EQ(im.pixel(0, 0)[3], 128 * 257);
}

TEST(ImageIo, ExrIsLinearClampedAndPremultiplied) {
  // Float RGBA (associated, linear): values in range come through exactly up to 16-bit rounding;
  // > 1 and < 0 clamp; colour above its alpha clamps to alpha.
  const std::vector<float> px = {0.25f, 0.5f,  0.75f, 1.0f,   // plain
                                 1.5f,  -0.2f, 0.1f,  1.0f,   // out of range
                                 0.3f,  0.1f,  0.0f,  0.5f,   // associated, 0.3 <= 0.5
                                 0.9f,  0.2f,  0.2f,  0.4f};  // colour above alpha
  const auto dir = imageTempDir("exr");
  for (const OIIO::TypeDesc& type : {OIIO::TypeDesc(OIIO::TypeDesc::FLOAT), OIIO::TypeDesc(OIIO::TypeDesc::HALF)}) {
    const std::string path = (dir / (std::string("t_") + type.c_str() + ".exr")).string();
    // Pixels are given as float; the file stores `type`.
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out);
    OIIO::ImageSpec spec(4, 1, 4, type);
    ASSERT_TRUE(out->open(path, spec) && out->write_image(OIIO::TypeDesc::FLOAT, px.data()) && out->close());
    const LinearImage im = readOk(path);
    ASSERT_EQ(im.width, 4);
    const double tol = type == OIIO::TypeDesc::HALF ? 3e-4 : 1e-5;  // half has 11 significant bits
    const float expected[16] = {0.25f, 0.5f, 0.75f, 1, 1, 0, 0.1f, 1, 0.3f, 0.1f, 0, 0.5f, 0.4f, 0.2f, 0.2f, 0.4f};
    for (int i = 0; i < 16; ++i)
      EXPECT_NEAR(im.rgba[static_cast<size_t>(i)] / 65535.0, expected[i], tol) << type << " " << i;
  }
}

TEST(ImageIo, MoreThanFourChannelsKeepsTheFirstFour) {
  const std::vector<float> px = {0.1f, 0.2f, 0.3f, 1.0f, 7.0f};
  const auto path = (imageTempDir("exr5") / "rgbaz.exr").string();
  ASSERT_TRUE(writeWithOiio(path, 1, 1, 5, OIIO::TypeDesc::FLOAT, px.data(), [](OIIO::ImageSpec& s) {
    s.channelnames = {"R", "G", "B", "A", "Z"};
    s.alpha_channel = 3;
    s.z_channel = 4;
  }));
  Expected<ImageInfo> info = probeImage(path);
  ASSERT_TRUE(info.hasValue());
  EXPECT_EQ(info->channels, 5);
  const LinearImage im = readOk(path);
  ASSERT_EQ(im.width, 1);
  for (int c = 0; c < 4; ++c) EXPECT_NEAR(im.rgba[static_cast<size_t>(c)] / 65535.0, px[static_cast<size_t>(c)], 1e-5);
}

TEST(ImageIo, WebpRoundTrip) {
  if (!readerAvailable("webp")) GTEST_SKIP() << "this OpenImageIO build has no WebP plugin";
  // OpenImageIO 2.4 writes lossy WebP (its "lossless" request is not honoured), so this is a
  // round trip within lossy error, on a smooth image, at quality 100.
  const Image8 original = image_test::smoothImage8(96, 64);
  const auto path = (imageTempDir("webp") / "t.webp").string();
  ASSERT_TRUE(writeWithOiio(path, 96, 64, 4, OIIO::TypeDesc::UINT8, original.rgba.data(),
                            [](OIIO::ImageSpec& s) { s.attribute("Compression", "webp:100"); }));
  Expected<ImageInfo> info = probeImage(path);
  ASSERT_TRUE(info.hasValue()) << info.status().toString();
  EXPECT_EQ(info->format, "webp");
  const LinearImage im = readOk(path);
  const Image8 back = toImage8(im);
  ASSERT_EQ(back.width, 96);
  ASSERT_EQ(back.height, 64);
  double sum = 0;
  int worst = 0;
  for (size_t i = 0; i < back.rgba.size(); ++i) {
    const int d = std::abs(int{back.rgba[i]} - int{original.rgba[i]});
    sum += d;
    worst = std::max(worst, d);
  }
  // VP8 at quality 100 with 4:2:0 chroma on a smooth image: about a code on average.
  EXPECT_LT(sum / back.rgba.size(), 2.0);
  EXPECT_LE(worst, 12);
  const std::vector<uint8_t> bytes = readBytes(path);
  EXPECT_TRUE(sameImage(readMemoryOk(bytes, "noext"), im));  // found by its RIFF/WEBP magic
}

// ---------------------------------------------------------------------------------------------
// Bad input.

TEST(ImageIo, TruncatedPngIsAParseError) {
  const std::vector<uint8_t> png = encodeOk(image_test::randomImage8(200, 200, 3));
  const auto dir = imageTempDir("truncated_png");
  for (const double keep : {0.6, 0.1}) {
    const std::vector<uint8_t> cut(png.begin(), png.begin() + static_cast<ptrdiff_t>(png.size() * keep));
    Expected<LinearImage> m = readImageFromMemory(cut, "cut.png");
    ASSERT_FALSE(m.hasValue()) << keep;
    EXPECT_EQ(m.status().code(), StatusCode::kParseError) << m.status().toString();
    expectMessage(m.status(), "cut.png: corrupt or truncated PNG data");
    writeBytes(dir / "cut.png", cut);
    Expected<LinearImage> f = readImage((dir / "cut.png").string());
    ASSERT_FALSE(f.hasValue());
    EXPECT_EQ(f.status().code(), StatusCode::kParseError);
  }
  // Cut inside the IHDR chunk: the header itself is incomplete.
  Expected<LinearImage> h = readImageFromMemory(std::span(png.data(), 20), "head.png");
  ASSERT_FALSE(h.hasValue());
  EXPECT_EQ(h.status().code(), StatusCode::kParseError);
}

TEST(ImageIo, TruncatedJpegIsAParseErrorNotPartialPixels) {
  // libjpeg only warns about a premature end and pads the rest with gray; the warning must turn
  // into an error.
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  const std::vector<uint8_t> bytes = encodeOk(image_test::randomImage8(160, 120, 9, true), jpeg);
  for (const double keep : {0.6, 0.95}) {
    const std::vector<uint8_t> cut(bytes.begin(), bytes.begin() + static_cast<ptrdiff_t>(bytes.size() * keep));
    Expected<LinearImage> m = readImageFromMemory(cut, "cut.jpg");
    ASSERT_FALSE(m.hasValue()) << keep;
    EXPECT_EQ(m.status().code(), StatusCode::kParseError) << m.status().toString();
    expectMessage(m.status(), "cut.jpg: corrupt or truncated JPEG data");
  }
  // Only the headers (cut before the entropy-coded data).
  Expected<LinearImage> h = readImageFromMemory(std::span(bytes.data(), 200), "head.jpg");
  ASSERT_FALSE(h.hasValue());
  EXPECT_EQ(h.status().code(), StatusCode::kParseError) << h.status().toString();
}

TEST(ImageIo, GarbageIsAnError) {
  std::vector<uint8_t> garbage(4096);
  std::mt19937 rng(1);
  for (uint8_t& b : garbage) b = static_cast<uint8_t>(rng());
  garbage[0] = 'x';  // not by chance a magic number
  for (const char* name : {"noise", "noise.bin", "noise.png", "noise.jpg", "noise.tif", "noise.exr", "noise.tga"}) {
    Expected<LinearImage> m = readImageFromMemory(garbage, name);
    ASSERT_FALSE(m.hasValue()) << name;
    EXPECT_EQ(m.status().code(), StatusCode::kParseError) << name << ": " << m.status().toString();
    expectMessage(m.status(), std::string(name) + ": ");
  }
  Expected<LinearImage> m = readImageFromMemory(garbage, "noise");
  expectMessage(m.status(), "noise: not an image in a format OpenImageIO reads (unrecognised content)");
  // A PNG signature followed by garbage.
  std::vector<uint8_t> fake = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  fake.insert(fake.end(), garbage.begin(), garbage.end());
  Expected<LinearImage> p = readImageFromMemory(fake, "fake.png");
  ASSERT_FALSE(p.hasValue());
  EXPECT_EQ(p.status().code(), StatusCode::kParseError);
  expectMessage(p.status(), "fake.png: corrupt or unsupported PNG data");
  // Empty input.
  Expected<LinearImage> e = readImageFromMemory({}, "empty.png");
  ASSERT_FALSE(e.hasValue());
  EXPECT_EQ(e.status().code(), StatusCode::kParseError);
  expectMessage(e.status(), "empty.png: empty input");
  // A video extension is refused as such.
  Expected<LinearImage> v = readImageFromMemory(garbage, "clip.mp4");
  ASSERT_FALSE(v.hasValue());
  EXPECT_EQ(v.status().code(), StatusCode::kUnimplemented) << v.status().toString();
}

TEST(ImageIo, HugePngHeaderIsRefusedBeforeAllocating) {
  // A valid IHDR (correct CRC) claiming 100000 x 100000 RGBA8 (80 GB decoded).
  const std::vector<uint8_t> png = image_test::pngHeaderOnly(100000, 100000);
  const int64_t rss_before = peakRssKb();
  Expected<LinearImage> m = readImageFromMemory(png, "bomb.png");
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(),
                "bomb.png: the image is 100000 x 100000 = 10000000000 pixels, more than the limit of 268435456");
  // Nothing near the claimed size was touched (how fast: bench/image_bench BM_RefuseHugePngHeader).
  EXPECT_LT(peakRssKb() - rss_before, 64 * 1024);

  const auto path = imageTempDir("bomb") / "bomb.png";
  writeBytes(path, png);
  Expected<ImageInfo> info = probeImage(path.string());
  ASSERT_FALSE(info.hasValue());
  EXPECT_EQ(info.status().code(), StatusCode::kResourceExhausted);
  Expected<LinearImage> f = readImage(path.string());
  ASSERT_FALSE(f.hasValue());
  EXPECT_EQ(f.status().code(), StatusCode::kResourceExhausted);
}

TEST(ImageIo, HugeJpegFrameIsRefusedBeforeLibjpegAllocates) {
  // A real JPEG whose SOF0 is patched to 60000 x 60000: found by walking the markers (past APP0
  // and the quantization tables), before OpenImageIO's reader starts decompressing.
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  std::vector<uint8_t> bytes = encodeOk(image_test::smoothImage8(64, 48), jpeg);
  const size_t sof = sof0Payload(bytes);
  ASSERT_GT(sof, 0u);
  EXPECT_EQ((bytes[sof + 1] << 8) | bytes[sof + 2], 48);  // height, then width
  EXPECT_EQ((bytes[sof + 3] << 8) | bytes[sof + 4], 64);
  bytes[sof + 1] = bytes[sof + 3] = 60000 >> 8;
  bytes[sof + 2] = bytes[sof + 4] = 60000 & 0xff;
  Expected<LinearImage> m = readImageFromMemory(bytes, "bomb.jpg");
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted);
  expectMessage(m.status(), "60000 x 60000");
}

// The IDAT chunks of `source` (a real PNG) under an IHDR claiming w x h RGBA8.
std::vector<uint8_t> pngWithIdatOf(const std::vector<uint8_t>& source, uint32_t w, uint32_t h) {
  std::vector<uint8_t> png = image_test::pngHeaderOnly(w, h);
  png.resize(png.size() - 12);  // drop IEND
  for (size_t pos = 8; pos + 12 <= source.size();) {
    const size_t length = (size_t{source[pos]} << 24) | (size_t{source[pos + 1]} << 16) |
                          (size_t{source[pos + 2]} << 8) | source[pos + 3];
    if (std::memcmp(&source[pos + 4], "IDAT", 4) == 0)
      png.insert(png.end(), source.begin() + static_cast<ptrdiff_t>(pos),
                 source.begin() + static_cast<ptrdiff_t>(pos + 12 + length));
    pos += 12 + length;
  }
  image_test::appendPngChunk(png, "IEND", {});
  return png;
}

TEST(ImageIo, PngWhoseDataCannotHoldItsPixelsIsRefusedBeforeAllocating) {
  // A real IDAT of a few hundred bytes under a header claiming 16384 x 16384 RGBA8 (within
  // max_pixels): the 2 GiB LinearImage was allocated and zero-filled (2.2 GB, 1.4 s) before libpng
  // found the data missing. Deflate expands at most 1032 times, so the claim is checked first.
  const std::vector<uint8_t> small = encodeOk(image_test::randomImage8(8, 8, 3));
  const std::vector<uint8_t> bomb = pngWithIdatOf(small, 16384, 16384);
  const test::CappedRun r = test::runWithMemoryCap([&] { return readImageFromMemory(bomb, "bomb.png").status(); });
  ASSERT_TRUE(r.exited) << r.how;
  EXPECT_EQ(r.code, StatusCode::kParseError) << r.message;
  // Rows of 1 + 16384 * 4 bytes, 16384 of them, / 1032.
  expectMessage(r.status(),
                "bomb.png: the header claims 16384 x 16384 pixels, which need at least 1040464 bytes of "
                "PNG image data (IDAT), but the file has ");

  // The bound is the format's own: the most compressible image there is (all zero, zlib level 9)
  // still reads.
  Image8 black;
  black.width = black.height = 2048;
  black.rgba.assign(size_t{2048} * 2048 * 4, 0);
  ImageWriteOptions tightest;
  tightest.png_compression = 9;
  const std::vector<uint8_t> png = encodeOk(black, tightest);
  EXPECT_LT(png.size(), 2048u * 8193 / 1000);  // close to the bound indeed
  const LinearImage read = readMemoryOk(png, "black.png");
  EXPECT_EQ(read.width, 2048);
}

TEST(ImageIo, JpegWhoseDataCannotHoldItsMcusIsRefusedBeforeAllocating) {
  // A real 64 x 48 JPEG (4:2:0, 16 x 16 MCUs) with its SOF0 patched to 16000 x 16000: every MCU
  // takes at least one bit, so 1000 x 1000 MCUs need 125000 bytes.
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  std::vector<uint8_t> bytes = encodeOk(image_test::smoothImage8(64, 48), jpeg);
  const size_t sof = sof0Payload(bytes);
  ASSERT_GT(sof, 0u);
  bytes[sof + 1] = bytes[sof + 3] = 16000 >> 8;
  bytes[sof + 2] = bytes[sof + 4] = 16000 & 0xff;
  const test::CappedRun r = test::runWithMemoryCap([&] { return readImageFromMemory(bytes, "bomb.jpg").status(); });
  ASSERT_TRUE(r.exited) << r.how;
  EXPECT_EQ(r.code, StatusCode::kParseError) << r.message;
  expectMessage(r.status(),
                "bomb.jpg: the header claims 16000 x 16000 pixels, which need at least 125000 bytes of "
                "JPEG data, but the file has " +
                    std::to_string(bytes.size()));
}

TEST(ImageIo, TiffWhoseStripIsCutShortFailsBeforeTheImageIsAllocated) {
  // A baseline TIFF header claiming 16384 x 16384 gray over a 10-byte strip: nothing bounds
  // TIFF's compression ratios, so the claim cannot be checked up front, but the first rows fail
  // before the 2 GiB LinearImage is allocated (it was allocated and zero-filled first: 2.2 GB).
  std::vector<uint8_t> tiff = {'I', 'I', 42, 0, 8, 0, 0, 0};
  const std::array<std::array<uint32_t, 3>, 9> entries = {{{256, 4, 16384},  // ImageWidth (LONG)
                                                           {257, 4, 16384},  // ImageLength
                                                           {258, 3, 8},      // BitsPerSample (SHORT)
                                                           {259, 3, 1},      // no compression
                                                           {262, 3, 1},      // BlackIsZero
                                                           {273, 4, 122},    // StripOffsets: after the IFD
                                                           {277, 3, 1},      // SamplesPerPixel
                                                           {278, 4, 16384},  // RowsPerStrip
                                                           {279, 4, 10}}};   // StripByteCounts
  auto put = [&](uint32_t v, int bytes) {
    for (int i = 0; i < bytes; ++i) tiff.push_back(static_cast<uint8_t>(v >> (8 * i)));
  };
  put(static_cast<uint32_t>(entries.size()), 2);
  for (const auto& [tag, type, value] : entries) {
    put(tag, 2);
    put(type, 2);
    put(1, 4);
    put(value, 4);  // a SHORT sits in the first two bytes of the (little-endian) value field
  }
  put(0, 4);  // no next IFD
  ASSERT_EQ(tiff.size(), 122u);
  tiff.resize(132, 0);
  const test::CappedRun r = test::runWithMemoryCap([&] { return readImageFromMemory(tiff, "bomb.tif").status(); });
  ASSERT_TRUE(r.exited) << r.how;
  EXPECT_EQ(r.code, StatusCode::kParseError) << r.message;
  expectMessage(r.status(), "bomb.tif: corrupt or truncated TIFF data (rows 0 to ");
}

TEST(ImageIo, MaxPixelsAppliesToEveryFormat) {
  const Image8 im = image_test::randomImage8(100, 100, 2, true);
  const auto dir = imageTempDir("max_pixels");
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  writeBytes(dir / "a.png", encodeOk(im));
  writeBytes(dir / "a.jpg", encodeOk(im, jpeg));
  ASSERT_TRUE(writeWithOiio((dir / "a.tif").string(), 100, 100, 4, OIIO::TypeDesc::UINT8, im.rgba.data()));
  ASSERT_TRUE(writeWithOiio((dir / "a.exr").string(), 100, 100, 4, OIIO::TypeDesc::UINT8, im.rgba.data()));
  for (const char* name : {"a.png", "a.jpg", "a.tif", "a.exr"}) {
    ImageReadOptions options;
    options.max_pixels = 9999;
    Expected<LinearImage> m = readImage((dir / name).string(), options);
    ASSERT_FALSE(m.hasValue()) << name;
    EXPECT_EQ(m.status().code(), StatusCode::kResourceExhausted) << name;
    expectMessage(m.status(), "100 x 100 = 10000 pixels, more than the limit of 9999");
    options.max_pixels = 10000;
    EXPECT_TRUE(readImage((dir / name).string(), options).hasValue()) << name;
  }
}

TEST(ImageIo, ZeroSizedImageIsAParseError) {
  Expected<LinearImage> m = readImageFromMemory(image_test::pngHeaderOnly(0, 10), "zero.png");
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kParseError);
  expectMessage(m.status(), "zero.png: the header claims a zero-sized image (0 x 10)");
}

TEST(ImageIo, FileErrorsNameThePath) {
  const auto dir = imageTempDir("file_errors");
  const std::string missing = (dir / "missing.png").string();
  Expected<LinearImage> m = readImage(missing);
  ASSERT_FALSE(m.hasValue());
  EXPECT_EQ(m.status().code(), StatusCode::kIoError);
  expectMessage(m.status(), missing + ": cannot open: No such file or directory");
  Expected<ImageInfo> p = probeImage(missing);
  EXPECT_EQ(p.status().code(), StatusCode::kIoError);

  Expected<LinearImage> d = readImage(dir.string());
  EXPECT_EQ(d.status().code(), StatusCode::kIoError);
  expectMessage(d.status(), "is a directory");

  writeBytes(dir / "empty.jpg", std::vector<uint8_t>{});
  Expected<LinearImage> e = readImage((dir / "empty.jpg").string());
  EXPECT_EQ(e.status().code(), StatusCode::kParseError);
  expectMessage(e.status(), "empty.jpg: empty file");
}

// ---------------------------------------------------------------------------------------------
// Orientation.

// The raw pixel shown at displayed position (X, Y) for EXIF orientation o of a w x h raw image
// (EXIF 2.3, tag 0x0112: 6 = "row 0 is the visual right-hand side, column 0 the visual top").
std::pair<int, int> rawOf(int o, int X, int Y, int w, int h) {
  switch (o) {
    case 2:
      return {w - 1 - X, Y};
    case 3:
      return {w - 1 - X, h - 1 - Y};
    case 4:
      return {X, h - 1 - Y};
    case 5:
      return {Y, X};
    case 6:
      return {Y, h - 1 - X};
    case 7:
      return {w - 1 - Y, h - 1 - X};
    case 8:
      return {w - 1 - Y, X};
    default:
      return {X, Y};
  }
}

TEST(ImageIo, TiffOrientationTagsAreAppliedExactly) {
  const int w = 7, h = 5;
  const Image8 raw = image_test::randomImage8(w, h, 21);
  const LinearImage expected_raw = toLinear(raw);
  const auto dir = imageTempDir("orientation_tiff");
  for (int o = 1; o <= 8; ++o) {
    const std::string path = (dir / std::string("o").append(std::to_string(o)).append(".tif")).string();
    ASSERT_TRUE(writeWithOiio(path, w, h, 4, OIIO::TypeDesc::UINT8, raw.rgba.data(), [&](OIIO::ImageSpec& s) {
      s.attribute("Orientation", o);
      s.attribute("oiio:UnassociatedAlpha", 1);
    }));
    Expected<ImageInfo> info = probeImage(path);
    ASSERT_TRUE(info.hasValue());
    EXPECT_EQ(info->orientation, o);
    EXPECT_EQ(info->width, w);  // as stored
    const LinearImage im = readOk(path);
    ASSERT_EQ(im.width, o >= 5 ? h : w) << o;
    ASSERT_EQ(im.height, o >= 5 ? w : h) << o;
    for (int Y = 0; Y < im.height; ++Y)
      for (int X = 0; X < im.width; ++X) {
        const auto [x, y] = rawOf(o, X, Y, w, h);
        for (int c = 0; c < 4; ++c)
          ASSERT_EQ(im.pixel(X, Y)[c], expected_raw.pixel(x, y)[c]) << o << " " << X << "," << Y;
      }
    ImageReadOptions keep;
    keep.apply_orientation = false;
    EXPECT_TRUE(sameImage(readOk(path, keep), expected_raw)) << o;
  }
  // The EXIF wording for 6, checked on its own: raw row 0 becomes the right column, raw column 0
  // the top row (so the raw top-left pixel is displayed top-right).
  const LinearImage six = readOk((dir / "o6.tif").string());
  for (int c = 0; c < 4; ++c) EXPECT_EQ(six.pixel(h - 1, 0)[c], expected_raw.pixel(0, 0)[c]);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(six.pixel(h - 1, w - 1)[c], expected_raw.pixel(w - 1, 0)[c]);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(six.pixel(0, 0)[c], expected_raw.pixel(0, h - 1)[c]);
}

TEST(ImageIo, JpegExifOrientationMovesPixels) {
  // 64 x 32 raw, 4 x 2 blocks of 16 x 16 in 8 distinct colours (JPEG keeps block centres).
  const int w = 64, h = 32;
  Image8 raw;
  raw.width = w;
  raw.height = h;
  raw.rgba.resize(static_cast<size_t>(w) * h * 4);
  auto blockColour = [](int b, int c) { return static_cast<uint8_t>((b >> c) & 1 ? 230 : 25); };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int b = x / 16 + 4 * (y / 16);
      for (int c = 0; c < 3; ++c) raw.pixel(x, y)[c] = blockColour(b, c);
      raw.pixel(x, y)[3] = 255;
    }
  std::vector<uint8_t> rgb;
  for (size_t i = 0; i < raw.rgba.size(); ++i)
    if (i % 4 != 3) rgb.push_back(raw.rgba[i]);
  const auto dir = imageTempDir("orientation_jpeg");
  for (const int o : {6, 3}) {
    const std::string path = (dir / std::string("o").append(std::to_string(o)).append(".jpg")).string();
    ASSERT_TRUE(writeWithOiio(path, w, h, 3, OIIO::TypeDesc::UINT8, rgb.data(), [&](OIIO::ImageSpec& s) {
      s.attribute("Orientation", o);
      s.attribute("Compression", "jpeg:95");
    }));
    Expected<ImageInfo> info = probeImage(path);
    ASSERT_TRUE(info.hasValue());
    EXPECT_EQ(info->orientation, o);
    EXPECT_EQ(info->format, "jpeg");

    const Image8 shown = toImage8(readOk(path));
    ASSERT_EQ(shown.width, o == 6 ? h : w);
    ASSERT_EQ(shown.height, o == 6 ? w : h);
    for (int Y = 8; Y < shown.height; Y += 16)
      for (int X = 8; X < shown.width; X += 16) {
        const auto [x, y] = rawOf(o, X, Y, w, h);
        const int b = x / 16 + 4 * (y / 16);
        for (int c = 0; c < 3; ++c)
          EXPECT_NEAR(shown.pixel(X, Y)[c], blockColour(b, c), 12) << "o=" << o << " at " << X << "," << Y;
      }
    ImageReadOptions keep;
    keep.apply_orientation = false;
    const Image8 stored = toImage8(readOk(path, keep));
    ASSERT_EQ(stored.width, w);
    ASSERT_EQ(stored.height, h);
    for (int y = 8; y < h; y += 16)
      for (int x = 8; x < w; x += 16)
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(stored.pixel(x, y)[c], blockColour(x / 16 + 4 * (y / 16), c), 12);
  }
}

// ---------------------------------------------------------------------------------------------
// Memory and files, encoding, threads.

TEST(ImageIo, MemoryAndFileReadsAgree) {
  const Image8 im = image_test::randomImage8(31, 23, 4);
  const auto dir = imageTempDir("memory_vs_file");
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  writeBytes(dir / "a.png", encodeOk(im));
  writeBytes(dir / "a.jpg", encodeOk(im, jpeg));
  ASSERT_TRUE(writeWithOiio((dir / "a.tif").string(), 31, 23, 4, OIIO::TypeDesc::UINT8, im.rgba.data()));
  ASSERT_TRUE(
      writeWithOiio((dir / "a.exr").string(), 31, 23, 4, OIIO::TypeDesc::UINT8, im.rgba.data()));  // stored as half
  // SGI has no memory proxy in OpenImageIO 2.4: the bytes go through a private temp file.
  ASSERT_TRUE(writeWithOiio((dir / "a.sgi").string(), 31, 23, 4, OIIO::TypeDesc::UINT8, im.rgba.data()));
  for (const char* name : {"a.png", "a.jpg", "a.tif", "a.exr", "a.sgi"}) {
    const LinearImage from_file = readOk((dir / name).string());
    const std::vector<uint8_t> bytes = readBytes(dir / name);
    EXPECT_TRUE(sameImage(readMemoryOk(bytes, name), from_file)) << name;
    EXPECT_EQ(from_file.width, 31) << name;
  }
  // The content decides, not the name: PNG bytes called .jpg, and bytes with no name at all.
  const std::vector<uint8_t> png = readBytes(dir / "a.png");
  EXPECT_TRUE(sameImage(readMemoryOk(png, "misnamed.jpg"), toLinear(im)));
  EXPECT_TRUE(sameImage(readMemoryOk(png, ""), toLinear(im)));
  // A truncated SGI through the temp-file path: the message names the upload, not the temp file.
  const std::vector<uint8_t> sgi = readBytes(dir / "a.sgi");
  Expected<LinearImage> cut = readImageFromMemory(std::span(sgi.data(), sgi.size() / 2), "cut.sgi");
  ASSERT_FALSE(cut.hasValue());
  EXPECT_EQ(cut.status().code(), StatusCode::kParseError);
  EXPECT_EQ(cut.status().message().find("flexi_image_"), std::string::npos) << cut.status().message();
}

TEST(ImageIo, WriteImagePicksTheFormatFromTheExtension) {
  const Image8 im = image_test::randomImage8(9, 7, 8, true);
  const auto dir = imageTempDir("write");
  ASSERT_TRUE(writeImage(im, (dir / "a.png").string()).isOk());
  ASSERT_TRUE(writeImage(im, (dir / "b.JPG").string()).isOk());
  ASSERT_TRUE(writeImage(im, (dir / "c.jpeg").string()).isOk());
  EXPECT_EQ(probeImage((dir / "a.png").string())->format, "png");
  EXPECT_EQ(probeImage((dir / "b.JPG").string())->format, "jpeg");
  EXPECT_EQ(probeImage((dir / "c.jpeg").string())->channels, 3);

  const Status bmp = writeImage(im, (dir / "d.bmp").string());
  EXPECT_EQ(bmp.code(), StatusCode::kInvalidArgument);
  expectMessage(bmp, "d.bmp: cannot tell the output format from the extension '.bmp' (use .png, .jpg or .jpeg)");
  EXPECT_EQ(writeImage(im, (dir / "noext").string()).code(), StatusCode::kInvalidArgument);
  const std::string nowhere = (dir / "missing_dir" / "a.png").string();
  const Status io = writeImage(im, nowhere);
  EXPECT_EQ(io.code(), StatusCode::kIoError);
  expectMessage(io, nowhere + ": cannot open for writing");

  EXPECT_EQ(*imageFormatFromPath("x/y.PnG"), ImageFileFormat::kPng);
  EXPECT_EQ(*imageFormatFromPath("y.jpeg"), ImageFileFormat::kJpeg);
  EXPECT_FALSE(imageFormatFromPath("y.png.gz").hasValue());
}

TEST(ImageIo, EncodeRejectsBadImagesAndOptions) {
  EXPECT_EQ(encodeImage(Image8{}).status().code(), StatusCode::kInvalidArgument);
  Image8 wrong = image_test::randomImage8(4, 4, 1);
  wrong.rgba.pop_back();
  EXPECT_EQ(encodeImage(wrong).status().code(), StatusCode::kInvalidArgument);
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  jpeg.jpeg_quality = 0;
  EXPECT_EQ(encodeImage(image_test::randomImage8(4, 4, 1), jpeg).status().code(), StatusCode::kInvalidArgument);
  jpeg.jpeg_quality = 101;
  EXPECT_EQ(encodeImage(image_test::randomImage8(4, 4, 1), jpeg).status().code(), StatusCode::kInvalidArgument);
  ImageWriteOptions png;
  png.png_compression = 10;
  EXPECT_EQ(encodeImage(image_test::randomImage8(4, 4, 1), png).status().code(), StatusCode::kInvalidArgument);
  // Level 0 stores, level 9 compresses: a smooth image shrinks a lot; both decode to the same.
  png.png_compression = 0;
  const std::vector<uint8_t> stored = encodeOk(image_test::smoothImage8(64, 64), png);
  png.png_compression = 9;
  const std::vector<uint8_t> packed = encodeOk(image_test::smoothImage8(64, 64), png);
  EXPECT_LT(packed.size() * 2, stored.size());
  EXPECT_TRUE(sameImage(readMemoryOk(stored, "s.png"), readMemoryOk(packed, "p.png")));
  // Quality matters: 20 is smaller than 95.
  const Image8 im = image_test::randomImage8(64, 64, 3, true);
  jpeg.jpeg_quality = 20;
  const size_t small = encodeOk(im, jpeg).size();
  jpeg.jpeg_quality = 95;
  EXPECT_LT(small, encodeOk(im, jpeg).size());
}

TEST(ImageIo, ConcurrentReadsAreIndependent) {
  // Good and bad inputs read from 8 threads at once: every good read equals the single-threaded
  // result and no error leaks into another thread's read.
  const Image8 im = image_test::randomImage8(128, 96, 12);
  ImageWriteOptions jpeg;
  jpeg.format = ImageFileFormat::kJpeg;
  const std::vector<uint8_t> png = encodeOk(im);
  const std::vector<uint8_t> jpg = encodeOk(im, jpeg);
  const std::vector<uint8_t> cut(jpg.begin(), jpg.begin() + static_cast<ptrdiff_t>(jpg.size() / 2));
  const LinearImage png_ref = readMemoryOk(png, "a.png");
  const LinearImage jpg_ref = readMemoryOk(jpg, "a.jpg");
  std::atomic<int> failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 8; ++t)
    threads.emplace_back([&, t] {
      for (int k = 0; k < 12; ++k) {
        switch ((t + k) % 3) {
          case 0: {
            Expected<LinearImage> r = readImageFromMemory(png, "a.png");
            if (!r.hasValue() || !sameImage(*r, png_ref)) ++failures;
            break;
          }
          case 1: {
            Expected<LinearImage> r = readImageFromMemory(jpg, "a.jpg");
            if (!r.hasValue() || !sameImage(*r, jpg_ref)) ++failures;
            break;
          }
          default: {
            Expected<LinearImage> r = readImageFromMemory(cut, "cut.jpg");
            if (r.hasValue() || r.status().code() != StatusCode::kParseError) ++failures;
          }
        }
      }
    });
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
}

}  // namespace
}  // namespace flexi
