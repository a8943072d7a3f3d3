#pragma once
// Hand-made render layers and images shared by the backend tests.

#include <random>

#include "core/image/image.h"
#include "core/image/mip_pyramid.h"
#include "core/render/renderer.h"

namespace flexi::render::test {

inline LinearImage constantImage(int w, int h, const Eigen::Vector4f& straight) {
  LinearImage im;
  im.width = w;
  im.height = h;
  im.rgba.resize(static_cast<size_t>(w) * h * 4);
  for (size_t k = 0; k < im.rgba.size(); k += 4)
    for (int c = 0; c < 4; ++c)
      im.rgba[k + c] = static_cast<uint16_t>(std::lround((c < 3 ? straight[c] * straight[3] : straight[3]) * 65535.0f));
  return im;
}

/// Opaque image with a distinct colour per texel.
inline LinearImage gradientImage(int w, int h) {
  LinearImage im;
  im.width = w;
  im.height = h;
  im.rgba.resize(static_cast<size_t>(w) * h * 4);
  for (int j = 0; j < h; ++j)
    for (int i = 0; i < w; ++i) {
      uint16_t* p = im.pixel(i, j);
      p[0] = static_cast<uint16_t>(65535 * i / std::max(1, w - 1));
      p[1] = static_cast<uint16_t>(65535 * j / std::max(1, h - 1));
      p[2] = static_cast<uint16_t>(((i * 7 + j * 13) % 17) * 65535 / 16);
      p[3] = 65535;
    }
  return im;
}

inline void addFace(LayerGeometry& g, const Eigen::Vector2f a[3], const Eigen::Vector2f t[3], const float d[3]) {
  for (int k = 0; k < 3; ++k) {
    g.atlas_xy.push_back(a[k].x());
    g.atlas_xy.push_back(a[k].y());
    g.image_xy.push_back(t[k].x());
    g.image_xy.push_back(t[k].y());
    g.depth.push_back(d[k]);
  }
  g.face_lod.push_back(0.0f);
  g.face_slack.push_back(0.0f);
}

/// Two triangles covering atlas columns [x0, x1) of a w x h atlas, mapped to the whole image
/// scaled by (image width / w, image height / h), constant F = depth.
inline Layer quad(const MipPyramid& image, int w, int h, float depth, float x0 = 0, float x1 = -1) {
  if (x1 < 0) x1 = static_cast<float>(w);
  Layer layer;
  layer.image = &image;
  layer.dbuffer_width = image.width();
  layer.dbuffer_height = image.height();
  const float sx = float(image.width()) / w, sy = float(image.height()) / h;
  const Eigen::Vector2f a[4] = {{x0, 0}, {x1, 0}, {x1, float(h)}, {x0, float(h)}};
  Eigen::Vector2f t[4];
  for (int k = 0; k < 4; ++k) t[k] = {a[k].x() * sx, a[k].y() * sy};
  // Map each half to the full image width so that both halves of a split quad overlap in the image.
  if (x0 != 0 || x1 != w)
    for (int k = 0; k < 4; ++k) t[k].x() = (a[k].x() - x0) / (x1 - x0) * image.width();
  const float d[3] = {depth, depth, depth};
  const Eigen::Vector2f a0[3] = {a[0], a[1], a[2]}, t0[3] = {t[0], t[1], t[2]};
  const Eigen::Vector2f a1[3] = {a[0], a[2], a[3]}, t1[3] = {t[0], t[2], t[3]};
  addFace(layer.geometry, a0, t0, d);
  addFace(layer.geometry, a1, t1, d);
  return layer;
}

inline void append(LayerGeometry& g, const LayerGeometry& h) {
  g.atlas_xy.insert(g.atlas_xy.end(), h.atlas_xy.begin(), h.atlas_xy.end());
  g.image_xy.insert(g.image_xy.end(), h.image_xy.begin(), h.image_xy.end());
  g.depth.insert(g.depth.end(), h.depth.begin(), h.depth.end());
  g.weight.insert(g.weight.end(), h.weight.begin(), h.weight.end());
  g.face_lod.insert(g.face_lod.end(), h.face_lod.begin(), h.face_lod.end());
  g.face_slack.insert(g.face_slack.end(), h.face_slack.begin(), h.face_slack.end());
}

/// `count` random overlapping triangles in a w x h atlas with random image positions, depths,
/// levels of detail and slacks: a stress scene for determinism and backend agreement.
inline Layer randomTriangles(const MipPyramid& image, int w, int h, int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> ax(-4.0f, w + 4.0f), ay(-4.0f, h + 4.0f);
  std::uniform_real_distribution<float> tx(-10.0f, image.width() + 10.0f), ty(-10.0f, image.height() + 10.0f);
  std::uniform_real_distribution<float> depth(0.0f, 5.0f), lod(-1.0f, 3.0f), slack(0.0f, 0.05f), off(-12, 12);
  Layer layer;
  layer.image = &image;
  layer.dbuffer_width = image.width();
  layer.dbuffer_height = image.height();
  for (int n = 0; n < count; ++n) {
    const Eigen::Vector2f c(ax(rng), ay(rng)), ct(tx(rng), ty(rng));
    Eigen::Vector2f a[3], t[3];
    float d[3];
    for (int k = 0; k < 3; ++k) {
      a[k] = c + Eigen::Vector2f(off(rng), off(rng));
      t[k] = ct + 2.0f * Eigen::Vector2f(off(rng), off(rng));
      d[k] = depth(rng);
    }
    addFace(layer.geometry, a, t, d);
    layer.geometry.face_lod.back() = lod(rng);
    layer.geometry.face_slack.back() = slack(rng);
  }
  return layer;
}

}  // namespace flexi::render::test
