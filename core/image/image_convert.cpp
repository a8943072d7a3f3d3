#include "core/image/image_convert.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "core/common/status.h"

namespace flexi {
namespace {

void checkImage(int width, int height, size_t values, const char* what) {
  FLEXI_ASSERT(width > 0 && height > 0, std::string(what) + ": empty image");
  FLEXI_ASSERT(values == static_cast<size_t>(width) * static_cast<size_t>(height) * 4,
               std::string(what) + ": pixel vector size does not match width * height * 4");
}

const std::array<float, 256>& srgb8ToLinearTable() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[static_cast<size_t>(i)] = srgbToLinear(static_cast<float>(i) / 255.0f);
    return t;
  }();
  return table;
}

// The encode of every opaque pixel's colour C / 65535 (64 KiB, built once): opaque pixels, the
// common case, then cost three lookups and no division.
const std::array<uint8_t, 65536>& opaqueEncodeTable() {
  static const std::array<uint8_t, 65536> table = [] {
    std::array<uint8_t, 65536> t{};
    for (int v = 0; v < 65536; ++v) t[static_cast<size_t>(v)] = encodeSrgb8(static_cast<float>(v) / 65535.0f);
    return t;
  }();
  return table;
}

struct Tap {
  int first = 0;          // first input index
  int count = 0;          // number of input indices
  int weight_offset = 0;  // into Taps::weights
};

struct Taps {
  std::vector<Tap> taps;       // one per output index
  std::vector<float> weights;  // concatenated
  int max_count = 0;
};

// The input indices and weights of every output index along one axis (see the header).
Taps axisTaps(int in, int out) {
  Taps t;
  t.taps.resize(static_cast<size_t>(out));
  const double scale = static_cast<double>(in) / out;
  for (int i = 0; i < out; ++i) {
    Tap& tap = t.taps[static_cast<size_t>(i)];
    tap.weight_offset = static_cast<int>(t.weights.size());
    if (out < in) {
      // Area average over [i * scale, (i + 1) * scale).
      const double x0 = i * scale, x1 = (i + 1) * scale;
      const int k0 = static_cast<int>(std::floor(x0));
      const int k1 = std::min(in - 1, static_cast<int>(std::ceil(x1)) - 1);
      tap.first = k0;
      for (int k = k0; k <= k1; ++k) {
        const double overlap = std::min(x1, k + 1.0) - std::max(x0, static_cast<double>(k));
        t.weights.push_back(static_cast<float>(overlap / scale));
      }
      tap.count = k1 - k0 + 1;
    } else {
      const double s = (i + 0.5) * scale - 0.5;
      const int k0 = static_cast<int>(std::floor(s));
      const double f = s - k0;
      const int a = std::clamp(k0, 0, in - 1), b = std::clamp(k0 + 1, 0, in - 1);
      if (a == b || f == 0.0) {
        tap.first = f == 0.0 ? a : b;
        tap.count = 1;
        t.weights.push_back(1.0f);
      } else {
        tap.first = a;
        tap.count = 2;
        t.weights.push_back(static_cast<float>(1.0 - f));
        t.weights.push_back(static_cast<float>(f));
      }
    }
    t.max_count = std::max(t.max_count, tap.count);
  }
  return t;
}

}  // namespace

LinearImage toLinear(const Image8& image) {
  checkImage(image.width, image.height, image.rgba.size(), "toLinear");
  const std::array<float, 256>& lin = srgb8ToLinearTable();
  LinearImage out;
  out.width = image.width;
  out.height = image.height;
  out.rgba.resize(image.rgba.size());
  const uint8_t* s = image.rgba.data();
  uint16_t* d = out.rgba.data();
  const size_t n = image.rgba.size() / 4;
  for (size_t p = 0; p < n; ++p, s += 4, d += 4) {
    // 16-bit alpha A = a8 * 257 (exactly a8 / 255 * 65535); colour = round(linear * A). readImage
    // uses the same arithmetic, so decoding a PNG of an Image8 equals toLinear of it bit for bit.
    const uint32_t a = uint32_t{s[3]} * 257;
    const float af = static_cast<float>(a);
    for (int c = 0; c < 3; ++c) d[c] = static_cast<uint16_t>(lin[s[c]] * af + 0.5f);
    d[3] = static_cast<uint16_t>(a);
  }
  return out;
}

Image8 toImage8(const LinearImage& image) {
  checkImage(image.width, image.height, image.rgba.size(), "toImage8");
  const std::array<uint8_t, 65536>& opaque = opaqueEncodeTable();
  Image8 out;
  out.width = image.width;
  out.height = image.height;
  out.rgba.resize(image.rgba.size());
  const uint16_t* s = image.rgba.data();
  uint8_t* d = out.rgba.data();
  const size_t n = image.rgba.size() / 4;
  for (size_t p = 0; p < n; ++p, s += 4, d += 4) {
    if (s[3] == 65535) {
      for (int c = 0; c < 3; ++c) d[c] = opaque[s[c]];
      d[3] = 255;
      continue;
    }
    if (s[3] == 0) {
      d[0] = d[1] = d[2] = d[3] = 0;
      continue;
    }
    const float a = static_cast<float>(s[3]);
    for (int c = 0; c < 3; ++c) d[c] = encodeSrgb8(std::min(1.0f, static_cast<float>(s[c]) / a));
    d[3] = quantize8(a / 65535.0f);
  }
  return out;
}

LinearImage resizeLinear(const LinearImage& image, int width, int height) {
  checkImage(image.width, image.height, image.rgba.size(), "resizeLinear");
  FLEXI_ASSERT(width > 0 && height > 0, "resizeLinear: target size must be positive");
  if (width == image.width && height == image.height) return image;
  const Taps tx = axisTaps(image.width, width);
  const Taps ty = axisTaps(image.height, height);

  // Rows are resampled horizontally on demand into a ring of float rows; an output row needs
  // the contiguous input rows [first, first + count), and `first` never decreases, so a ring of
  // max_count rows indexed by row % max_count holds every row an output row needs.
  const size_t row_values = static_cast<size_t>(width) * 4;
  const int ring = ty.max_count;
  std::vector<float> rows(row_values * static_cast<size_t>(ring));
  std::vector<int> ring_row(static_cast<size_t>(ring), -1);
  auto horizontal = [&](int r) -> const float* {
    const size_t slot = static_cast<size_t>(r % ring);
    float* dst = rows.data() + slot * row_values;
    if (ring_row[slot] == r) return dst;
    ring_row[slot] = r;
    const uint16_t* src = image.pixel(0, r);
    for (int i = 0; i < width; ++i) {
      const Tap& tap = tx.taps[static_cast<size_t>(i)];
      const float* w = tx.weights.data() + tap.weight_offset;
      float acc[4] = {0, 0, 0, 0};
      for (int k = 0; k < tap.count; ++k) {
        const uint16_t* px = src + static_cast<size_t>(tap.first + k) * 4;
        for (int c = 0; c < 4; ++c) acc[c] += w[k] * static_cast<float>(px[c]);
      }
      std::memcpy(dst + static_cast<size_t>(i) * 4, acc, sizeof acc);
    }
    return dst;
  };

  LinearImage out;
  out.width = width;
  out.height = height;
  out.rgba.resize(row_values * static_cast<size_t>(height));
  std::vector<float> acc(row_values);
  for (int j = 0; j < height; ++j) {
    const Tap& tap = ty.taps[static_cast<size_t>(j)];
    const float* w = ty.weights.data() + tap.weight_offset;
    std::fill(acc.begin(), acc.end(), 0.0f);
    for (int k = 0; k < tap.count; ++k) {
      const float* h = horizontal(tap.first + k);
      for (size_t v = 0; v < row_values; ++v) acc[v] += w[k] * h[v];
    }
    uint16_t* dst = out.pixel(0, j);
    for (size_t v = 0; v < row_values; ++v) dst[v] = static_cast<uint16_t>(std::clamp(acc[v], 0.0f, 65535.0f) + 0.5f);
  }
  return out;
}

Status applyMask(LinearImage& image, const LinearImage& mask) {
  if (mask.empty()) return invalidArgument("the mask image is empty");
  if (mask.width != image.width || mask.height != image.height)
    return invalidArgument("the mask is " + std::to_string(mask.width) + "x" + std::to_string(mask.height) +
                           ", the photo " + std::to_string(image.width) + "x" + std::to_string(image.height) +
                           " (they must be the same size)");
  const size_t n = static_cast<size_t>(image.width) * image.height;
  bool cutout = false;
  for (size_t k = 0; k < n && !cutout; ++k) cutout = mask.rgba[4 * k + 3] != 65535;
  std::vector<float> coded;  // linearToSrgb of every 16-bit value (3 pow per pixel would dominate)
  if (!cutout) {
    coded.resize(65536);
    for (int v = 0; v < 65536; ++v) coded[v] = linearToSrgb(v / 65535.0f);
  }
  for (size_t k = 0; k < n; ++k) {
    const uint16_t* q = &mask.rgba[4 * k];
    float m;
    if (cutout) {
      m = q[3] / 65535.0f;
    } else {
      m = (coded[q[0]] + coded[q[1]] + coded[q[2]]) / 3.0f;
      m = m < 0.0f ? 0.0f : (m > 1.0f ? 1.0f : m);
    }
    uint16_t* p = &image.rgba[4 * k];
    for (int c = 0; c < 4; ++c) p[c] = static_cast<uint16_t>(std::lround(p[c] * m));
  }
  return Status::ok();
}

}  // namespace flexi
