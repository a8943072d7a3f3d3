#pragma once
// The D-Buffer (paper §5), first pass and query: the mesh rasterized into the source-image domain
// at the mapped vertex positions T(v), with F(v) = Σ_i D(v, p_i) as depth, the least F winning.
// A surface point p is then visible (textured by this image) when F(p) matches the buffer at T(p).
//
// Tolerance. The buffer holds, at each pixel centre c, F of the winning triangle evaluated at c,
// while a query evaluates F at T(p), up to half a pixel diagonal away. F is continuous and
// piecewise linear on the visible surface, so the two differ by at most G · √2/2, with G the
// largest image-space gradient |∇F| of the visible triangles within that half diagonal. The buffer
// keeps |∇F| · √2/2 of each pixel's winner; a query takes the largest over the 3x3 pixels around
// c (which contain every point within half a diagonal of c) and passes when
//     F(p) <= B(c) + slack + epsilon · max(1, |B(c)|),
// epsilon absorbing rounding (float storage). A point on a surface behind the winner is rejected
// as soon as its F exceeds the winner's by more than the visible surface's change over half a
// pixel diagonal.

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/common/status.h"
#include "core/mapping/mapping.h"
#include "core/mesh/mesh.h"

namespace flexi {

struct DBufferOptions {
  double epsilon = 1e-9;  // relative slack of the comparison, for rounding only
};

class DBuffer {
 public:
  /// Rasterizes `faces` at image positions T (#V by 2, pixels) with depth F (#V; +inf or NaN
  /// entries never win) into a width x height buffer. Errors: non-positive size, more than
  /// 2^28 pixels, or table sizes that do not match.
  static Expected<DBuffer> build(const Triangles& faces, const ImagePoints& T, const Eigen::VectorXd& F, int width,
                                 int height, const DBufferOptions& options = {});

  /// True when a surface point mapped to `image` with value `f` is the visible one there. Points
  /// outside the image, or on a pixel no triangle covers, are not visible.
  bool visible(const Eigen::Vector2d& image, double f) const;

  int width() const { return width_; }
  int height() const { return height_; }
  /// Least F at pixel (i, j), +inf where no triangle covers the pixel centre.
  float depth(int i, int j) const { return depth_[static_cast<size_t>(j) * width_ + i]; }
  /// Number of pixels some triangle covers.
  int64_t coveredPixels() const;

 private:
  int width_ = 0, height_ = 0;
  DBufferOptions options_;
  std::vector<float> depth_;  // width x height, row-major, +inf = empty
  std::vector<float> slack_;  // |∇F| · √2/2 of the winning triangle
};

}  // namespace flexi
