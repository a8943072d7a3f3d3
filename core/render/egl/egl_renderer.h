#pragma once
// The OpenGL backend of the render interface (core/render/renderer.h): OpenGL 4.5 core through
// EGL, headless. Both D-Buffer passes, the painting, the composite and the gutter dilation run
// as shaders; the CPU only uploads the per-corner streams and reads the atlas back.

#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/render/renderer.h"

namespace flexi::render {

enum class EglPlatform {
  kAuto,         // a GPU device through EGL_EXT_platform_device if one has a driver, else surfaceless Mesa
  kDevice,       // EGL_EXT_platform_device only
  kSurfaceless,  // EGL_PLATFORM_SURFACELESS_MESA only (Mesa; llvmpipe without a GPU)
};

struct EglRendererOptions {
  EglPlatform platform = EglPlatform::kAuto;
};

/// Creates an EGL context (no window, no display server) and the GL resources. Fails with a
/// message saying what was missing (no EGL display, no GL 4.5 core context, ...).
Expected<std::unique_ptr<Renderer>> createEglRenderer(const EglRendererOptions& options = {});

}  // namespace flexi::render
