#pragma once
// Triangle rasterization: the primitive both D-Buffer passes and atlas painting are built on (paper
// §5), used by the CPU reference renderer, the D-Buffer, the atlas's coverage and packing, gutter
// dilation and the synthetic photos. An algorithm of its own (not part of a backend), so that
// algorithms never depend on the render backends. Same conventions as OpenGL so that the CPU and GPU
// backends agree pixel for pixel:
//   - pixel (i, j) covers [i, i+1) x [j, j+1); a triangle produces the pixels whose centre
//     (i + 0.5, j + 0.5) it contains;
//   - vertices are snapped to a 1/256-pixel grid (8 sub-pixel bits) and edge functions are exact
//     64-bit integers, so the top-left fill rule holds exactly: a pixel centre on an edge shared by
//     two triangles is produced by exactly one of them, and a closed mesh covers each pixel once;
//   - either winding is accepted; zero-area triangles produce nothing.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>

namespace flexi {

/// Sub-pixel resolution of the snapped vertex coordinates.
inline constexpr int kSubpixelBits = 8;
inline constexpr int64_t kSubpixel = int64_t{1} << kSubpixelBits;

/// A coordinate in pixels snapped to the sub-pixel grid: v * 256 rounded half away from zero,
/// without a libm call (llround was 3% of a repaint). Like any `s + 0.5` rounding it may round
/// up a value one double ulp below a half step; what the fill rule needs is only that equal
/// coordinates snap equally, which any pure function gives.
inline int64_t snapToSubpixel(double v) {
  const double s = v * double(kSubpixel);
  return static_cast<int64_t>(s >= 0.0 ? s + 0.5 : s - 0.5);
}

/// Calls fragment(i, j, b) for every pixel (i, j) of a width x height target whose centre lies in
/// triangle (a, b, c), with b the barycentric coordinates of the centre (b0 + b1 + b2 = 1, each in
/// [0, 1]) with respect to the snapped vertices. Coordinates are in pixels, x right, y down.
/// Vertices farther than 2^20 pixels from the target are outside its supported range: such
/// triangles must be clipped by the caller (returns false, produces nothing).
/// Same as rasterizeTriangle, producing only the rows row_begin <= j < row_end (a band of the
/// target; the parallel renderer gives each thread its own band, and the union over bands is
/// exactly the full triangle).
template <class Fragment>
bool rasterizeTriangleRows(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c, int width,
                           int row_begin, int row_end, Fragment&& fragment) {
  constexpr double kLimit = double(1 << 20);
  for (const Eigen::Vector2d* p : {&a, &b, &c})
    if (!(std::abs(p->x()) < kLimit && std::abs(p->y()) < kLimit)) return false;
  int64_t x[3] = {snapToSubpixel(a.x()), snapToSubpixel(b.x()), snapToSubpixel(c.x())};
  int64_t y[3] = {snapToSubpixel(a.y()), snapToSubpixel(b.y()), snapToSubpixel(c.y())};
  // Twice the signed area; make the winding positive (clockwise on screen, y down).
  int64_t area = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
  if (area == 0) return true;
  int order[3] = {0, 1, 2};
  if (area < 0) {
    std::swap(order[1], order[2]);
    area = -area;
  }
  const int64_t X[3] = {x[order[0]], x[order[1]], x[order[2]]};
  const int64_t Y[3] = {y[order[0]], y[order[1]], y[order[2]]};
  // Edge k is opposite vertex k: from vertex k+1 to vertex k+2. E_k(p) > 0 inside.
  int64_t A[3], B[3], C[3], bias[3];
  for (int k = 0; k < 3; ++k) {
    const int i = (k + 1) % 3, j = (k + 2) % 3;
    A[k] = Y[i] - Y[j];
    B[k] = X[j] - X[i];
    C[k] = X[i] * Y[j] - X[j] * Y[i];
    // Top-left rule (y down): a point exactly on an edge is inside only for a top edge
    // (horizontal, interior below) or a left edge.
    const bool top = A[k] == 0 && B[k] > 0;
    const bool left = A[k] > 0;
    bias[k] = (top || left) ? 0 : -1;
  }
  const int64_t min_x = std::min({X[0], X[1], X[2]}), max_x = std::max({X[0], X[1], X[2]});
  const int64_t min_y = std::min({Y[0], Y[1], Y[2]}), max_y = std::max({Y[0], Y[1], Y[2]});
  // Pixels whose centre (i·S + S/2) can lie in the box.
  auto first = [](int64_t lo) { return static_cast<int>((lo - kSubpixel / 2 + kSubpixel - 1) >> kSubpixelBits); };
  auto last = [](int64_t hi) { return static_cast<int>((hi - kSubpixel / 2) >> kSubpixelBits); };
  const int i0 = std::max(0, first(min_x)), i1 = std::min(width - 1, last(max_x));
  const int j0 = std::max(row_begin, first(min_y)), j1 = std::min(row_end - 1, last(max_y));
  const double inv_area = 1.0 / static_cast<double>(area);
  if (i0 > i1) return true;
  // Edge functions at the first pixel centre of each row, then stepped by A per column: exact
  // integer additions, the same values as evaluating A px + B py + C at every pixel.
  const int64_t px0 = int64_t{i0} * kSubpixel + kSubpixel / 2;
  for (int j = j0; j <= j1; ++j) {
    const int64_t py = int64_t{j} * kSubpixel + kSubpixel / 2;
    int64_t e0 = A[0] * px0 + B[0] * py + C[0] + bias[0];
    int64_t e1 = A[1] * px0 + B[1] * py + C[1] + bias[1];
    int64_t e2 = A[2] * px0 + B[2] * py + C[2] + bias[2];
    const int64_t s0 = A[0] * kSubpixel, s1 = A[1] * kSubpixel, s2 = A[2] * kSubpixel;
    for (int i = i0; i <= i1; ++i, e0 += s0, e1 += s1, e2 += s2) {
      if ((e0 | e1 | e2) < 0) continue;  // some biased edge function is negative: outside
      Eigen::Vector3d bary;
      bary[order[0]] = static_cast<double>(e0 - bias[0]) * inv_area;
      bary[order[1]] = static_cast<double>(e1 - bias[1]) * inv_area;
      bary[order[2]] = static_cast<double>(e2 - bias[2]) * inv_area;
      fragment(i, j, bary);
    }
  }
  return true;
}

template <class Fragment>
bool rasterizeTriangle(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c, int width,
                       int height, Fragment&& fragment) {
  return rasterizeTriangleRows(a, b, c, width, 0, height, std::forward<Fragment>(fragment));
}

/// Rows [first, last] a triangle can produce (its snapped bounding box), clamped to [0, height);
/// first > last when it produces none. For binning triangles into row bands.
inline void triangleRowRange(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c, int height,
                             int& first_row, int& last_row) {
  const double lo = std::min({a.y(), b.y(), c.y()}), hi = std::max({a.y(), b.y(), c.y()});
  if (!(lo > -double(1 << 20) && hi < double(1 << 20))) {
    first_row = 1;
    last_row = 0;
    return;
  }
  const int64_t min_y = snapToSubpixel(lo), max_y = snapToSubpixel(hi);
  first_row = std::max(0, static_cast<int>((min_y - kSubpixel / 2 + kSubpixel - 1) >> kSubpixelBits));
  last_row = std::min(height - 1, static_cast<int>((max_y - kSubpixel / 2) >> kSubpixelBits));
}

}  // namespace flexi
