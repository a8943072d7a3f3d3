#include "core/visibility/dbuffer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/raster/triangle_raster.h"

namespace flexi {
namespace {

constexpr int kBandRows = 16;  // rows per parallel task: small enough to balance, large enough to amortize binning

}  // namespace

Status DBuffer::checkSize(int width, int height) {
  if (width <= 0 || height <= 0)
    return invalidArgument("D-Buffer size must be positive, got " + std::to_string(width) + "x" +
                           std::to_string(height));
  if (int64_t{width} * height > (int64_t{1} << 28))
    return resourceExhausted("D-Buffer of " + std::to_string(width) + "x" + std::to_string(height) +
                             " pixels is too large");
  return Status::ok();
}

Expected<DBuffer> DBuffer::build(const Triangles& faces, const ImagePoints& T, const Eigen::VectorXd& F, int width,
                                 int height, const DBufferOptions& options) {
  FLEXI_RETURN_IF_ERROR(checkSize(width, height));
  if (T.rows() != F.size()) return invalidArgument("D-Buffer: T and F have different vertex counts");
  std::vector<float> image_xy, depth, face_slack;
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const int32_t v[3] = {faces(f, 0), faces(f, 1), faces(f, 2)};
    for (int32_t x : v)
      if (x < 0 || x >= T.rows())
        return invalidArgument("D-Buffer: face " + std::to_string(f) + " references a vertex outside T");
    bool finite = true;
    for (int32_t x : v) finite = finite && std::isfinite(F[x]) && T.row(x).allFinite();
    if (!finite) continue;
    for (int32_t x : v) {
      image_xy.push_back(static_cast<float>(T(x, 0)));
      image_xy.push_back(static_cast<float>(T(x, 1)));
      depth.push_back(static_cast<float>(F[x]));
    }
    face_slack.push_back(faceSlack(T.row(v[0]).transpose(), T.row(v[1]).transpose(), T.row(v[2]).transpose(),
                                   F[v[0]], F[v[1]], F[v[2]]));
  }
  return build(DBufferStreams{image_xy, depth, face_slack}, Eigen::Vector2d(1.0, 1.0), width, height, options);
}

Expected<DBuffer> DBuffer::build(const DBufferStreams& g, const Eigen::Vector2d& scale, int width, int height,
                                 const DBufferOptions& options) {
  DBuffer b;
  FLEXI_RETURN_IF_ERROR(b.rebuild(g, scale, width, height, options));
  return b;
}

Status DBuffer::rebuild(const DBufferStreams& g, const Eigen::Vector2d& scale, int width, int height,
                        const DBufferOptions& options) {
  width_ = height_ = 0;
  FLEXI_RETURN_IF_ERROR(checkSize(width, height));
  const int64_t nf = static_cast<int64_t>(g.face_slack.size());
  if (static_cast<int64_t>(g.image_xy.size()) != 6 * nf || static_cast<int64_t>(g.depth.size()) != 3 * nf)
    return invalidArgument("D-Buffer: stream lengths do not match the face count " + std::to_string(nf));
  width_ = width;
  height_ = height;
  options_ = options;
  const size_t n = static_cast<size_t>(width) * height;
  depth_.resize(n);
  slack_.resize(n);
  max_slack_ = 0.0;
  for (float v : g.face_slack) max_slack_ = v > max_slack_ ? v : max_slack_;

  auto corner = [&](int64_t f, int k) {
    return Eigen::Vector2d(double(g.image_xy[6 * f + 2 * k]) * scale.x(), double(g.image_xy[6 * f + 2 * k + 1]) * scale.y());
  };
  // Bin faces into row bands (CSR, face order kept inside each band so ties go to the lower index).
  const int bands = (height + kBandRows - 1) / kBandRows;
  first_.resize(static_cast<size_t>(nf));
  last_.resize(static_cast<size_t>(nf));
  start_.assign(static_cast<size_t>(bands) + 1, 0);
  for (int64_t f = 0; f < nf; ++f) {
    triangleRowRange(corner(f, 0), corner(f, 1), corner(f, 2), height, first_[f], last_[f]);
    if (first_[f] > last_[f]) continue;
    for (int band = first_[f] / kBandRows; band <= last_[f] / kBandRows; ++band) ++start_[band + 1];
  }
  for (int band = 0; band < bands; ++band) start_[band + 1] += start_[band];
  binned_.resize(static_cast<size_t>(start_[bands]));
  fill_.assign(start_.begin(), start_.end() - 1);
  for (int64_t f = 0; f < nf; ++f) {
    if (first_[f] > last_[f]) continue;
    for (int band = first_[f] / kBandRows; band <= last_[f] / kBandRows; ++band)
      binned_[fill_[band]++] = static_cast<int32_t>(f);
  }
  tbb::parallel_for(tbb::blocked_range<int>(0, bands), [&](const tbb::blocked_range<int>& r) {
    for (int band = r.begin(); band < r.end(); ++band) {
      const int row_begin = band * kBandRows, row_end = std::min(height, row_begin + kBandRows);
      // Each task clears its own rows: the clear is parallel and stays in this core's cache.
      const size_t k0 = static_cast<size_t>(row_begin) * width, k1 = static_cast<size_t>(row_end) * width;
      std::fill(depth_.begin() + k0, depth_.begin() + k1, std::numeric_limits<float>::infinity());
      std::fill(slack_.begin() + k0, slack_.begin() + k1, 0.0f);
      for (int64_t idx = start_[band]; idx < start_[band + 1]; ++idx) {
        const int64_t f = binned_[idx];
        const double f0 = g.depth[3 * f], f1 = g.depth[3 * f + 1], f2 = g.depth[3 * f + 2];
        const float slack = g.face_slack[f];
        rasterizeTriangleRows(corner(f, 0), corner(f, 1), corner(f, 2), width, row_begin, row_end,
                                      [&](int i, int j, const Eigen::Vector3d& w) {
                                        const size_t k = static_cast<size_t>(j) * width + i;
                                        const float d = static_cast<float>(w[0] * f0 + w[1] * f1 + w[2] * f2);
                                        if (d < depth_[k]) {
                                          depth_[k] = d;
                                          slack_[k] = slack;
                                        }
                                      });
      }
    }
  });
  return Status::ok();
}

int64_t DBuffer::coveredPixels() const {
  int64_t n = 0;
  for (float d : depth_) n += std::isfinite(d);
  return n;
}

}  // namespace flexi
