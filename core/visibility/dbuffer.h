#pragma once
// The D-Buffer (paper §5), first pass and query: the mesh rasterized into the source-image domain
// at the mapped vertex positions T(v), with F(v) = Σ_i D(v, p_i) as depth, the least F winning.
// A surface point p is then visible (textured by this image) when F(p) matches the buffer at T(p).
// This is the CPU backend's pass 1 (core/render/renderer.h states the rule both backends follow).
//
// Tolerance. The buffer holds, at each pixel centre c, F of the winning triangle evaluated at c,
// while a query evaluates F at T(p), up to half a pixel diagonal away. F is continuous and
// piecewise linear on the visible surface, so the two differ by at most G · √2/2, with G the
// largest image-space gradient |∇F| of the visible triangles within that half diagonal. The buffer
// keeps |∇F| · √2/2 of each pixel's winner (faceSlack); a query takes the largest over the 3x3
// pixels around c (which contain every point within half a diagonal of c) and passes when
//     F(p) <= B(c) + slack + epsilon · max(1, |B(c)|),
// epsilon absorbing rounding (float storage and float interpolation on the GPU). A point on a
// surface behind the winner is rejected as soon as its F exceeds the winner's by more than the
// visible surface's change over half a pixel diagonal.

#include <Eigen/Core>
#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "core/common/status.h"
#include "core/mapping/mapping.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct DBufferOptions {
  double epsilon = 1e-6;  // relative slack of the comparison, for rounding only (renderer.h's rule)
};

/// |∇F| · √2/2 of the linear F on the triangle (t0, t1, t2) with values (f0, f1, f2), t in buffer
/// pixels; 0 for a degenerate triangle (which produces no pixels).
inline float faceSlack(const Eigen::Vector2d& t0, const Eigen::Vector2d& t1, const Eigen::Vector2d& t2, double f0,
                       double f1, double f2) {
  const Eigen::Vector2d e1 = t1 - t0, e2 = t2 - t0;
  const double det = e1.x() * e2.y() - e1.y() * e2.x();
  if (det == 0.0 || !std::isfinite(det)) return 0.0f;
  const Eigen::Vector2d grad((f1 - f0) * e2.y() - (f2 - f0) * e1.y(), (f2 - f0) * e1.x() - (f1 - f0) * e2.x());
  return static_cast<float>(grad.norm() / std::abs(det) * std::sqrt(0.5));
}

/// Pass 1's input as per-corner streams, face after face (the renderers' render::LayerGeometry
/// holds them among others): plain data, so that the D-Buffer depends on no backend.
struct DBufferStreams {
  std::span<const float> image_xy;    // 6 per face: T at the corners, source-image pixels
  std::span<const float> depth;       // 3 per face: F at the corners
  std::span<const float> face_slack;  // 1 per face: |∇F| · √2/2 in D-Buffer pixels
};

class DBuffer {
 public:
  /// Rasterizes `faces` at buffer positions T (#V by 2, buffer pixels) with depth F (#V; faces
  /// with a +inf or NaN corner are skipped) into a width x height buffer. Errors: non-positive
  /// size, more than 2^28 pixels, or table sizes that do not match.
  static Expected<DBuffer> build(const Triangles& faces, const ImagePoints& T, const Eigen::VectorXd& F, int width,
                                 int height, const DBufferOptions& options = {});
  /// Pass 1 of a render layer from its per-corner streams (image_xy in source pixels, scaled by
  /// `scale` to buffer pixels; depth; face_slack already in buffer pixels). Parallel over row
  /// bands (TBB, in the caller's task arena); the result does not depend on the thread count.
  static Expected<DBuffer> build(const DBufferStreams& geometry, const Eigen::Vector2d& scale, int width,
                                 int height, const DBufferOptions& options = {});
  /// The same into this buffer, reusing its storage (no allocation, no page faults when the size
  /// is unchanged: what an interactive repaint wants). On error the buffer is left empty.
  Status rebuild(const DBufferStreams& geometry, const Eigen::Vector2d& scale, int width, int height,
                 const DBufferOptions& options = {});

  /// True when a surface point at buffer position `p` with value `f` is the visible one there.
  /// Points outside the buffer, or on a pixel no triangle covers, are not visible.
  bool visible(const Eigen::Vector2d& p, double f) const {
    if (!(p.x() >= 0 && p.y() >= 0 && p.x() < width_ && p.y() < height_) || !std::isfinite(f)) return false;
    const int i = static_cast<int>(p.x()), j = static_cast<int>(p.y());
    const size_t k = static_cast<size_t>(j) * width_ + i;
    const double d = depth_[k];
    if (!std::isfinite(d)) return false;
    // The rule below with the slack bounded first: f within epsilon of d passes whatever the
    // slack (>= 0), f beyond d + the largest slack of any face fails; only the rest needs the
    // 3x3 neighbourhood. Rounding is monotone, so both shortcuts agree with the full test.
    const double e = options_.epsilon * std::max(1.0, std::abs(d));
    if (f <= d + e) return true;
    if (f > (d + max_slack_) + e) return false;
    float slack = 0.0f;
    const int y0 = j > 0 ? j - 1 : 0, y1 = j + 1 < height_ ? j + 1 : j;
    const int x0 = i > 0 ? i - 1 : 0, x1 = i + 1 < width_ ? i + 1 : i;
    for (int y = y0; y <= y1; ++y) {
      const float* row = slack_.data() + static_cast<size_t>(y) * width_;
      for (int x = x0; x <= x1; ++x) slack = row[x] > slack ? row[x] : slack;
    }
    return f <= d + slack + options_.epsilon * std::max(1.0, std::abs(d));
  }

  int width() const { return width_; }
  int height() const { return height_; }
  /// Least F at pixel (i, j), +inf where no triangle covers the pixel centre.
  float depth(int i, int j) const { return depth_[static_cast<size_t>(j) * width_ + i]; }
  /// The winner's slack at pixel (i, j).
  float slack(int i, int j) const { return slack_[static_cast<size_t>(j) * width_ + i]; }
  /// Number of pixels some triangle covers.
  int64_t coveredPixels() const;

 private:
  static Status checkSize(int width, int height);
  int width_ = 0, height_ = 0;
  DBufferOptions options_;
  std::vector<float> depth_;  // width x height, row-major, +inf = empty
  std::vector<float> slack_;  // faceSlack of the winning triangle
  double max_slack_ = 0.0;     // of every face drawn (an upper bound of any slack_ entry)
  // Binning scratch, kept between rebuilds.
  std::vector<int> first_, last_;
  std::vector<int64_t> start_, fill_;
  std::vector<int32_t> binned_;
};

}  // namespace flexi
