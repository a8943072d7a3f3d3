#include <string>

#include "core/render/cpu/cpu_renderer.h"
#include "core/render/renderer.h"
#ifdef FLEXI_WITH_EGL
#include "core/common/module_loader.h"
#include "core/render/egl/egl_backend.h"
#endif

namespace flexi::render {
#ifdef FLEXI_WITH_EGL
namespace {

// The EGL backend library, opened by the first createRenderer() that is not kCpu (egl_backend.h):
// the CPU path never maps EGL or GL. Loaded once; a failure is kept and returned by every call.
const Expected<const EglBackend*>& eglBackend() {
  static const Expected<const EglBackend*> loaded = []() -> Expected<const EglBackend*> {
    auto entry = loadModuleEntry(kEglBackendModule, kEglBackendEntry);
    if (!entry) return Status(entry.status().code(), "no EGL backend: " + entry.status().message());
    const EglBackend* backend = reinterpret_cast<EglBackendEntry>(*entry)(kEglBackendAbi);
    if (!backend)
      return unimplemented(std::string("no EGL backend: ") + kEglBackendModule +
                           " was built from another version of FlexiStickers (EGL backend ABI mismatch)");
    return backend;
  }();
  return loaded;
}

}  // namespace
#endif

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
  const auto& backend = eglBackend();
  if (!backend) {
    if (options.kind == RendererKind::kEgl) return backend.status();
    if (note) *note = "auto: " + backend.status().message() + ", so the CPU backend";
    return createCpuRenderer(options.threads);
  }
  auto egl = (*backend)->create(eo);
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
