#include "core/render/cpu/cpu_renderer.h"

#include <tbb/blocked_range.h>
#include <tbb/combinable.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <limits>
#include <cmath>
#include <cstring>
#include <functional>
#include <optional>
#include <string>

#include "core/common/huge_pages.h"
#include "core/raster/triangle_raster.h"
#include "core/visibility/dbuffer.h"
#include "core/visibility/local_culling.h"

namespace flexi::render {
namespace {

constexpr int kBandRows = 16;         // atlas rows per parallel task
constexpr int kMaxAtlasSide = 16384;  // beyond any atlas we produce (8192), with margin

Status checkLayer(const Layer& layer, size_t index) {
  const std::string where = "layer " + std::to_string(index) + ": ";
  if (layer.image == nullptr || layer.image->empty()) return invalidArgument(where + "no source image");
  const LayerGeometry& g = layer.geometry;
  const size_t n = g.face_lod.size();
  if (g.atlas_xy.size() != 6 * n || g.image_xy.size() != 6 * n || g.depth.size() != 3 * n ||
      g.face_slack.size() != n || (!g.weight.empty() && g.weight.size() != 3 * n))
    return invalidArgument(where + "stream lengths do not match the face count " + std::to_string(n));
  if (layer.usesFacing() && (g.normal.size() != 9 * n || g.toward.size() != 9 * n))
    return invalidArgument(where + "local culling or view weights need 9 normal and 9 toward values per face");
  if (layer.usesFacing() && !(layer.cull_cos >= -1.0f && layer.cull_cos < 1.0f))
    return invalidArgument(where + "cull_cos must be in [-1, 1), got " + std::to_string(layer.cull_cos));
  if (layer.use_dbuffer && (layer.dbuffer_width <= 0 || layer.dbuffer_height <= 0))
    return invalidArgument(where + "D-Buffer size must be positive, got " + std::to_string(layer.dbuffer_width) +
                           "x" + std::to_string(layer.dbuffer_height));
  return Status::ok();
}

Eigen::Vector2d dbufferScale(const Layer& layer) {
  return {double(layer.dbuffer_width) / layer.image->width(), double(layer.dbuffer_height) / layer.image->height()};
}

Eigen::Vector2d atlasCorner(const LayerGeometry& g, int64_t f, int k) {
  return {g.atlas_xy[6 * f + 2 * k], g.atlas_xy[6 * f + 2 * k + 1]};
}

// Faces of one layer binned into atlas row bands (CSR), face order kept within a band.
struct Bins {
  std::vector<int64_t> start;  // bands + 1
  std::vector<int32_t> faces;
};

// True when every point of face f lies outside the image [0, w) x [0, h): its three corners are
// beyond one of the rectangle's sides, and a texel's image point is a convex combination of them,
// so the visibility rule would reject each of its texels.
bool outsideImage(const LayerGeometry& g, int64_t f, float w, float h) {
  const float* t = &g.image_xy[6 * f];
  return (t[0] < 0.0f && t[2] < 0.0f && t[4] < 0.0f) || (t[1] < 0.0f && t[3] < 0.0f && t[5] < 0.0f) ||
         (t[0] >= w && t[2] >= w && t[4] >= w) || (t[1] >= h && t[3] >= h && t[5] >= h);
}

// True when local culling rejects every texel of face f: each corner's normal is at 90 degrees or
// more from each corner's direction toward the camera. A texel's n and u are convex combinations
// of the corners', so n . u = sum_ij b_i b_j (n_i . u_j) <= 0, c <= 0 (up to float rounding,
// ~1e-6), and c > cull_cos fails for any cull_cos >= kFacingMargin. About half the faces of a
// closed object: they used to be rasterized texel by texel only to be rejected.
constexpr float kFacingMargin = 1e-3f;
bool facesAway(const LayerGeometry& g, int64_t f) {
  const float* n = &g.normal[9 * f];
  const float* u = &g.toward[9 * f];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (n[3 * i] * u[3 * j] + n[3 * i + 1] * u[3 * j + 1] + n[3 * i + 2] * u[3 * j + 2] > 0.0f) return false;
  return true;
}

// Faces that can paint a texel, binned: those mapped entirely outside the image, and with local
// culling those facing away at all three corners, are left out (the same texels either way).
Bins binAtlasRows(const Layer& layer, int height, int bands, const Eigen::Vector2d& image_size) {
  const LayerGeometry& g = layer.geometry;
  const int64_t nf = g.numFaces();
  const float iw = float(image_size.x()), ih = float(image_size.y());
  const bool cull_away = layer.local_cull && layer.cull_cos >= kFacingMargin;
  std::vector<int> first(static_cast<size_t>(nf)), last(static_cast<size_t>(nf));
  Bins bins;
  bins.start.assign(static_cast<size_t>(bands) + 1, 0);
  for (int64_t f = 0; f < nf; ++f) {
    if (outsideImage(g, f, iw, ih) || (cull_away && facesAway(g, f))) {
      first[f] = 1, last[f] = 0;
      continue;
    }
    triangleRowRange(atlasCorner(g, f, 0), atlasCorner(g, f, 1), atlasCorner(g, f, 2), height, first[f], last[f]);
    if (first[f] > last[f]) continue;
    for (int b = first[f] / kBandRows; b <= last[f] / kBandRows; ++b) ++bins.start[b + 1];
  }
  for (int b = 0; b < bands; ++b) bins.start[b + 1] += bins.start[b];
  bins.faces.resize(static_cast<size_t>(bins.start[bands]));
  std::vector<int64_t> fill(bins.start.begin(), bins.start.end() - 1);
  for (int64_t f = 0; f < nf; ++f) {
    if (first[f] > last[f]) continue;
    for (int b = first[f] / kBandRows; b <= last[f] / kBandRows; ++b) bins.faces[fill[b]++] = static_cast<int32_t>(f);
  }
  return bins;
}

// What a layer's D-Buffer pass left for pass 2.
struct LayerState {
  const MipPyramid* image = nullptr;
  Eigen::Vector2d image_size{0, 0};
  Eigen::Vector2d scale{1, 1};  // D-Buffer pixels per image pixel
  bool has_dbuffer = false;
  DBuffer dbuffer;
};

class CpuRenderer final : public Renderer {
 public:
  explicit CpuRenderer(int threads) : arena_(threads > 0 ? threads : tbb::task_arena::automatic) {}

  std::string name() const override { return "cpu"; }

  Status buildDBuffers(std::span<const Layer> layers) override {
    num_layers_ = 0;
    for (size_t l = 0; l < layers.size(); ++l) FLEXI_RETURN_IF_ERROR(checkLayer(layers[l], l));
    // Layer states (and their D-Buffer storage) are kept between frames: no reallocation.
    if (state_.size() < layers.size()) state_.resize(layers.size());
    for (size_t l = 0; l < layers.size(); ++l) {
      const Layer& layer = layers[l];
      LayerState& s = state_[l];
      s.image = layer.image;
      s.image_size = {layer.image->width(), layer.image->height()};
      s.scale = {1, 1};
      s.has_dbuffer = false;
      if (!layer.use_dbuffer) continue;
      s.scale = dbufferScale(layer);
      Status st;
      arena_.execute(
          [&] { st = s.dbuffer.rebuild({layer.geometry.image_xy, layer.geometry.depth, layer.geometry.face_slack}, s.scale, layer.dbuffer_width, layer.dbuffer_height); });
      FLEXI_RETURN_IF_ERROR(st);
      s.has_dbuffer = true;
    }
    num_layers_ = layers.size();
    return Status::ok();
  }

  Expected<std::vector<uint8_t>> visible(int layer, std::span<const float> image_xy,
                                         std::span<const float> depth) override {
    if (layer < 0 || static_cast<size_t>(layer) >= num_layers_)
      return invalidArgument("visible: layer " + std::to_string(layer) + " has had no D-Buffer pass");
    if (image_xy.size() != 2 * depth.size()) return invalidArgument("visible: image_xy must hold 2 values per depth");
    const LayerState& s = state_[static_cast<size_t>(layer)];
    std::vector<uint8_t> out(depth.size());
    arena_.execute([&] {
      tbb::parallel_for(tbb::blocked_range<size_t>(0, depth.size(), 4096), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t k = r.begin(); k < r.end(); ++k) out[k] = test(s, image_xy[2 * k], image_xy[2 * k + 1], depth[k]);
      });
    });
    return out;
  }

  Expected<PaintResult> paint(const AtlasTarget& target, std::span<const Layer> layers) override;

 private:
  // renderer.h's visibility rule for a point of a layer.
  static bool test(const LayerState& s, float x, float y, float f) {
    if (!(x >= 0.0f && y >= 0.0f && x < s.image_size.x() && y < s.image_size.y())) return false;
    if (!s.has_dbuffer) return true;
    return s.dbuffer.visible({float(x * s.scale.x()), float(y * s.scale.y())}, f);
  }

  tbb::task_arena arena_;
  std::vector<LayerState> state_;  // the first num_layers_ belong to the last buildDBuffers
  // Per thread: accumulators of one atlas band, 5 floats per texel (C.rgb, W, A); kept between
  // frames (a fresh 160 KB per thread and frame was an mmap and its page faults).
  tbb::enumerable_thread_specific<std::vector<float>> scratch_;
  size_t num_layers_ = 0;
};

Expected<PaintResult> CpuRenderer::paint(const AtlasTarget& target, std::span<const Layer> layers) {
  const int W = target.width, H = target.height;
  if (W <= 0 || H <= 0 || W > kMaxAtlasSide || H > kMaxAtlasSide)
    return invalidArgument("atlas size must be 1.." + std::to_string(kMaxAtlasSide) + " per side, got " +
                           std::to_string(W) + "x" + std::to_string(H));
  const size_t n = static_cast<size_t>(W) * H;
  if (target.base && (target.base->width != W || target.base->height != H))
    return invalidArgument("base image is " + std::to_string(target.base->width) + "x" +
                           std::to_string(target.base->height) + ", the atlas " + std::to_string(W) + "x" +
                           std::to_string(H));
  if (target.dilation && !target.dilation->empty() && target.dilation->size() != n)
    return invalidArgument("dilation map has " + std::to_string(target.dilation->size()) + " entries, the atlas " +
                           std::to_string(n) + " texels");
  // The entries themselves are checked by the dilation pass below, which reads each one anyway
  // (a separate serial pass over a 1024² map cost a millisecond per frame).
  if (layers.size() != num_layers_)
    return failedPrecondition("paint: " + std::to_string(layers.size()) + " layers but the D-Buffer pass saw " +
                              std::to_string(num_layers_));
  for (size_t l = 0; l < layers.size(); ++l) {
    FLEXI_RETURN_IF_ERROR(checkLayer(layers[l], l));
    if (layers[l].image != state_[l].image || layers[l].use_dbuffer != state_[l].has_dbuffer)
      return failedPrecondition("paint: layer " + std::to_string(l) + " differs from the D-Buffer pass");
  }

  PaintResult result;
  result.atlas.width = W;
  result.atlas.height = H;
  allocateTouched(result.atlas.rgba, n * 4);
  const int bands = (H + kBandRows - 1) / kBandRows;
  std::vector<Bins> bins(layers.size());
  tbb::combinable<int64_t> painted([] { return int64_t{0}; });
  constexpr size_t kNoBadEntry = std::numeric_limits<size_t>::max();
  std::atomic<size_t> bad_entry{kNoBadEntry};  // the first invalid dilation entry, if any
  // What the composite below gives a texel with A = 0 over the base colour, computed once.
  uint8_t base_color8[4] = {0, 0, 0, 0};
  for (int c = 0; c < 3; ++c) base_color8[c] = encodeSrgb8(target.base_color[c]);

  arena_.execute([&] {
    tbb::parallel_for(size_t{0}, layers.size(), [&](size_t l) { bins[l] = binAtlasRows(layers[l], H, bands, state_[l].image_size); });
    tbb::parallel_for(tbb::blocked_range<int>(0, bands), [&](const tbb::blocked_range<int>& r) {
      std::vector<float>& acc = scratch_.local();
      acc.resize(static_cast<size_t>(W) * kBandRows * 5);
      for (int band = r.begin(); band < r.end(); ++band) {
        const int row_begin = band * kBandRows, row_end = std::min(H, row_begin + kBandRows);
        std::fill(acc.begin(), acc.begin() + static_cast<size_t>(W) * (row_end - row_begin) * 5, 0.0f);
        for (size_t l = 0; l < layers.size(); ++l) {
          const LayerGeometry& g = layers[l].geometry;
          const LayerState& s = state_[l];
          const MipPyramid& image = *s.image;
          const bool weighted = !g.weight.empty();
          const bool facing = layers[l].usesFacing(), cull = layers[l].local_cull, view = layers[l].view_weight;
          const float cull_cos = layers[l].cull_cos;
          for (int64_t idx = bins[l].start[band]; idx < bins[l].start[band + 1]; ++idx) {
            const int64_t f = bins[l].faces[idx];
            const float* t = &g.image_xy[6 * f];
            const float* d = &g.depth[3 * f];
            const float* w = weighted ? &g.weight[3 * f] : nullptr;
            const float lod = g.face_lod[f];
            const float* nc = facing ? &g.normal[9 * f] : nullptr;
            const float* uc = facing ? &g.toward[9 * f] : nullptr;
            rasterizeTriangleRows(
                atlasCorner(g, f, 0), atlasCorner(g, f, 1), atlasCorner(g, f, 2), W, row_begin, row_end,
                [&](int i, int j, const Eigen::Vector3d& b) {
                  const float b0 = float(b[0]), b1 = float(b[1]), b2 = float(b[2]);
                  const float x = b0 * t[0] + b1 * t[2] + b2 * t[4];
                  const float y = b0 * t[1] + b1 * t[3] + b2 * t[5];
                  const float fv = b0 * d[0] + b1 * d[1] + b2 * d[2];
                  // The facing test first: it is a few flops on the face's own data, the
                  // D-Buffer test reads 3x3 pixels anywhere in the buffer, and a texel needs
                  // both, so the cheap one rejects the texels facing away (about half of a
                  // closed object) before the costly one runs. Same texels either way.
                  float c = 1.0f;
                  if (facing) {
                    float n[3], u[3];
                    for (int k = 0; k < 3; ++k) {
                      n[k] = b0 * nc[k] + b1 * nc[3 + k] + b2 * nc[6 + k];
                      u[k] = b0 * uc[k] + b1 * uc[3 + k] + b2 * uc[6 + k];
                    }
                    c = facingCos(n, u);
                    if (cull && !(c > cull_cos)) return;
                  }
                  if (!test(s, x, y, fv)) return;
                  float wv = w ? b0 * w[0] + b1 * w[1] + b2 * w[2] : 1.0f;
                  if (view) wv *= facingWeight(c, cull_cos);
                  const Eigen::Vector4f p = image.sample(x, y, lod);
                  float* a = &acc[(static_cast<size_t>(j - row_begin) * W + i) * 5];
                  a[0] += wv * p[0];
                  a[1] += wv * p[1];
                  a[2] += wv * p[2];
                  a[3] += wv * p[3];
                  a[4] = std::max(a[4], p[3]);
                });
          }
        }
        // Composite the band.
        int64_t count = 0;
        for (int j = row_begin; j < row_end; ++j) {
          for (int i = 0; i < W; ++i) {
            const float* a = &acc[(static_cast<size_t>(j - row_begin) * W + i) * 5];
            const size_t k = static_cast<size_t>(j) * W + i;
            if (!target.base && !(a[4] > 0.0f)) {  // unpainted over the base colour: A = 0
              std::memcpy(&result.atlas.rgba[4 * k], base_color8, 4);
              continue;
            }
            float base[3];
            if (target.base) {
              const uint16_t* px = target.base->rgba.data() + 4 * k;
              for (int c = 0; c < 3; ++c) base[c] = px[c] * (1.0f / 65535.0f);
            } else {
              for (int c = 0; c < 3; ++c) base[c] = target.base_color[c];
            }
            const float A = a[4];
            const float inv = a[3] > 0.0f ? 1.0f / a[3] : 0.0f;
            uint8_t* out = &result.atlas.rgba[4 * k];
            for (int c = 0; c < 3; ++c) out[c] = encodeSrgb8(A * (a[c] * inv) + (1.0f - A) * base[c]);
            out[3] = quantize8(A);
            count += A > 0.0f;
          }
        }
        painted.local() += count;
      }
    });
    if (target.dilation && !target.dilation->empty()) {
      const std::vector<int32_t>& src = *target.dilation;
      uint8_t* px = result.atlas.rgba.data();
      tbb::parallel_for(tbb::blocked_range<size_t>(0, n, 1 << 14), [&](const tbb::blocked_range<size_t>& r) {
        for (size_t k = r.begin(); k < r.end(); ++k) {
          const int32_t s = src[k];
          if (s == -1 || static_cast<size_t>(s) == k) continue;
          // Only a texel index whose own entry is itself or -1 (so the copy is order-independent).
          if (s < -1 || static_cast<size_t>(s) >= n || (src[s] != s && src[s] != -1)) {
            size_t seen = bad_entry.load();
            while (k < seen && !bad_entry.compare_exchange_weak(seen, k)) {
            }
            continue;
          }
          std::memcpy(px + 4 * k, px + 4 * static_cast<size_t>(s), 4);
        }
      });
    }
  });
  if (const size_t k = bad_entry.load(); k != kNoBadEntry)
    return invalidArgument("dilation map entry " + std::to_string(k) + " = " + std::to_string((*target.dilation)[k]) +
                           " is not a texel index, -1, or a texel that is not itself dilated");
  result.painted_texels = painted.combine(std::plus<int64_t>());
  return result;
}

}  // namespace

std::unique_ptr<Renderer> createCpuRenderer(int threads) { return std::make_unique<CpuRenderer>(threads); }

}  // namespace flexi::render
