#include "core/paint/gutter_dilation.h"

#include "core/raster/triangle_raster.h"

namespace flexi {

std::vector<uint8_t> atlasCoverage(const AtlasLayout& atlas) {
  std::vector<uint8_t> covered(static_cast<size_t>(atlas.width) * atlas.height, 0);
  const TexCoords& uv = *atlas.uvs;
  const Triangles& fuv = *atlas.face_uvs;
  const Eigen::Vector2d size(atlas.width, atlas.height);
  for (Eigen::Index f = 0; f < fuv.rows(); ++f) {
    Eigen::Vector2d a[3];
    bool ok = true;
    for (int k = 0; k < 3; ++k) {
      const int32_t u = fuv(f, k);
      ok = ok && u >= 0 && u < uv.rows();
      if (ok) a[k] = uv.row(u).transpose().cwiseProduct(size);
    }
    if (!ok) continue;
    rasterizeTriangle(a[0], a[1], a[2], atlas.width, atlas.height, [&](int i, int j, const Eigen::Vector3d&) {
      covered[static_cast<size_t>(j) * atlas.width + i] = 1;
    });
  }
  return covered;
}

std::vector<int32_t> dilationMap(const std::vector<uint8_t>& covered, int width, int height) {
  const size_t n = static_cast<size_t>(width) * height;
  std::vector<int32_t> source(n, -1);
  std::vector<int32_t> frontier, next;
  for (size_t k = 0; k < n; ++k)
    if (covered[k]) {
      source[k] = static_cast<int32_t>(k);
      frontier.push_back(static_cast<int32_t>(k));
    }
  // Breadth-first rings: a texel reached in ring r copies the source of the ring r-1 texel that
  // reached it first, i.e. a covered texel at chessboard distance r.
  while (!frontier.empty()) {
    next.clear();
    for (int32_t k : frontier) {
      const int i = k % width, j = k / width;
      for (int dj = -1; dj <= 1; ++dj) {
        const int y = j + dj;
        if (y < 0 || y >= height) continue;
        for (int di = -1; di <= 1; ++di) {
          const int x = i + di;
          if (x < 0 || x >= width) continue;
          const size_t q = static_cast<size_t>(y) * width + x;
          if (source[q] >= 0) continue;
          source[q] = source[k];
          next.push_back(static_cast<int32_t>(q));
        }
      }
    }
    frontier.swap(next);
  }
  return source;
}

}  // namespace flexi
