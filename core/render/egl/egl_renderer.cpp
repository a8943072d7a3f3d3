#include "core/render/egl/egl_renderer.h"

#include "core/common/huge_pages.h"


#include <algorithm>
#include <array>
#include <bit>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <string_view>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "core/render/egl/egl_context.h"
#include "core/render/egl/egl_shaders.h"
#include "core/render/egl/gl_util.h"

namespace flexi::render {
namespace {

using egl::Buffer;
using egl::EglContext;
using egl::Framebuffer;
using egl::Program;
using egl::Renderbuffer;
using egl::Texture;
using egl::VertexArray;
namespace sh = egl::shaders;

// What the driver allows; checked before anything is allocated.
struct Limits {
  int max_side = 0;            // textures, renderbuffers, framebuffers and viewports, per side
  int64_t max_ssbo_bytes = 0;  // one shader storage buffer binding
  int64_t max_groups_x = 0;    // compute work groups per dispatch along x
};

// steps[q], q = 1..255: the least float v with quantize(v) >= q, for a quantize that is a
// non-decreasing step function on [0, 1] with quantize(0) = 0 and quantize(1) = 255; steps[0] =
// -inf and steps[256] = +inf close the table. Positive floats order like their bit patterns, so a
// bisection on the bits finds each step exactly.
template <class Quantize>
std::array<float, 257> quantizationSteps(Quantize quantize) {
  std::array<float, 257> steps{};
  steps[0] = -std::numeric_limits<float>::infinity();
  steps[256] = std::numeric_limits<float>::infinity();
  const uint32_t one = std::bit_cast<uint32_t>(1.0f);
  for (int q = 1; q < 256; ++q) {
    uint32_t lo = 0, hi = one;  // quantize(lo) < q <= quantize(hi)
    while (hi - lo > 1) {
      const uint32_t mid = lo + (hi - lo) / 2;
      (quantize(std::bit_cast<float>(mid)) >= q ? hi : lo) = mid;
    }
    steps[q] = std::bit_cast<float>(hi);
  }
  return steps;
}

std::string sizeText(int w, int h) { return std::to_string(w) + "x" + std::to_string(h); }

Status checkSide(const std::string& what, int w, int h, const Limits& limits) {
  if (w <= 0 || h <= 0 || w > limits.max_side || h > limits.max_side)
    return invalidArgument(what + " must be 1.." + std::to_string(limits.max_side) +
                           " per side on this GL device, got " + sizeText(w, h));
  return Status::ok();
}

Status checkLayer(const Layer& layer, size_t index, const Limits& limits) {
  const std::string where = "layer " + std::to_string(index) + ": ";
  if (layer.image == nullptr || layer.image->empty()) return invalidArgument(where + "no source image");
  FLEXI_RETURN_IF_ERROR(checkSide(where + "source image", layer.image->width(), layer.image->height(), limits));
  const LayerGeometry& g = layer.geometry;
  const size_t n = g.face_lod.size();
  if (g.atlas_xy.size() != 6 * n || g.image_xy.size() != 6 * n || g.depth.size() != 3 * n || g.face_slack.size() != n ||
      (!g.weight.empty() && g.weight.size() != 3 * n))
    return invalidArgument(where + "stream lengths do not match the face count " + std::to_string(n));
  if (3 * n > static_cast<size_t>(INT_MAX) || 24 * static_cast<int64_t>(n) > limits.max_ssbo_bytes)
    return resourceExhausted(where + std::to_string(n) + " faces exceed what one GL draw can read (" +
                             std::to_string(limits.max_ssbo_bytes) + " bytes per stream)");
  if (layer.usesFacing() && (g.normal.size() != 9 * n || g.toward.size() != 9 * n))
    return invalidArgument(where + "local culling or view weights need 9 normal and 9 toward values per face");
  if (layer.usesFacing() && !(layer.cull_cos >= -1.0f && layer.cull_cos < 1.0f))
    return invalidArgument(where + "cull_cos must be in [-1, 1), got " + std::to_string(layer.cull_cos));
  if (layer.usesFacing() && 36 * static_cast<int64_t>(n) > limits.max_ssbo_bytes)
    return resourceExhausted(where + std::to_string(n) + " faces exceed what one GL draw can read (" +
                             std::to_string(limits.max_ssbo_bytes) + " bytes per stream)");
  if (layer.use_dbuffer)
    FLEXI_RETURN_IF_ERROR(checkSide(where + "D-Buffer size", layer.dbuffer_width, layer.dbuffer_height, limits));
  return Status::ok();
}

void upload(Buffer& buffer, const void* data, size_t bytes) {
  if (!buffer) buffer = egl::createBuffer();
  // A new data store each frame (orphaning): the driver never waits for the previous draw.
  glNamedBufferData(buffer.get(), static_cast<GLsizeiptr>(bytes), data, GL_STREAM_DRAW);
}
void upload(Buffer& buffer, const std::vector<float>& v) { upload(buffer, v.data(), v.size() * sizeof(float)); }

// Least and largest finite value (0, 0 when there is none).
std::pair<float, float> finiteRange(const std::vector<float>& v) {
  float lo = std::numeric_limits<float>::infinity(), hi = -lo;
  for (float x : v) {
    if (!std::isfinite(x)) continue;
    lo = std::min(lo, x);
    hi = std::max(hi, x);
  }
  return lo <= hi ? std::pair{lo, hi} : std::pair{0.0f, 0.0f};
}

// The pixels of a w x h buffer that faces with corners at `xy` (x, y pairs, scaled by sx, sy into
// the buffer) can cover, with a one-pixel margin: [x0, x1) x [y0, y1); empty when nothing is finite.
struct Region {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
  bool empty() const { return x0 >= x1 || y0 >= y1; }
  bool contains(const Region& r) const { return r.empty() || (x0 <= r.x0 && y0 <= r.y0 && r.x1 <= x1 && r.y1 <= y1); }
};
Region coverRegion(const std::vector<float>& xy, double sx, double sy, int w, int h) {
  float lo[2] = {std::numeric_limits<float>::infinity(), std::numeric_limits<float>::infinity()};
  float hi[2] = {-lo[0], -lo[1]};
  for (size_t k = 0; k < xy.size(); ++k) {
    const float v = xy[k];
    if (!std::isfinite(v)) continue;
    lo[k & 1] = std::min(lo[k & 1], v);
    hi[k & 1] = std::max(hi[k & 1], v);
  }
  if (!(lo[0] <= hi[0] && lo[1] <= hi[1])) return {};
  auto clampTo = [](double v, int n) { return static_cast<int>(std::clamp(v, 0.0, static_cast<double>(n))); };
  return {clampTo(std::floor(lo[0] * sx) - 1, w), clampTo(std::floor(lo[1] * sy) - 1, h),
          clampTo(std::ceil(hi[0] * sx) + 2, w), clampTo(std::ceil(hi[1] * sy) + 2, h)};
}

// Resizes `v` to n bytes. A large buffer is fresh memory every time (the allocator maps and
// unmaps it), and faulting it in 4 KiB pages costs far more than reading the atlas back (300 ms
// for 64 MiB on our VMs, 20 ms with 2 MiB pages): ask for transparent huge pages before touching.
// Number of 1 bytes in 0/1 flags, eight at a time: the byte lanes of a word add up without carries
// for 255 words, then fold (pairwise into 16-bit lanes, then one multiply) into the total.
int64_t countOnes(const std::vector<uint8_t>& flags) {
  int64_t total = 0;
  size_t k = 0;
  const size_t words = flags.size() / 8;
  while (k < words) {
    const size_t stop = std::min(words, k + 255);
    uint64_t lanes = 0;
    for (; k < stop; ++k) {
      uint64_t w;
      std::memcpy(&w, flags.data() + 8 * k, 8);
      lanes += w;
    }
    const uint64_t pairs = (lanes & 0x00ff00ff00ff00ffull) + ((lanes >> 8) & 0x00ff00ff00ff00ffull);  // 4 x 16 bits
    total += static_cast<int64_t>((pairs * 0x0001000100010001ull) >> 48);
  }
  for (size_t b = 8 * words; b < flags.size(); ++b) total += flags[b];
  return total;
}

// Identifies a caller's base image or dilation map between frames without reading all of it:
// the object's and its buffer's addresses, the size, and a fingerprint of 4097 words spread over
// the content. A replaced image differs in one of these (a new object or buffer, or other content
// at the same addresses); an in-place edit of a few texels may not (see egl_renderer.h).
struct HostKey {
  const void* object = nullptr;
  const void* data = nullptr;
  size_t bytes = 0;
  uint64_t fingerprint = 0;
  bool operator==(const HostKey&) const = default;
};
HostKey hostKey(const void* object, const void* data, size_t bytes) {
  HostKey key{object, data, bytes, 0};
  const size_t words = bytes / 8;
  const auto* p = static_cast<const unsigned char*>(data);
  uint64_t h = 0x9e3779b97f4a7c15ull ^ bytes;
  constexpr size_t kSamples = 4096;
  for (size_t s = 0; s <= kSamples && words > 0; ++s) {
    uint64_t w;
    std::memcpy(&w, p + 8 * (s * (words - 1) / kSamples), 8);
    h = (h ^ w) * 0xff51afd7ed558ccdull;
    h ^= h >> 32;
  }
  key.fingerprint = h;
  return key;
}

// One layer's GL state between buildDBuffers and paint.
struct LayerSlot {
  Buffer atlas_xy, image_xy, depth, weight, face_lod, face_slack, normal, toward;
  Buffer indices;     // pass 2: corner indices, magnified faces first
  Texture threshold;  // R32F, dbuffer size: renderer.h's visibility threshold per D-Buffer pixel
  Framebuffer threshold_fbo;
  int threshold_w = 0, threshold_h = 0;
  Region threshold_written;  // where the threshold may differ from -inf (all of it when new)
  // What buildDBuffers saw (paint and visible require the same layers).
  const MipPyramid* image = nullptr;
  int image_w = 0, image_h = 0;
  int64_t faces = 0;
  bool use_dbuffer = false;
  int dbuffer_w = 0, dbuffer_h = 0;
};

// Every GL object of a renderer; destroyed with the context current.
struct GlState {
  egl::GlErrorLog errors;
  VertexArray vao;  // empty: all streams are pulled from storage buffers
  Program dbuffer, threshold, paint, paint_magnified, composite, visible;
  Texture dummy_float, dummy_uint, dummy_int;  // bound to samplers a pass does not read
  Buffer dummy_buffer;
  // Pass 1 scratch, shared by the layers (only the threshold is kept per layer).
  Texture depth_slack;  // RG32F (F, face_slack of the winner)
  Renderbuffer depth;   // DEPTH_COMPONENT32F
  Framebuffer pass1_fbo;
  int scratch_w = 0, scratch_h = 0;
  // Atlas targets.
  Texture accum_cw, accum_a;  // RGBA32F (C.rgb, W), R32F A
  Texture out, painted;       // RGBA8UI the atlas, R8UI 1 where A > 0 before dilation
  Framebuffer accum_fbo, out_fbo;
  std::vector<uint8_t> painted_flags;  // readback of `painted`
  std::vector<uint32_t> indices;       // pass 2 index scratch
  int atlas_w = 0, atlas_h = 0;
  Texture base, dilation;  // RGBA16UI, R32I; atlas size
  int base_w = 0, base_h = 0, dilation_w = 0, dilation_h = 0;
  HostKey base_key, dilation_key;                // what `base` and `dilation` hold (dilation_key: validated too)
  std::unordered_map<uint64_t, Texture> photos;  // by MipPyramid::id()
  std::vector<LayerSlot> slots;
  bool built = false;
  Buffer query_points, query_depth, query_result;

  // Drops every cached data object (after a GL error); programs and dummies stay.
  void dropCaches() {
    depth_slack.reset();
    depth.reset();
    pass1_fbo.reset();
    scratch_w = scratch_h = 0;
    accum_cw.reset();
    accum_a.reset();
    out.reset();
    painted.reset();
    painted_flags = {};
    accum_fbo.reset();
    out_fbo.reset();
    atlas_w = atlas_h = 0;
    base.reset();
    dilation.reset();
    base_w = base_h = dilation_w = dilation_h = 0;
    base_key = dilation_key = {};
    photos.clear();
    slots.clear();
    built = false;
    query_points.reset();
    query_depth.reset();
    query_result.reset();
  }
};

class EglRenderer final : public Renderer {
 public:
  EglRenderer(std::unique_ptr<EglContext> context, bool allow_software)
      : context_(std::move(context)), allow_software_(allow_software) {}
  ~EglRenderer() override {
    EglContext::ScopedCurrent current(*context_);
    if (gl_ && current.status().isOk()) glDebugMessageCallback(nullptr, nullptr);  // the log dies first
    gl_.reset();
  }

  Status init();
  std::string name() const override { return name_; }
  Status buildDBuffers(std::span<const Layer> layers) override;
  Expected<std::vector<uint8_t>> visible(int layer, std::span<const float> image_xy,
                                         std::span<const float> depth) override;
  Expected<PaintResult> paint(const AtlasTarget& target, std::span<const Layer> layers) override;

 private:
  Status drawDBuffers(std::span<const Layer> layers);
  Status queryVisible(const LayerSlot& slot, std::span<const float> image_xy, std::span<const float> depth,
                      std::vector<uint8_t>& out);
  Status drawAtlas(const AtlasTarget& target, std::span<const Layer> layers, const HostKey& base_key,
                   const HostKey& dilation_key, PaintResult& result);
  Expected<GLuint> photoTexture(const MipPyramid& image);
  Status ensureScratch(int w, int h);
  Status ensureAtlas(int w, int h);
  void setVisibility(GLuint program, const LayerSlot& slot);
  // Turns pending GL errors into the call's Status; on any failure drops the caches.
  Status finish(Status status, const std::string& what);

  std::unique_ptr<EglContext> context_;
  bool allow_software_ = true;
  std::unique_ptr<GlState> gl_;
  std::string name_;
  Limits limits_;
};

Status EglRenderer::init() {
  EglContext::ScopedCurrent current(*context_);
  FLEXI_RETURN_IF_ERROR(current.status());
  GLint major = 0, minor = 0, profile = 0;
  glGetIntegerv(GL_MAJOR_VERSION, &major);
  glGetIntegerv(GL_MINOR_VERSION, &minor);
  glGetIntegerv(GL_CONTEXT_PROFILE_MASK, &profile);
  if (major < 4 || (major == 4 && minor < 5) || !(profile & GL_CONTEXT_CORE_PROFILE_BIT))
    return unimplemented("the EGL context is OpenGL " + std::to_string(major) + "." + std::to_string(minor) +
                         ", not 4.5 core");
  const auto* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  name_ = std::string("egl (") + (renderer ? renderer : "unknown") + ")";
  if (!allow_software_) {
    // EGL could not tell (no EGL_MESA_query_driver): Mesa's software renderers say so here.
    const std::string_view r(renderer ? renderer : "");
    if (r.starts_with("llvmpipe") || r.starts_with("softpipe") || r.find("software") != std::string_view::npos)
      return unimplemented("the EGL context renders with " + std::string(r) + ", a software rasterizer");
  }

  GLint tex = 0, rb = 0, fbw = 0, fbh = 0, viewport[2] = {0, 0}, groups = 0;
  GLint64 ssbo = 0;
  glGetIntegerv(GL_MAX_TEXTURE_SIZE, &tex);
  glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &rb);
  glGetIntegerv(GL_MAX_FRAMEBUFFER_WIDTH, &fbw);
  glGetIntegerv(GL_MAX_FRAMEBUFFER_HEIGHT, &fbh);
  glGetIntegerv(GL_MAX_VIEWPORT_DIMS, viewport);
  glGetInteger64v(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &ssbo);
  glGetIntegeri_v(GL_MAX_COMPUTE_WORK_GROUP_COUNT, 0, &groups);
  limits_.max_side = std::min({tex, rb, fbw, fbh, viewport[0], viewport[1]});
  limits_.max_ssbo_bytes = ssbo;
  limits_.max_groups_x = groups;

  gl_ = std::make_unique<GlState>();
  GlState& g = *gl_;
  g.errors.install();
  auto link = [](Program& program, std::initializer_list<std::pair<GLenum, std::string>> stages) -> Status {
    FLEXI_ASSIGN_OR_RETURN(program, egl::linkProgram(stages));
    return Status::ok();
  };
  FLEXI_RETURN_IF_ERROR(
      link(g.dbuffer, {{GL_VERTEX_SHADER, sh::dbufferVertex()}, {GL_FRAGMENT_SHADER, sh::dbufferFragment()}}));
  FLEXI_RETURN_IF_ERROR(
      link(g.threshold, {{GL_VERTEX_SHADER, sh::fullscreenVertex()}, {GL_FRAGMENT_SHADER, sh::thresholdFragment()}}));
  FLEXI_RETURN_IF_ERROR(
      link(g.paint, {{GL_VERTEX_SHADER, sh::paintVertex()}, {GL_FRAGMENT_SHADER, sh::paintFragment(false)}}));
  FLEXI_RETURN_IF_ERROR(
      link(g.paint_magnified, {{GL_VERTEX_SHADER, sh::paintVertex()}, {GL_FRAGMENT_SHADER, sh::paintFragment(true)}}));
  FLEXI_RETURN_IF_ERROR(
      link(g.composite, {{GL_VERTEX_SHADER, sh::fullscreenVertex()}, {GL_FRAGMENT_SHADER, sh::compositeFragment()}}));
  FLEXI_RETURN_IF_ERROR(link(g.visible, {{GL_COMPUTE_SHADER, sh::visibleCompute()}}));

  const std::array<float, 257> srgb = quantizationSteps([](float v) { return int{quantize8(linearToSrgb(v))}; });
  const std::array<float, 257> unorm = quantizationSteps([](float v) { return int{quantize8(v)}; });
  glProgramUniform1fv(g.composite.get(), sh::kCoSrgbSteps, 257, srgb.data());
  glProgramUniform1fv(g.composite.get(), sh::kCoUnormSteps, 257, unorm.data());
  glProgramUniform1f(g.composite.get(), sh::kCoUnit16, 1.0f / 65535.0f);

  GLuint id = 0;
  glCreateVertexArrays(1, &id);
  g.vao.reset(id);
  glBindVertexArray(g.vao.get());
  g.dummy_float = egl::createTexture2D(GL_R32F, 1, 1);
  g.dummy_uint = egl::createTexture2D(GL_RGBA16UI, 1, 1);
  g.dummy_int = egl::createTexture2D(GL_R32I, 1, 1);
  g.dummy_buffer = egl::createBuffer();
  glNamedBufferData(g.dummy_buffer.get(), 16, nullptr, GL_STATIC_DRAW);

  // Fixed state: depth written unchanged from clip z (no [-1, 1] remap, which would lose half the
  // float depth precision), never clipped by it; no dithering of the integer result.
  glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE);
  glEnable(GL_DEPTH_CLAMP);
  glDisable(GL_DITHER);
  glDisable(GL_CULL_FACE);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 4);
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  return g.errors.check("creating the EGL renderer's GL resources");
}

Status EglRenderer::finish(Status status, const std::string& what) {
  Status gl = gl_->errors.check(what);
  if (!gl) status = gl;  // the GL error explains a failure better (e.g. out of memory)
  if (!status) gl_->dropCaches();
  return status;
}

Status EglRenderer::ensureScratch(int w, int h) {
  GlState& g = *gl_;
  if (g.scratch_w >= w && g.scratch_h >= h) return Status::ok();
  const int sw = std::max(w, g.scratch_w), sh = std::max(h, g.scratch_h);
  g.pass1_fbo.reset();
  g.depth_slack = egl::createTexture2D(GL_RG32F, sw, sh);
  g.depth = egl::createRenderbuffer(GL_DEPTH_COMPONENT32F, sw, sh);
  FLEXI_ASSIGN_OR_RETURN(g.pass1_fbo, egl::createFramebuffer({g.depth_slack.get()}, g.depth.get()));
  g.scratch_w = sw;
  g.scratch_h = sh;
  return Status::ok();
}

Status EglRenderer::ensureAtlas(int w, int h) {
  GlState& g = *gl_;
  if (g.atlas_w == w && g.atlas_h == h) return Status::ok();
  g.atlas_w = g.atlas_h = 0;
  g.accum_fbo.reset();
  g.out_fbo.reset();
  g.accum_cw = egl::createTexture2D(GL_RGBA32F, w, h);
  g.accum_a = egl::createTexture2D(GL_R32F, w, h);
  g.out = egl::createTexture2D(GL_RGBA8UI, w, h);
  g.painted = egl::createTexture2D(GL_R8UI, w, h);
  FLEXI_ASSIGN_OR_RETURN(g.accum_fbo, egl::createFramebuffer({g.accum_cw.get(), g.accum_a.get()}));
  FLEXI_ASSIGN_OR_RETURN(g.out_fbo, egl::createFramebuffer({g.out.get(), g.painted.get()}));
  g.atlas_w = w;
  g.atlas_h = h;
  return Status::ok();
}

Expected<GLuint> EglRenderer::photoTexture(const MipPyramid& image) {
  GlState& g = *gl_;
  if (auto it = g.photos.find(image.id()); it != g.photos.end()) return it->second.get();
  const int w = image.width(), h = image.height(), levels = image.levels();
  const int full = std::bit_width(static_cast<unsigned>(std::max(w, h)));  // levels down to 1 x 1
  if (levels > full) return invalidArgument("mip pyramid has more levels than its size allows");
  for (int k = 0; k < levels; ++k) {
    const LinearImage& level = image.level(k);
    // The pyramid's own invariant (mip_pyramid.h: the GL level sizes).
    FLEXI_ASSERT(level.width == std::max(1, w >> k) && level.height == std::max(1, h >> k) &&
                     level.rgba.size() == static_cast<size_t>(level.width) * level.height * 4,
                 "mip level " + std::to_string(k) + " does not have the GL level size");
  }
  GLuint id = 0;
  glCreateTextures(GL_TEXTURE_2D, 1, &id);
  Texture texture(id);
  glTextureStorage2D(id, levels, GL_RGBA16, w, h);
  for (int k = 0; k < levels; ++k) {
    const LinearImage& level = image.level(k);
    glTextureSubImage2D(id, k, 0, 0, level.width, level.height, GL_RGBA, GL_UNSIGNED_SHORT, level.rgba.data());
  }
  glTextureParameteri(id, GL_TEXTURE_BASE_LEVEL, 0);
  glTextureParameteri(id, GL_TEXTURE_MAX_LEVEL, levels - 1);
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_LINEAR_MIPMAP_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTextureParameteri(id, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTextureParameteri(id, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  return g.photos.emplace(image.id(), std::move(texture)).first->second.get();
}

void EglRenderer::setVisibility(GLuint program, const LayerSlot& slot) {
  glProgramUniform2f(program, sh::kVisImageSize, static_cast<float>(slot.image_w), static_cast<float>(slot.image_h));
  glProgramUniform2f(program, sh::kVisDbScale, static_cast<float>(double(slot.dbuffer_w) / slot.image_w),
                     static_cast<float>(double(slot.dbuffer_h) / slot.image_h));
  glProgramUniform2f(program, sh::kVisDbSize, static_cast<float>(slot.dbuffer_w), static_cast<float>(slot.dbuffer_h));
  glProgramUniform1i(program, sh::kVisUseDb, slot.use_dbuffer ? 1 : 0);
  glBindTextureUnit(sh::kThresholdUnit, slot.use_dbuffer ? slot.threshold.get() : gl_->dummy_float.get());
}

// ---------------------------------------------------------------------------------------------
// Pass 1

Status EglRenderer::buildDBuffers(std::span<const Layer> layers) {
  if (gl_) gl_->built = false;
  for (size_t l = 0; l < layers.size(); ++l) FLEXI_RETURN_IF_ERROR(checkLayer(layers[l], l, limits_));
  EglContext::ScopedCurrent current(*context_);
  FLEXI_RETURN_IF_ERROR(current.status());
  return finish(drawDBuffers(layers), "building the D-Buffers");
}

Status EglRenderer::drawDBuffers(std::span<const Layer> layers) {
  GlState& g = *gl_;
  g.slots.resize(layers.size());
  int need_w = 0, need_h = 0;
  for (const Layer& layer : layers)
    if (layer.use_dbuffer) {
      need_w = std::max(need_w, layer.dbuffer_width);
      need_h = std::max(need_h, layer.dbuffer_height);
    }
  if (need_w > 0) FLEXI_RETURN_IF_ERROR(ensureScratch(need_w, need_h));

  for (size_t l = 0; l < layers.size(); ++l) {
    const Layer& layer = layers[l];
    const LayerGeometry& geo = layer.geometry;
    LayerSlot& slot = g.slots[l];
    slot.image = layer.image;
    slot.image_w = layer.image->width();
    slot.image_h = layer.image->height();
    slot.faces = geo.numFaces();
    slot.use_dbuffer = layer.use_dbuffer;
    slot.dbuffer_w = layer.use_dbuffer ? layer.dbuffer_width : 0;
    slot.dbuffer_h = layer.use_dbuffer ? layer.dbuffer_height : 0;
    if (!layer.use_dbuffer) continue;
    const int w = layer.dbuffer_width, h = layer.dbuffer_height;
    if (slot.threshold_w != w || slot.threshold_h != h) {
      slot.threshold_fbo.reset();
      slot.threshold = egl::createTexture2D(GL_R32F, w, h);
      slot.threshold_w = slot.threshold_h = 0;
      FLEXI_ASSIGN_OR_RETURN(slot.threshold_fbo, egl::createFramebuffer({slot.threshold.get()}));
      slot.threshold_w = w;
      slot.threshold_h = h;
      slot.threshold_written = {0, 0, w, h};
    }

    // Only the pixels the faces can cover are drawn; the rest of the threshold is -inf (empty).
    Region region = coverRegion(geo.image_xy, double(w) / slot.image_w, double(h) / slot.image_h, w, h);
    if (slot.faces == 0) region = {};
    // The threshold pass rewrites all of the region; outside it the texture must be -inf, which
    // it already is unless an earlier frame wrote there (a clear costs as much as a small pass).
    if (!region.contains(slot.threshold_written)) {
      const float none[4] = {-std::numeric_limits<float>::infinity(), 0.0f, 0.0f, 0.0f};
      glClearNamedFramebufferfv(slot.threshold_fbo.get(), GL_COLOR, 0, none);
    }
    slot.threshold_written = region;
    if (region.empty()) continue;

    // Least F: empty = +inf with slack 0, depth cleared to 1 (every face lies in [0, 0.5]). The
    // clear reaches one pixel past the region, which the threshold's 3x3 neighbourhood reads.
    glEnable(GL_SCISSOR_TEST);
    glScissor(std::max(0, region.x0 - 1), std::max(0, region.y0 - 1), region.x1 - region.x0 + 2,
              region.y1 - region.y0 + 2);
    const float empty[4] = {std::numeric_limits<float>::infinity(), 0.0f, 0.0f, 0.0f};
    const float far = 1.0f;
    glDepthMask(GL_TRUE);
    glClearNamedFramebufferfv(g.pass1_fbo.get(), GL_COLOR, 0, empty);
    glClearNamedFramebufferfv(g.pass1_fbo.get(), GL_DEPTH, 0, &far);
    upload(slot.image_xy, geo.image_xy);
    upload(slot.depth, geo.depth);
    upload(slot.face_slack, geo.face_slack);
    // The depth range is taken once per upload; double keeps a huge range finite.
    const auto [lo, hi] = finiteRange(geo.depth);
    const float depth_scale = hi > lo ? static_cast<float>(0.5 / (double(hi) - double(lo))) : 0.0f;
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, g.pass1_fbo.get());
    glViewport(0, 0, w, h);
    glScissor(region.x0, region.y0, region.x1 - region.x0, region.y1 - region.y0);
    glEnable(GL_DEPTH_TEST);
    glDepthFunc(GL_LESS);
    glUseProgram(g.dbuffer.get());
    glProgramUniform2f(g.dbuffer.get(), sh::kDbNdcScale, 2.0f / slot.image_w, 2.0f / slot.image_h);
    glProgramUniform2f(g.dbuffer.get(), sh::kDbDepthRange, lo, depth_scale);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, slot.image_xy.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, slot.depth.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, slot.face_slack.get());
    glDrawArrays(GL_TRIANGLES, 0, static_cast<GLsizei>(3 * slot.faces));
    glDisable(GL_DEPTH_TEST);

    // The threshold B + 3x3 max slack + epsilon, so that pass 2 and queries need one fetch.
    glBindFramebuffer(GL_DRAW_FRAMEBUFFER, slot.threshold_fbo.get());
    glUseProgram(g.threshold.get());
    glProgramUniform2f(g.threshold.get(), sh::kThInvSize, 1.0f / g.scratch_w, 1.0f / g.scratch_h);
    glBindTextureUnit(0, g.depth_slack.get());
    glDrawArrays(GL_TRIANGLES, 0, 3);
    glDisable(GL_SCISSOR_TEST);
  }
  g.built = true;
  return Status::ok();
}

// ---------------------------------------------------------------------------------------------
// Visibility queries

Expected<std::vector<uint8_t>> EglRenderer::visible(int layer, std::span<const float> image_xy,
                                                    std::span<const float> depth) {
  if (!gl_->built) return failedPrecondition("visible: buildDBuffers has not succeeded");
  if (layer < 0 || static_cast<size_t>(layer) >= gl_->slots.size())
    return invalidArgument("visible: layer " + std::to_string(layer) + " has had no D-Buffer pass");
  if (image_xy.size() != 2 * depth.size()) return invalidArgument("visible: image_xy must hold 2 values per depth");
  std::vector<uint8_t> out;
  if (depth.empty()) return out;
  if (static_cast<int64_t>(image_xy.size_bytes()) > limits_.max_ssbo_bytes || depth.size() > UINT32_MAX / 2)
    return resourceExhausted("visible: " + std::to_string(depth.size()) + " points exceed one GL storage buffer");
  EglContext::ScopedCurrent current(*context_);
  FLEXI_RETURN_IF_ERROR(current.status());
  FLEXI_RETURN_IF_ERROR(
      finish(queryVisible(gl_->slots[static_cast<size_t>(layer)], image_xy, depth, out), "visibility query"));
  return out;
}

Status EglRenderer::queryVisible(const LayerSlot& slot, std::span<const float> image_xy, std::span<const float> depth,
                                 std::vector<uint8_t>& out) {
  GlState& g = *gl_;
  const size_t n = depth.size();
  const size_t words = (n + 3) / 4;
  upload(g.query_points, image_xy.data(), image_xy.size_bytes());
  upload(g.query_depth, depth.data(), depth.size_bytes());
  upload(g.query_result, nullptr, words * 4);
  const GLuint program = g.visible.get();
  glUseProgram(program);
  setVisibility(program, slot);
  glProgramUniform1ui(program, sh::kVqCount, static_cast<GLuint>(n));
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, g.query_points.get());
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, g.query_depth.get());
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, g.query_result.get());
  const int64_t groups = static_cast<int64_t>((words + sh::kVqLocalSize - 1) / sh::kVqLocalSize);
  for (int64_t first = 0; first < groups; first += limits_.max_groups_x) {
    glProgramUniform1ui(program, sh::kVqFirstWord, static_cast<GLuint>(first * sh::kVqLocalSize));
    glDispatchCompute(static_cast<GLuint>(std::min(limits_.max_groups_x, groups - first)), 1, 1);
  }
  glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
  out.resize(words * 4);
  // One byte per point in order: the packed words are little endian, as is every host we run on.
  static_assert(std::endian::native == std::endian::little);
  glGetNamedBufferSubData(g.query_result.get(), 0, static_cast<GLsizeiptr>(words * 4), out.data());
  out.resize(n);
  return Status::ok();
}

// ---------------------------------------------------------------------------------------------
// Pass 2, composite, dilation, readback

Expected<PaintResult> EglRenderer::paint(const AtlasTarget& target, std::span<const Layer> layers) {
  const int W = target.width, H = target.height;
  FLEXI_RETURN_IF_ERROR(checkSide("atlas size", W, H, limits_));
  const size_t n = static_cast<size_t>(W) * H;
  if (target.base && (target.base->width != W || target.base->height != H || target.base->rgba.size() != 4 * n))
    return invalidArgument("base image is " + sizeText(target.base->width, target.base->height) + ", the atlas " +
                           sizeText(W, H));
  HostKey base_key, dilation_key;
  if (target.base) base_key = hostKey(target.base, target.base->rgba.data(), target.base->rgba.size() * 2);
  if (target.dilation && !target.dilation->empty()) {
    const std::vector<int32_t>& d = *target.dilation;
    if (d.size() != n)
      return invalidArgument("dilation map has " + std::to_string(d.size()) + " entries, the atlas " +
                             std::to_string(n) + " texels");
    dilation_key = hostKey(&d, d.data(), d.size() * 4);
    if (!(dilation_key == gl_->dilation_key)) {  // a map already uploaded was valid
      const int32_t texels = static_cast<int32_t>(std::min<size_t>(n, INT32_MAX));
      for (size_t k = 0; k < n; ++k)
        if (d[k] < -1 || d[k] >= texels)
          return invalidArgument("dilation entry " + std::to_string(k) + " is " + std::to_string(d[k]) +
                                 ", not -1 or a texel index");
    }
  }
  GlState& g = *gl_;
  if (!g.built) return failedPrecondition("paint: buildDBuffers has not succeeded");
  if (layers.size() != g.slots.size())
    return failedPrecondition("paint: " + std::to_string(layers.size()) + " layers but the D-Buffer pass saw " +
                              std::to_string(g.slots.size()));
  for (size_t l = 0; l < layers.size(); ++l) {
    FLEXI_RETURN_IF_ERROR(checkLayer(layers[l], l, limits_));
    const Layer& layer = layers[l];
    const LayerSlot& slot = g.slots[l];
    if (layer.image != slot.image || layer.image->width() != slot.image_w || layer.image->height() != slot.image_h ||
        layer.use_dbuffer != slot.use_dbuffer || layer.geometry.numFaces() != slot.faces ||
        (layer.use_dbuffer && (layer.dbuffer_width != slot.dbuffer_w || layer.dbuffer_height != slot.dbuffer_h)))
      return failedPrecondition("paint: layer " + std::to_string(l) + " differs from the D-Buffer pass");
  }
  EglContext::ScopedCurrent current(*context_);
  FLEXI_RETURN_IF_ERROR(current.status());
  PaintResult result;
  FLEXI_RETURN_IF_ERROR(finish(drawAtlas(target, layers, base_key, dilation_key, result), "painting the atlas"));
  return result;
}

Status EglRenderer::drawAtlas(const AtlasTarget& target, std::span<const Layer> layers, const HostKey& base_key,
                              const HostKey& dilation_key, PaintResult& result) {
  GlState& g = *gl_;
  const int W = target.width, H = target.height;
  std::vector<GLuint> photos(layers.size());
  for (size_t l = 0; l < layers.size(); ++l) {
    if (layers[l].geometry.numFaces() == 0) continue;
    FLEXI_ASSIGN_OR_RETURN(photos[l], photoTexture(*layers[l].image));
  }
  FLEXI_RETURN_IF_ERROR(ensureAtlas(W, H));

  // Pass 2: C.rgb, W added, A by GL_MAX, over the layers in order.
  const float zero[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  glClearNamedFramebufferfv(g.accum_fbo.get(), GL_COLOR, 0, zero);
  glClearNamedFramebufferfv(g.accum_fbo.get(), GL_COLOR, 1, zero);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, g.accum_fbo.get());
  glViewport(0, 0, W, H);
  glEnable(GL_BLEND);
  glBlendEquationi(0, GL_FUNC_ADD);
  glBlendFunci(0, GL_ONE, GL_ONE);
  glBlendEquationi(1, GL_MAX);
  glBlendFunci(1, GL_ONE, GL_ONE);
  for (const Program* program : {&g.paint, &g.paint_magnified})
    glProgramUniform2f(program->get(), sh::kPaintNdcScale, 2.0f / W, 2.0f / H);
  for (size_t l = 0; l < layers.size(); ++l) {
    const LayerGeometry& geo = layers[l].geometry;
    LayerSlot& slot = g.slots[l];
    if (slot.faces == 0) continue;
    upload(slot.atlas_xy, geo.atlas_xy);
    upload(slot.image_xy, geo.image_xy);
    upload(slot.depth, geo.depth);
    upload(slot.face_lod, geo.face_lod);
    const bool weighted = !geo.weight.empty();
    if (weighted) upload(slot.weight, geo.weight);
    const Layer& layer = layers[l];
    const int facing = (layer.local_cull ? 1 : 0) | (layer.view_weight ? 2 : 0);
    if (facing != 0) {
      upload(slot.normal, geo.normal);
      upload(slot.toward, geo.toward);
    }
    // Magnified faces first. Within a layer the order only changes the float summation order
    // where faces overlap in the atlas (A is a maximum, order-free).
    auto magnified = [&](int64_t f) { return !(geo.face_lod[static_cast<size_t>(f)] > 0.0f); };
    size_t front = 0;
    for (int64_t f = 0; f < slot.faces; ++f) front += magnified(f) ? 3 : 0;
    g.indices.resize(static_cast<size_t>(3 * slot.faces));
    size_t next[2] = {0, front};
    for (int64_t f = 0; f < slot.faces; ++f) {
      size_t& at = next[magnified(f) ? 0 : 1];
      for (uint32_t c = 0; c < 3; ++c) g.indices[at++] = static_cast<uint32_t>(3 * f) + c;
    }
    upload(slot.indices, g.indices.data(), g.indices.size() * sizeof(uint32_t));
    glVertexArrayElementBuffer(g.vao.get(), slot.indices.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 0, slot.atlas_xy.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, slot.image_xy.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 2, slot.depth.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 3, weighted ? slot.weight.get() : g.dummy_buffer.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 4, slot.face_lod.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 5, facing != 0 ? slot.normal.get() : g.dummy_buffer.get());
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 6, facing != 0 ? slot.toward.get() : g.dummy_buffer.get());
    glBindTextureUnit(sh::kPhotoUnit, photos[l]);
    const size_t counts[2] = {front, g.indices.size() - front};
    const GLuint programs[2] = {g.paint_magnified.get(), g.paint.get()};
    for (int k = 0; k < 2; ++k) {
      if (counts[k] == 0) continue;
      glUseProgram(programs[k]);
      glProgramUniform1i(programs[k], sh::kPaintHasWeight, weighted ? 1 : 0);
      glProgramUniform1i(programs[k], sh::kPaintFacing, facing);
      glProgramUniform1f(programs[k], sh::kPaintCullCos, layer.cull_cos);
      setVisibility(programs[k], slot);
      glDrawElements(GL_TRIANGLES, static_cast<GLsizei>(counts[k]), GL_UNSIGNED_INT,
                     reinterpret_cast<const void*>(k == 0 ? 0 : front * sizeof(uint32_t)));
    }
  }
  glDisable(GL_BLEND);

  // Composite + dilation + encoding into RGBA8UI. The base and the dilation map are uploaded when
  // they are not the ones uploaded last (HostKey).
  const bool has_base = target.base != nullptr;
  const bool has_dilation = target.dilation != nullptr && !target.dilation->empty();
  if (has_base && !(base_key == g.base_key && g.base_w == W && g.base_h == H)) {
    g.base_key = {};
    if (g.base_w != W || g.base_h != H) {
      g.base = egl::createTexture2D(GL_RGBA16UI, W, H);
      g.base_w = W;
      g.base_h = H;
    }
    glTextureSubImage2D(g.base.get(), 0, 0, 0, W, H, GL_RGBA_INTEGER, GL_UNSIGNED_SHORT, target.base->rgba.data());
    g.base_key = base_key;
  }
  if (has_dilation && !(dilation_key == g.dilation_key && g.dilation_w == W && g.dilation_h == H)) {
    g.dilation_key = {};
    if (g.dilation_w != W || g.dilation_h != H) {
      g.dilation = egl::createTexture2D(GL_R32I, W, H);
      g.dilation_w = W;
      g.dilation_h = H;
    }
    glTextureSubImage2D(g.dilation.get(), 0, 0, 0, W, H, GL_RED_INTEGER, GL_INT, target.dilation->data());
    g.dilation_key = dilation_key;
  }
  const GLuint composite = g.composite.get();
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, g.out_fbo.get());
  glUseProgram(composite);
  glProgramUniform1i(composite, sh::kCoWidth, W);
  glProgramUniform1f(composite, sh::kCoInvWidth, 1.0f / W);
  glProgramUniform1i(composite, sh::kCoHasBase, has_base ? 1 : 0);
  glProgramUniform1i(composite, sh::kCoHasDilation, has_dilation ? 1 : 0);
  glProgramUniform3f(composite, sh::kCoBaseColor, target.base_color[0], target.base_color[1], target.base_color[2]);
  glBindTextureUnit(0, g.accum_cw.get());
  glBindTextureUnit(1, g.accum_a.get());
  glBindTextureUnit(2, has_base ? g.base.get() : g.dummy_uint.get());
  glBindTextureUnit(3, has_dilation ? g.dilation.get() : g.dummy_int.get());
  glDrawArrays(GL_TRIANGLES, 0, 3);

  result.atlas.width = W;
  result.atlas.height = H;
  allocateTouched(result.atlas.rgba, static_cast<size_t>(W) * H * 4);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, g.out_fbo.get());
  glNamedFramebufferReadBuffer(g.out_fbo.get(), GL_COLOR_ATTACHMENT0);
  glReadnPixels(0, 0, W, H, GL_RGBA_INTEGER, GL_UNSIGNED_BYTE, static_cast<GLsizei>(result.atlas.rgba.size()),
                result.atlas.rgba.data());
  // painted_texels: the texels whose own A > 0 (flagged by the composite before dilation).
  g.painted_flags.resize(static_cast<size_t>(W) * H);
  glNamedFramebufferReadBuffer(g.out_fbo.get(), GL_COLOR_ATTACHMENT1);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadnPixels(0, 0, W, H, GL_RED_INTEGER, GL_UNSIGNED_BYTE, static_cast<GLsizei>(g.painted_flags.size()),
                g.painted_flags.data());
  glPixelStorei(GL_PACK_ALIGNMENT, 4);
  result.painted_texels = countOnes(g.painted_flags);

  // Keep the photo textures this frame used; the others belong to pyramids that are gone or idle.
  std::unordered_set<uint64_t> used;
  for (const Layer& layer : layers) used.insert(layer.image->id());
  std::erase_if(g.photos, [&](const auto& entry) { return !used.contains(entry.first); });
  return Status::ok();
}

}  // namespace

Expected<std::unique_ptr<Renderer>> createEglRenderer(const EglRendererOptions& options) {
  FLEXI_ASSIGN_OR_RETURN(std::unique_ptr<EglContext> context,
                         EglContext::create(options.platform, options.debug_context, options.allow_software));
  auto renderer = std::make_unique<EglRenderer>(std::move(context), options.allow_software);
  FLEXI_RETURN_IF_ERROR(renderer->init());
  return std::unique_ptr<Renderer>(std::move(renderer));
}

}  // namespace flexi::render
