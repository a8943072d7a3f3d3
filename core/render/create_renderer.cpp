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

Expected<std::unique_ptr<Renderer>> createRenderer(const RendererOptions& options, std::string* note) {
  if (note) note->clear();
  if (options.kind == RendererKind::kCpu) return createCpuRenderer(options.threads);
#ifdef FLEXI_WITH_EGL
  EglRendererOptions eo;
  eo.allow_software = options.kind == RendererKind::kEgl;
  auto egl = createEglRenderer(eo);
  if (egl.hasValue()) return std::move(egl).value();
  if (options.kind == RendererKind::kEgl) return egl.status();
  if (note) *note = "auto: no GPU for EGL (" + egl.status().message() + "), so the CPU backend";
  return createCpuRenderer(options.threads);
#else
  if (options.kind == RendererKind::kEgl)
    return unimplemented("this build has no EGL render backend (EGL or libOpenGL was not found at configure time)");
  if (note) *note = "auto: this build has no EGL backend, so the CPU backend";
  return createCpuRenderer(options.threads);
#endif
}

}  // namespace flexi::render
