#include "core/visibility/dbuffer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/render/cpu/raster.h"

namespace flexi {

Expected<DBuffer> DBuffer::build(const Triangles& faces, const ImagePoints& T, const Eigen::VectorXd& F, int width,
                                 int height, const DBufferOptions& options) {
  if (width <= 0 || height <= 0)
    return invalidArgument("D-Buffer size must be positive, got " + std::to_string(width) + "x" +
                           std::to_string(height));
  if (int64_t{width} * height > (int64_t{1} << 28))
    return resourceExhausted("D-Buffer of " + std::to_string(width) + "x" + std::to_string(height) +
                             " pixels is too large");
  if (T.rows() != F.size()) return invalidArgument("D-Buffer: T and F have different vertex counts");
  DBuffer b;
  b.width_ = width;
  b.height_ = height;
  b.options_ = options;
  const size_t n = static_cast<size_t>(width) * height;
  b.depth_.assign(n, std::numeric_limits<float>::infinity());
  b.slack_.assign(n, 0.0f);
  const double half_diagonal = std::sqrt(0.5);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const int32_t v0 = faces(f, 0), v1 = faces(f, 1), v2 = faces(f, 2);
    if (v0 < 0 || v1 < 0 || v2 < 0 || v0 >= T.rows() || v1 >= T.rows() || v2 >= T.rows())
      return invalidArgument("D-Buffer: face " + std::to_string(f) + " references a vertex outside T");
    const double f0 = F[v0], f1 = F[v1], f2 = F[v2];
    if (!std::isfinite(f0) || !std::isfinite(f1) || !std::isfinite(f2)) continue;
    const Eigen::Vector2d a = T.row(v0).transpose(), c1 = T.row(v1).transpose(), c2 = T.row(v2).transpose();
    // Image-space gradient of the linear F on this triangle.
    const Eigen::Vector2d e1 = c1 - a, e2 = c2 - a;
    const double det = e1.x() * e2.y() - e1.y() * e2.x();
    if (det == 0.0) continue;
    const Eigen::Vector2d grad((f1 - f0) * e2.y() - (f2 - f0) * e1.y(), (f2 - f0) * e1.x() - (f1 - f0) * e2.x());
    const float slack = static_cast<float>(grad.norm() / std::abs(det) * half_diagonal);
    render::rasterizeTriangle(a, c1, c2, width, height, [&](int i, int j, const Eigen::Vector3d& w) {
      const size_t k = static_cast<size_t>(j) * width + i;
      const float d = static_cast<float>(w[0] * f0 + w[1] * f1 + w[2] * f2);
      if (d < b.depth_[k]) {
        b.depth_[k] = d;
        b.slack_[k] = slack;
      }
    });
  }
  return b;
}

bool DBuffer::visible(const Eigen::Vector2d& image, double f) const {
  if (!(image.x() >= 0 && image.y() >= 0 && image.x() < width_ && image.y() < height_) || !std::isfinite(f))
    return false;
  const int i = static_cast<int>(image.x()), j = static_cast<int>(image.y());
  const double d = depth(i, j);
  if (!std::isfinite(d)) return false;
  float slack = 0.0f;
  for (int y = std::max(0, j - 1); y <= std::min(height_ - 1, j + 1); ++y)
    for (int x = std::max(0, i - 1); x <= std::min(width_ - 1, i + 1); ++x)
      slack = std::max(slack, slack_[static_cast<size_t>(y) * width_ + x]);
  // float storage adds a relative rounding of 2^-24 to B.
  return f <= d + slack + (options_.epsilon + 1e-7) * std::max(1.0, std::abs(d));
}

int64_t DBuffer::coveredPixels() const {
  int64_t n = 0;
  for (float d : depth_) n += std::isfinite(d);
  return n;
}

}  // namespace flexi
