#include "core/image/mip_pyramid.h"

#include <atomic>
#include <string>
#include <utility>

#include "core/common/status.h"

namespace flexi {
namespace {

std::atomic<uint64_t> next_id{1};

// The texels of an axis of size n that texel i of the next level averages: [first, first + count).
struct Span {
  int first, count;
};
inline Span spanOf(int n, int i, int next_n) {
  if (n == 1) return {0, 1};
  const bool last_of_odd = (n & 1) != 0 && i == next_n - 1;
  return {2 * i, last_of_odd ? 3 : 2};
}

// Rounded mean of `count` sums: (sum + count / 2) / count, exactly.
inline uint16_t mean(uint32_t sum, uint32_t count) { return static_cast<uint16_t>((sum + count / 2) / count); }

LinearImage downsample(const LinearImage& src) {
  const int w = src.width, h = src.height;
  LinearImage dst;
  dst.width = w > 1 ? w / 2 : 1;
  dst.height = h > 1 ? h / 2 : 1;
  dst.rgba.resize(static_cast<size_t>(dst.width) * static_cast<size_t>(dst.height) * 4);
  const size_t src_row = static_cast<size_t>(w) * 4;
  // Columns whose 2-texel span is regular (all but a 3-wide last one, and not a 1-wide axis).
  const int regular_x = w == 1 ? 0 : ((w & 1) != 0 ? dst.width - 1 : dst.width);
  for (int j = 0; j < dst.height; ++j) {
    const Span sy = spanOf(h, j, dst.height);
    const uint16_t* r0 = src.rgba.data() + static_cast<size_t>(sy.first) * src_row;
    uint16_t* out = dst.pixel(0, j);
    if (sy.count == 2) {
      // The common case: 2x2 texels, (a + b + c + d + 2) / 4 per channel.
      const uint16_t* r1 = r0 + src_row;
      for (int i = 0; i < regular_x; ++i) {
        const uint16_t* a = r0 + static_cast<size_t>(i) * 8;
        const uint16_t* b = r1 + static_cast<size_t>(i) * 8;
        uint16_t* o = out + static_cast<size_t>(i) * 4;
        for (int c = 0; c < 4; ++c)
          o[c] = static_cast<uint16_t>((uint32_t{a[c]} + a[c + 4] + b[c] + b[c + 4] + 2) >> 2);
      }
    } else {
      for (int i = 0; i < regular_x; ++i) {
        uint16_t* o = out + static_cast<size_t>(i) * 4;
        for (int c = 0; c < 4; ++c) {
          uint32_t sum = 0;
          for (int dy = 0; dy < sy.count; ++dy) {
            const uint16_t* p = r0 + static_cast<size_t>(dy) * src_row + static_cast<size_t>(i) * 8 + c;
            sum += uint32_t{p[0]} + p[4];
          }
          o[c] = mean(sum, static_cast<uint32_t>(2 * sy.count));
        }
      }
    }
    for (int i = regular_x; i < dst.width; ++i) {  // the 3-wide last column, or a 1-wide axis
      const Span sx = spanOf(w, i, dst.width);
      uint16_t* o = out + static_cast<size_t>(i) * 4;
      for (int c = 0; c < 4; ++c) {
        uint32_t sum = 0;
        for (int dy = 0; dy < sy.count; ++dy)
          for (int dx = 0; dx < sx.count; ++dx)
            sum += r0[static_cast<size_t>(dy) * src_row + static_cast<size_t>(sx.first + dx) * 4 + c];
        o[c] = mean(sum, static_cast<uint32_t>(sx.count * sy.count));
      }
    }
  }
  return dst;
}

}  // namespace

MipPyramid MipPyramid::build(const LinearImage& base) { return build(LinearImage(base)); }

MipPyramid MipPyramid::build(LinearImage&& base) {
  MipPyramid p;
  p.id_ = next_id.fetch_add(1, std::memory_order_relaxed);
  if (base.empty()) return p;
  FLEXI_ASSERT(base.rgba.size() == static_cast<size_t>(base.width) * static_cast<size_t>(base.height) * 4,
               "MipPyramid::build: pixel vector size does not match width * height * 4");
  int levels = 1;
  for (int w = base.width, h = base.height; w > 1 || h > 1; ++levels) {
    w = w > 1 ? w / 2 : 1;
    h = h > 1 ? h / 2 : 1;
  }
  p.levels_.reserve(static_cast<size_t>(levels));
  p.levels_.push_back(std::move(base));
  while (p.levels_.back().width > 1 || p.levels_.back().height > 1) p.levels_.push_back(downsample(p.levels_.back()));
  return p;
}

}  // namespace flexi
