#pragma once
// The OpenGL backend of the render interface (core/render/renderer.h): OpenGL 4.5 core through
// EGL, headless. Both D-Buffer passes, the painting, the composite and the gutter dilation run
// as shaders; the CPU only uploads the per-corner streams and reads the atlas back.
//
// How each pass maps onto GL (formulas in renderer.h; float32 throughout):
//   - pass 1, per layer: the faces at their D-Buffer positions into an RG32F (F, face_slack)
//     target with a DEPTH_COMPONENT32F depth buffer holding F normalized over the layer's finite F
//     range; GL_LESS in draw order keeps the least F and, on ties, the lowest face index. A
//     full-screen pass (four textureGathers for the 3x3 slack maximum) then stores per D-Buffer
//     pixel the visibility threshold B + max 3x3 slack + 1e-6 max(1, |B|), -inf where empty, in
//     an R32F texture kept per layer. Both only touch the bounding box of the layer's faces.
//   - pass 2: the faces at their atlas positions, additive blending into RGBA32F (C.rgb, W) and
//     GL_MAX into R32F (A); the fragment shader applies the visibility rule with one texelFetch of
//     the threshold and samples the photo with textureLod on a GL_RGBA16 texture holding exactly
//     the MipPyramid's levels (magnified faces, lod <= 0, are drawn apart with a constant lod 0).
//   - composite, dilation, sRGB encoding and quantization in one full-screen pass into RGBA8UI
//     (bit-exact with linearToSrgb + quantize8 on any driver whose pow is within 2e-5: see
//     egl_shaders.cpp), with an R8UI
//     flag of A > 0 before dilation beside it; glReadPixels reads both (painted_texels counts the
//     flags).
//   - visible(): a compute shader running the same GLSL visibility function as pass 2 on the
//     points (so queries and painting agree on this device bit for bit), 4 points per invocation.
//
// Rasterization follows GL: pixel centres at i + 0.5, 8 sub-pixel bits on common drivers. A pixel
// centre exactly on a horizontal edge may go to the other triangle than on the CPU backend (GL's
// fill rule is implementation-defined), and llvmpipe takes an explicit lod once per 2x2 quad, so
// a texel at the edge of a minified face may be sampled with its neighbour's lod; these and float
// rounding are the only differences from the CPU backend.
//
// Caching across frames: shader programs, framebuffers (reallocated only when a size changes),
// the per-layer D-Buffer textures and stream buffers (the streams are re-uploaded every call),
// photo textures keyed by MipPyramid::id() (kept while the layers of the latest paint() use the
// pyramid), and the base image and dilation map, re-uploaded (and the map re-validated) when the
// object, its pixel buffer, its size or a fingerprint of 4097 words spread over its content
// changes. Replacing them, or rebuilding them at the same addresses, is always seen; an edit of a
// few texels in place may not be: pass a new object then. (A revision counter in AtlasTarget
// would make this exact.)
//
// Thread-safety: a renderer is not thread-safe: its calls must not overlap. It may be used from
// different threads one at a time: each call makes the renderer's own EGL context current on the
// calling thread and, before returning, restores whatever context that thread had current.
// Different renderers may be used on different threads at the same time.
//
// Errors: bad sizes (non-positive, or above the GL limits reported by the driver), stream lengths
// that do not match numFaces, a null or empty image, bad dilation entries → invalidArgument; calls
// out of order (paint() without a matching buildDBuffers()) → failedPrecondition; GL out of memory
// or more faces than one GL storage buffer holds → resourceExhausted; any other GL error (a driver
// not doing what 4.5 core promises), or the context being current on another thread →
// failedPrecondition, with the KHR_debug messages. After a failure inside GL every cached texture,
// buffer and framebuffer is dropped (the programs stay) and rebuilt by the next call.

#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/render/renderer.h"

namespace flexi::render {

enum class EglPlatform {
  kAuto,         // a GPU device through EGL_EXT_platform_device if one has a driver, else surfaceless Mesa
  kDevice,       // EGL_EXT_platform_device only (hardware devices first, then software ones)
  kSurfaceless,  // EGL_PLATFORM_SURFACELESS_MESA only (Mesa; llvmpipe without a GPU)
};

struct EglRendererOptions {
  EglPlatform platform = EglPlatform::kAuto;  // which EGL display to create the context on
  bool debug_context = false;                 // request a KHR_debug debug context (slower; more messages)
  bool allow_software = true;                 // false: only a GPU (llvmpipe is slower than the CPU backend)
};

/// Creates an EGL context (no window, no display server) and the GL resources. Fails with
/// unimplemented and a message saying what was missing (no EGL display, no GL 4.5 core context,
/// ...) for each display tried; with failedPrecondition if the driver rejects the shaders.
Expected<std::unique_ptr<Renderer>> createEglRenderer(const EglRendererOptions& options = {});

}  // namespace flexi::render
