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
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/image/image.h"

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
    // Clamping s to [-1, w] first keeps the integer conversion defined and changes nothing:
    // every s <= 0 (>= w - 1) already reads texel 0 (w - 1) alone.
    const float s = std::fmin(std::fmax(u * static_cast<float>(l.width) - 0.5f, -1.0f), static_cast<float>(l.width));
    const float t = std::fmin(std::fmax(v * static_cast<float>(l.height) - 0.5f, -1.0f), static_cast<float>(l.height));
    const float fs = std::floor(s), ft = std::floor(t);
    const float a = s - fs, b = t - ft;
    const int i0 = static_cast<int>(fs), j0 = static_cast<int>(ft);
    const int x0 = i0 < 0 ? 0 : (i0 >= l.width ? l.width - 1 : i0);
    const int x1 = i0 + 1 < 0 ? 0 : (i0 + 1 >= l.width ? l.width - 1 : i0 + 1);
    const int y0 = j0 < 0 ? 0 : (j0 >= l.height ? l.height - 1 : j0);
    const int y1 = j0 + 1 < 0 ? 0 : (j0 + 1 >= l.height ? l.height - 1 : j0 + 1);
    const uint16_t* r0 = l.rgba.data() + static_cast<size_t>(y0) * static_cast<size_t>(l.width) * 4;
    const uint16_t* r1 = l.rgba.data() + static_cast<size_t>(y1) * static_cast<size_t>(l.width) * 4;
    auto texel = [](const uint16_t* p) {
      return Eigen::Vector4f(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]),
                             static_cast<float>(p[3]));
    };
    const Eigen::Vector4f v00 = texel(r0 + x0 * 4), v10 = texel(r0 + x1 * 4);
    const Eigen::Vector4f v01 = texel(r1 + x0 * 4), v11 = texel(r1 + x1 * 4);
    // GL's weights: (1 - a)(1 - b), a(1 - b), (1 - a)b, ab; texel values are unorm16 / 65535.
    const Eigen::Vector4f sum =
        ((1.0f - a) * (1.0f - b)) * v00 + (a * (1.0f - b)) * v10 + ((1.0f - a) * b) * v01 + (a * b) * v11;
    return sum * (1.0f / 65535.0f);
  }

 private:
  std::vector<LinearImage> levels_;
  uint64_t id_ = 0;
};

}  // namespace flexi
