#pragma once
// The interface between createRenderer() (core/render/create_renderer.cpp) and the EGL backend,
// which is built as a shared library of its own (lib/flexistickers/libflexi_render_egl.so, the
// only code that touches EGL/GL) and opened by the first createRenderer() that may use it
// (core/common/module_loader.h): a process that paints on the CPU backend, or does not paint,
// never maps libEGL, libOpenGL or a GL driver. This header includes no EGL or GL header.
//
// The library is built from this tree with the executable, by the same compiler, so the interface
// passes C++ types as they are; kEglBackendAbi changes with any change of this file or of the
// types it passes (renderer.h, egl_renderer.h), and a library of another ABI is refused.

#include <memory>

#include "core/common/status.h"
#include "core/render/egl/egl_renderer.h"
#include "core/render/renderer.h"

namespace flexi::render {

class EglBackend {
 public:
  /// createEglRenderer (egl_renderer.h), from inside the library.
  virtual Expected<std::unique_ptr<Renderer>> create(const EglRendererOptions& options) const = 0;

 protected:
  ~EglBackend() = default;  // the library's backend is a static object: never deleted through this
};

inline constexpr int kEglBackendAbi = 1;
inline constexpr const char* kEglBackendModule = "libflexi_render_egl.so";
/// extern "C" const EglBackend* flexi_render_egl_backend(int abi): the backend, or null when `abi`
/// is not the library's kEglBackendAbi.
inline constexpr const char* kEglBackendEntry = "flexi_render_egl_backend";
using EglBackendEntry = const EglBackend* (*)(int abi);

}  // namespace flexi::render
