#include <string>

#include "core/render/cpu/cpu_renderer.h"
#include "core/render/renderer.h"
#ifdef FLEXI_WITH_EGL
#include "core/render/egl/egl_renderer.h"
#endif

namespace flexi::render {

const char* toString(RendererKind kind) {
  switch (kind) {
    case RendererKind::kAuto: return "auto";
    case RendererKind::kEgl: return "egl";
    case RendererKind::kCpu: return "cpu";
  }
  return "?";
}

Expected<RendererKind> parseRendererKind(const std::string& text) {
  if (text == "auto") return RendererKind::kAuto;
  if (text == "egl") return RendererKind::kEgl;
  if (text == "cpu") return RendererKind::kCpu;
  return invalidArgument("unknown renderer '" + text + "' (expected auto, egl or cpu)");
}

Expected<std::unique_ptr<Renderer>> createRenderer(const RendererOptions& options) {
  if (options.kind == RendererKind::kCpu) return createCpuRenderer(options.threads);
#ifdef FLEXI_WITH_EGL
  auto egl = createEglRenderer();
  if (egl.hasValue()) return std::move(egl).value();
  if (options.kind == RendererKind::kEgl) return egl.status();
  return createCpuRenderer(options.threads);
#else
  if (options.kind == RendererKind::kEgl)
    return unimplemented("this build has no EGL render backend (EGL or libOpenGL was not found at configure time)");
  return createCpuRenderer(options.threads);
#endif
}

}  // namespace flexi::render
