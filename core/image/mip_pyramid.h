#pragma once
// A mip pyramid of a linear, premultiplied image and the trilinear sampler both render backends
// implement identically (the EGL backend uploads exactly these levels; no glGenerateMipmap).
//
// Sampling follows OpenGL's textureLod() on a GL_LINEAR_MIPMAP_LINEAR / GL_LINEAR,
// CLAMP_TO_EDGE texture:
//   - coordinates are level-0 image pixels (x right, y down; pixel centres at i + 0.5);
//   - level k has size max(1, floor(w / 2^k)) x max(1, floor(h / 2^k)), down to 1 x 1;
//   - lod <= 0: bilinear on level 0; 0 < lod: lod is clamped to [0, levels - 1] and levels
//     floor(lod) and floor(lod) + 1 are each sampled bilinearly at the same normalized position
//     (x / w, y / h) and blended by fract(lod);
//   - bilinear: with s = u * w_k - 0.5, t = v * h_k - 0.5, texels floor(s), floor(s) + 1 (rows
//     likewise) clamped to the level, weights fract(s), fract(t).

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/image/image.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace flexi {

class MipPyramid {
 public:
  MipPyramid() = default;
  /// Builds every level from `base` down to 1 x 1. Each level is a 2x2 box filter of the one
  /// above (for an odd size the last row / column also averages in the one texel left over, so
  /// every texel of level k contributes). Precisely, along an axis of size n > 1, texel i of the
  /// next level averages texels 2i and 2i + 1, and when n is odd its last texel averages the last
  /// three (2i, 2i + 1, 2i + 2); an axis of size 1 stays 1 (texel 0 alone). The 2-D texel is the
  /// plain mean of the 1, 2, 3, 4, 6 or 9 texels so selected, computed exactly in integers and
  /// rounded to nearest (halves up). An empty `base` gives an empty pyramid.
  static MipPyramid build(const LinearImage& base);
  /// Same, taking ownership of `base` as level 0 (no copy).
  static MipPyramid build(LinearImage&& base);

  int levels() const { return static_cast<int>(levels_.size()); }
  const LinearImage& level(int k) const { return levels_[static_cast<size_t>(k)]; }
  int width() const { return levels_.empty() ? 0 : levels_[0].width; }
  int height() const { return levels_.empty() ? 0 : levels_[0].height; }
  bool empty() const { return levels_.empty(); }
  /// A process-unique id, new for every build: renderers cache uploaded textures by it.
  uint64_t id() const { return id_; }

  /// Premultiplied linear RGBA (components in [0, 1]) at image position (x, y) and level of
  /// detail `lod`, as described above, in float: u = x / w, v = y / h, the blend is
  /// (1 - f) * level(floor(lod)) + f * level(floor(lod) + 1). A NaN lod counts as 0; an empty
  /// pyramid samples (0, 0, 0, 0). Allocates nothing; safe to call from many threads.
  Eigen::Vector4f sample(float x, float y, float lod) const {
    if (levels_.empty()) return Eigen::Vector4f::Zero();
    const float u = x / static_cast<float>(levels_[0].width);
    const float v = y / static_cast<float>(levels_[0].height);
    if (!(lod > 0.0f)) return sampleLevel(0, u, v);
    const float top = static_cast<float>(levels_.size() - 1);
    if (lod >= top) return sampleLevel(static_cast<int>(levels_.size()) - 1, u, v);
    const int k = static_cast<int>(lod);  // lod in (0, top): floor
    const float f = lod - static_cast<float>(k);
    if (f == 0.0f) return sampleLevel(k, u, v);  // the blend's second term is 0 * a finite value
    return (1.0f - f) * sampleLevel(k, u, v) + f * sampleLevel(k + 1, u, v);
  }

  /// Bilinear sample of level k (0 <= k < levels()) at normalized coordinates (u, v), clamped to
  /// the edge. Non-finite coordinates give an edge texel (which one is unspecified).
  Eigen::Vector4f sampleLevel(int k, float u, float v) const {
    const LinearImage& l = levels_[static_cast<size_t>(k)];
    const float w = static_cast<float>(l.width), h = static_cast<float>(l.height);
    // Clamping s to [-1, w] first keeps the integer conversion defined and changes nothing (every
    // s <= 0, or >= w - 1, reads texel 0, or w - 1, alone); written as comparisons so that NaN
    // becomes -1 and no libm call is made (floor below is the same reason: baseline x86-64 has
    // no roundss).
    float s = u * w - 0.5f, t = v * h - 0.5f;
    s = s > -1.0f ? s : -1.0f;
    s = s < w ? s : w;
    t = t > -1.0f ? t : -1.0f;
    t = t < h ? t : h;
    int i0 = static_cast<int>(s), j0 = static_cast<int>(t);  // truncation, then floor:
    i0 -= static_cast<float>(i0) > s ? 1 : 0;
    j0 -= static_cast<float>(j0) > t ? 1 : 0;
    const float a = s - static_cast<float>(i0), b = t - static_cast<float>(j0);
    const int x0 = i0 < 0 ? 0 : (i0 < l.width ? i0 : l.width - 1), x1 = i0 + 1 < l.width ? i0 + 1 : l.width - 1;
    const int y0 = j0 < 0 ? 0 : (j0 < l.height ? j0 : l.height - 1), y1 = j0 + 1 < l.height ? j0 + 1 : l.height - 1;
    const size_t row = static_cast<size_t>(l.width) * 4;
    const uint16_t* r0 = l.rgba.data() + static_cast<size_t>(y0) * row;
    const uint16_t* r1 = l.rgba.data() + static_cast<size_t>(y1) * row;
    const uint16_t* p00 = r0 + static_cast<size_t>(x0) * 4;
    const uint16_t* p10 = r0 + static_cast<size_t>(x1) * 4;
    const uint16_t* p01 = r1 + static_cast<size_t>(x0) * 4;
    const uint16_t* p11 = r1 + static_cast<size_t>(x1) * 4;
    // GL's weights: (1 - a)(1 - b), a(1 - b), (1 - a)b, ab; texel values are unorm16 / 65535. The
    // SSE2 path performs the same float operations in the same order (no FMA), so both paths
    // give identical results.
    const float w00 = (1.0f - a) * (1.0f - b), w10 = a * (1.0f - b), w01 = (1.0f - a) * b, w11 = a * b;
    Eigen::Vector4f out;
#if defined(__SSE2__)
    auto texel = [](const uint16_t* q) {
      const __m128i v = _mm_loadl_epi64(reinterpret_cast<const __m128i*>(q));
      return _mm_cvtepi32_ps(_mm_unpacklo_epi16(v, _mm_setzero_si128()));
    };
    __m128 sum = _mm_mul_ps(_mm_set1_ps(w00), texel(p00));
    sum = _mm_add_ps(sum, _mm_mul_ps(_mm_set1_ps(w10), texel(p10)));
    sum = _mm_add_ps(sum, _mm_mul_ps(_mm_set1_ps(w01), texel(p01)));
    sum = _mm_add_ps(sum, _mm_mul_ps(_mm_set1_ps(w11), texel(p11)));
    _mm_storeu_ps(out.data(), _mm_mul_ps(sum, _mm_set1_ps(1.0f / 65535.0f)));
#else
    for (int c = 0; c < 4; ++c)
      out[c] = (w00 * static_cast<float>(p00[c]) + w10 * static_cast<float>(p10[c]) + w01 * static_cast<float>(p01[c]) +
                w11 * static_cast<float>(p11[c])) *
               (1.0f / 65535.0f);
#endif
    return out;
  }

 private:
  std::vector<LinearImage> levels_;
  uint64_t id_ = 0;
};

}  // namespace flexi
