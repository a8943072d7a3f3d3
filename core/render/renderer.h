#pragma once
// The render interface both backends implement (paper §5: the D-Buffer's two passes and the
// painting of the atlas), so that the painting pipeline (core/paint) never knows which one runs:
//   - core/render/cpu: the multithreaded reference rasterizer (always available);
//   - core/render/egl: OpenGL 4.5 core through EGL (surfaceless Mesa, or a GPU device), both
//     passes as shaders.
//
// A frame is: buildDBuffers(layers) → optionally visible(...) queries (for feathering) →
// paint(target, layers). Everything a backend needs arrives as flat per-corner streams computed
// once on the CPU per face (no per-texel CPU work on the GPU path), and every formula below is
// implemented identically by both backends, so they agree texel for texel up to float rounding
// and rasterization ties.
//
// Coordinates. Atlas texel (i, j) covers [i, i+1) x [j, j+1) (x right, y down from the top row)
// and is produced by a triangle when its centre (i + 0.5, j + 0.5) is inside (top-left rule).
// Image positions are source-image pixels with the same conventions. The D-Buffer of a layer is
// dbuffer_width x dbuffer_height pixels covering the whole image: D-Buffer position =
// image position * (dbuffer_width / image width, dbuffer_height / image height).
//
// Pass 1 (D-Buffer): each face is rasterized at its corners' D-Buffer positions with depth F
// (linear interpolation at pixel centres); the least F wins, ties go to the lower face index. The
// buffer keeps, per pixel, the winner's F (as float) and its face_slack.
//
// Pass 2 (painting): each face is rasterized at its atlas positions. At a texel with barycentric
// coordinates b: t = Σ b_k image_xy_k, f = Σ b_k depth_k, w = Σ b_k weight_k. The texel is
// visible for the layer when t lies inside the image (0 <= t < size) and, if use_dbuffer, at the
// D-Buffer pixel c containing t's D-Buffer position: B(c) is finite and
//     f <= B(c) + max(face_slack over the 3x3 pixels around c) + 1e-6 * max(1, |B(c)|).
// Local culling and view-angle weights (core/visibility/local_culling.h): when the layer has
// local_cull or view_weight, n = Σ b_k normal_k and u = Σ b_k toward_k give the facing cosine
// c = facingCos(n, u); with local_cull a texel is visible only when also c > cull_cos, and with
// view_weight its w is multiplied by facingWeight(c, cull_cos).
// A visible texel samples P = MipPyramid::sample(t.x, t.y, face_lod) (premultiplied linear
// RGBA). Over all layers, with v = 1 for visible texels, 0 otherwise:
//     C = Σ v w P.rgb,   W = Σ v w P.a,   A = max v P.a.
// Composite (straight colour S = C / W when W > 0): out.rgb = A S + (1 - A) base.rgb, out.a = A,
// where base is the target's base image at the texel, or its base_color. Then texels whose
// dilation entry is another texel take that texel's composite (gutter dilation). Finally
// out.rgb is encoded to sRGB (linearToSrgb) and every channel quantized with quantize8.

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/image/image.h"
#include "core/image/mip_pyramid.h"

namespace flexi::render {

/// One sticker's geometry as non-indexed streams, face after face (3 corners per face).
struct LayerGeometry {
  std::vector<float> atlas_xy;    // 6 per face: corner positions in atlas texels
  std::vector<float> image_xy;    // 6 per face: T at the corners, source-image pixels
  std::vector<float> depth;       // 3 per face: F at the corners (finite)
  std::vector<float> weight;      // 3 per face: feathering weight at the corners (> 0); all 1 by default
  std::vector<float> face_lod;    // 1 per face: mip level of the atlas → image footprint
  std::vector<float> face_slack;  // 1 per face: |∇F| · √2/2 in D-Buffer pixels (pass 1 tolerance)
  std::vector<float> normal;      // 9 per face: vertex normal at the corners (local_cull / view_weight only)
  std::vector<float> toward;      // 9 per face: direction to the local camera at the corners (likewise)

  int64_t numFaces() const { return static_cast<int64_t>(face_lod.size()); }
};

/// One sticker: its source image and geometry.
struct Layer {
  const MipPyramid* image = nullptr;  // the source photo (must outlive the frame)
  int dbuffer_width = 0, dbuffer_height = 0;
  bool use_dbuffer = true;            // false: every texel mapped inside the image is visible (paper Fig. 7e)
  bool local_cull = false;            // also require facing cosine c > cull_cos (needs normal, toward)
  bool view_weight = false;           // multiply w by facingWeight(c, cull_cos) (needs normal, toward)
  float cull_cos = 0.1f;              // grazing threshold of both, in [-1, 1)
  LayerGeometry geometry;

  bool usesFacing() const { return local_cull || view_weight; }
};

/// The atlas being painted.
struct AtlasTarget {
  int width = 0, height = 0;
  const LinearImage* base = nullptr;  // width x height base colour (e.g. the input texture; its premultiplied rgb is used), or null
  Eigen::Vector4f base_color{0.5f, 0.5f, 0.5f, 1.0f};  // linear straight RGBA where base is null
  /// width * height entries: the texel whose composite texel k takes (k itself, or another texel
  /// for gutter texels dilated from their chart), or -1 to keep k's own. A source texel is never
  /// itself dilated (its entry is itself or -1), so the copy is order-independent. Null or
  /// empty: no dilation.
  const std::vector<int32_t>* dilation = nullptr;
};

struct PaintResult {
  Image8 atlas;                 // sRGB RGBA8, alpha = sticker coverage A
  int64_t painted_texels = 0;   // texels with A > 0 (before dilation)
};

class Renderer {
 public:
  virtual ~Renderer() = default;
  /// "cpu", or "egl" followed by the GL renderer string, e.g. "egl (llvmpipe (LLVM 15.0.6, 256 bits))".
  virtual std::string name() const = 0;

  /// Pass 1 for every layer (layers without use_dbuffer may be skipped). The buffers stay until
  /// the next call. Errors: bad sizes, stream lengths that do not match.
  virtual Status buildDBuffers(std::span<const Layer> layers) = 0;
  /// For each point (image_xy: 2 per point, depth: 1 per point) whether it is visible in layer
  /// `layer` by exactly the pass 2 rule (inside the image, and the D-Buffer test when the layer
  /// uses one). Used for per-vertex coverage (feathering). Requires buildDBuffers on the same
  /// layers.
  virtual Expected<std::vector<uint8_t>> visible(int layer, std::span<const float> image_xy,
                                                 std::span<const float> depth) = 0;
  /// Pass 2 for every layer, composite, dilation, readback. Requires buildDBuffers on the same
  /// layers (same geometry; weights may have changed since).
  virtual Expected<PaintResult> paint(const AtlasTarget& target, std::span<const Layer> layers) = 0;
};

enum class RendererKind { kAuto, kEgl, kCpu };
const char* toString(RendererKind kind);
Expected<RendererKind> parseRendererKind(const std::string& text);

struct RendererOptions {
  RendererKind kind = RendererKind::kAuto;  // auto: EGL on a GPU when one can be used, else CPU
  int threads = 0;                          // CPU backend: 0 = all hardware threads
};

/// Creates a renderer. kEgl takes any EGL context, a software rasterizer (Mesa llvmpipe)
/// included, and fails with a message when none can be made. kAuto takes EGL only on a GPU
/// (EGL_EXT_platform_device or a hardware surfaceless display) and otherwise the CPU backend:
/// on a machine without a GPU the CPU backend is the faster of the two (bench/paint_bench:
/// llvmpipe takes 2 to 3 times as long) and paints the same texels. name() says which one runs;
/// `note`, when given, receives why auto chose the CPU backend (empty otherwise).
/// The EGL backend is a shared library of its own (lib/flexistickers/libflexi_render_egl.so,
/// core/render/egl/egl_backend.h), opened by the first call that is not kCpu: kCpu never maps EGL
/// or GL. When it cannot be loaded, kEgl fails with kUnimplemented ("no EGL backend: ...") and
/// kAuto takes the CPU backend and says why in `note`.
Expected<std::unique_ptr<Renderer>> createRenderer(const RendererOptions& options = {}, std::string* note = nullptr);

}  // namespace flexi::render
