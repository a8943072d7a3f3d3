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

}  // namespace flexi
