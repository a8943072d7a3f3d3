#pragma once
// Images in the engine. Two representations:
//   - Image8: 8-bit RGBA, sRGB-encoded colour, straight alpha. What is encoded to PNG/JPEG (the
//     atlas, previews).
//   - LinearImage: 16-bit unsigned-normalized RGBA in linear light with premultiplied alpha. What
//     every source photo and base texture is decoded to; painting filters and blends in it.
// Conventions shared by both: row 0 is the top row as the image is displayed (EXIF orientation
// already applied), pixels are stored row-major, 4 channels interleaved; pixel (i, j) covers
// [i, i+1) x [j, j+1) in image coordinates (x right, y down), so its centre is (i + 0.5, j + 0.5).

#include <cmath>
#include <cstdint>
#include <cstring>
#include <vector>

namespace flexi {

struct Image8 {
  int width = 0, height = 0;
  std::vector<uint8_t> rgba;  // width * height * 4, sRGB colour, straight alpha

  bool empty() const { return width <= 0 || height <= 0; }
  uint8_t* pixel(int i, int j) { return rgba.data() + (static_cast<size_t>(j) * width + i) * 4; }
  const uint8_t* pixel(int i, int j) const { return rgba.data() + (static_cast<size_t>(j) * width + i) * 4; }
};

struct LinearImage {
  int width = 0, height = 0;
  std::vector<uint16_t> rgba;  // width * height * 4, linear light, premultiplied alpha, value / 65535

  bool empty() const { return width <= 0 || height <= 0; }
  uint16_t* pixel(int i, int j) { return rgba.data() + (static_cast<size_t>(j) * width + i) * 4; }
  const uint16_t* pixel(int i, int j) const { return rgba.data() + (static_cast<size_t>(j) * width + i) * 4; }
};

/// The sRGB transfer functions (IEC 61966-2-1), on [0, 1].
inline float srgbToLinear(float s) {
  return s <= 0.04045f ? s / 12.92f : std::pow((s + 0.055f) / 1.055f, 2.4f);
}
inline float linearToSrgb(float l) {
  l = l < 0.0f ? 0.0f : (l > 1.0f ? 1.0f : l);
  return l <= 0.0031308f ? l * 12.92f : 1.055f * std::pow(l, 1.0f / 2.4f) - 0.055f;
}
/// Quantization used by every backend for an sRGB 8-bit channel: round to nearest.
inline uint8_t quantize8(float v) {
  v = v < 0.0f ? 0.0f : (v > 1.0f ? 1.0f : v);
  return static_cast<uint8_t>(v * 255.0f + 0.5f);
}

namespace detail {
// Exact, fast quantize8(linearToSrgb(l)): the result is a monotonic step function of l, so it is
// fixed by the 255 smallest floats at which it steps up (found once by bisection on the float
// bit patterns with the formula itself). A 4096-bucket index gives the byte at the start of l's
// bucket; at most a couple of thresholds follow inside a bucket.
struct SrgbEncodeTable {
  float threshold[257];        // threshold[b]: least l with result >= b (b = 1..255); [256] = +inf
  uint8_t bucket[4097];        // result at l = k / 4096
  SrgbEncodeTable() {
    auto exact = [](float l) { return quantize8(linearToSrgb(l)); };
    threshold[0] = -1.0f;
    for (int b = 1; b <= 255; ++b) {
      uint32_t lo = 0, hi = 0x3f800000u;  // bit patterns of 0.0f and 1.0f
      while (lo < hi) {
        const uint32_t mid = lo + (hi - lo) / 2;
        float m;
        std::memcpy(&m, &mid, 4);
        if (exact(m) >= b) hi = mid; else lo = mid + 1;
      }
      std::memcpy(&threshold[b], &lo, 4);
    }
    threshold[256] = 2.0f;
    for (int k = 0; k <= 4096; ++k) bucket[k] = exact(float(k) / 4096.0f);
  }
};
inline const SrgbEncodeTable& srgbEncodeTable() {
  static const SrgbEncodeTable table;
  return table;
}
}  // namespace detail

/// quantize8(linearToSrgb(l)), bit for bit, without pow: for per-texel encoding.
inline uint8_t encodeSrgb8(float l) {
  if (!(l > 0.0f)) return 0;
  if (l >= 1.0f) return 255;
  const detail::SrgbEncodeTable& t = detail::srgbEncodeTable();
  int b = t.bucket[static_cast<int>(l * 4096.0f)];
  while (l >= t.threshold[b + 1]) ++b;
  return static_cast<uint8_t>(b);
}

}  // namespace flexi
