#pragma once
// A headless OpenGL 4.5 core context through EGL for the EGL render backend: no window, no display
// server, no surface (EGL_KHR_surfaceless_context); everything renders into framebuffer objects.
//
// Displays. kAuto tries the EGL_EXT_platform_device devices whose driver is not a software one
// (EGL_MESA_device_software), then EGL_PLATFORM_SURFACELESS_MESA (llvmpipe without a GPU).
// eglInitialize on a display is idempotent but eglTerminate is not reference counted by EGL, so
// the contexts of this process count their users of each display and terminate it with the last.
//
// Threads. A context is current on at most one thread at a time. ScopedCurrent makes it current on
// the calling thread for the duration of one renderer call and then restores whatever EGL context
// the thread had before, so a renderer may move between threads between calls, and several
// renderers (each with its own context) may run on different threads at the same time.

#include <EGL/egl.h>

#include <memory>
#include <string>

#include "core/common/status.h"
#include "core/render/egl/egl_renderer.h"

namespace flexi::render::egl {

class EglContext {
 public:
  /// Picks a display as `platform` says and creates a 4.5 core context on it. `debug`: ask for a
  /// debug context (KHR_debug messages for more than errors; slower on some drivers).
  /// `allow_software`: false skips displays whose driver is a software rasterizer (Mesa's swrast).
  static Expected<std::unique_ptr<EglContext>> create(EglPlatform platform, bool debug, bool allow_software = true);
  ~EglContext();
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

  /// Which display the context lives on, e.g. "EGL device 0" or "surfaceless Mesa".
  const std::string& displayName() const { return display_name_; }
  /// Whether EGL says the display's driver is a software rasterizer (a software device, or Mesa's
  /// swrast driver); false when it cannot tell.
  bool software() const { return software_; }

  /// Makes the context current on this thread until destruction, then restores the previous one.
  class ScopedCurrent {
   public:
    explicit ScopedCurrent(const EglContext& context);
    ~ScopedCurrent();
    ScopedCurrent(const ScopedCurrent&) = delete;
    ScopedCurrent& operator=(const ScopedCurrent&) = delete;
    /// Failure to make the context current (e.g. it is current on another thread right now).
    const Status& status() const { return status_; }

   private:
    const EglContext& context_;
    Status status_;
    EGLenum api_ = EGL_NONE;
    EGLDisplay display_ = EGL_NO_DISPLAY;
    EGLSurface draw_ = EGL_NO_SURFACE, read_ = EGL_NO_SURFACE;
    EGLContext previous_ = EGL_NO_CONTEXT;
    bool switched_ = false;
  };

 private:
  EglContext() = default;
  EGLDisplay display_ = EGL_NO_DISPLAY;
  EGLContext context_ = EGL_NO_CONTEXT;
  std::string display_name_;
  bool software_ = false;
};

}  // namespace flexi::render::egl
