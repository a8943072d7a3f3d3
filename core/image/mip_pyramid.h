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

namespace flexi {

class MipPyramid {
 public:
  MipPyramid() = default;
  /// Builds every level from `base` down to 1 x 1. Each level is a 2x2 box filter of the one
  /// above (for an odd size the last row / column also averages in the one texel left over, so
  /// every texel of level k contributes). An empty `base` gives an empty pyramid.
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
  /// detail `lod`, as described above.
  Eigen::Vector4f sample(float x, float y, float lod) const;
  /// Bilinear sample of level k at normalized coordinates (u, v).
  Eigen::Vector4f sampleLevel(int k, float u, float v) const;

 private:
  std::vector<LinearImage> levels_;
  uint64_t id_ = 0;
};

}  // namespace flexi
