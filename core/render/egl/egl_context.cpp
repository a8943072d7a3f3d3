#include "core/render/egl/egl_context.h"

#include <EGL/eglext.h>

#include <cstdio>
#include <map>
#include <mutex>
#include <string_view>
#include <vector>

namespace flexi::render::egl {
namespace {

std::string eglErrorText() {
  char buf[32];
  std::snprintf(buf, sizeof buf, "EGL error 0x%04X", static_cast<unsigned>(eglGetError()));
  return buf;
}

bool hasExtension(const char* list, std::string_view name) {
  if (list == nullptr) return false;
  std::string_view rest(list);
  while (!rest.empty()) {
    const size_t space = rest.find(' ');
    if (rest.substr(0, space) == name) return true;
    if (space == std::string_view::npos) break;
    rest.remove_prefix(space + 1);
  }
  return false;
}

// EGL does not reference-count eglInitialize, so one renderer's eglTerminate would pull the display
// from under every other renderer on it. The mutex also orders initialize against terminate.
std::mutex& displayMutex() {
  static std::mutex m;
  return m;
}
std::map<EGLDisplay, int>& displayUsers() {
  static std::map<EGLDisplay, int> users;
  return users;
}

Status initializeDisplay(EGLDisplay display) {
  std::lock_guard lock(displayMutex());
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) return unimplemented("eglInitialize failed (" + eglErrorText() + ")");
  ++displayUsers()[display];
  return Status::ok();
}

void releaseDisplay(EGLDisplay display) {
  std::lock_guard lock(displayMutex());
  auto it = displayUsers().find(display);
  if (it == displayUsers().end()) return;
  if (--it->second == 0) {
    displayUsers().erase(it);
    eglTerminate(display);
  }
}

// A 4.5 core context on an initialized display, or why not.
Expected<EGLContext> createContext(EGLDisplay display, bool debug) {
  EGLint major = 0, minor = 0;
  // Already initialized: this only reports the version.
  eglInitialize(display, &major, &minor);
  const char* ext = eglQueryString(display, EGL_EXTENSIONS);
  const bool egl15 = major > 1 || (major == 1 && minor >= 5);
  if (!egl15 && !hasExtension(ext, "EGL_KHR_create_context"))
    return unimplemented("EGL " + std::to_string(major) + "." + std::to_string(minor) +
                         " without EGL_KHR_create_context cannot create an OpenGL 4.5 core context");
  if (!hasExtension(ext, "EGL_KHR_surfaceless_context"))
    return unimplemented("the EGL display lacks EGL_KHR_surfaceless_context");
  if (!eglBindAPI(EGL_OPENGL_API)) return unimplemented("the EGL display has no desktop OpenGL (eglBindAPI failed)");
  EGLConfig config = EGL_NO_CONFIG_KHR;
  if (!hasExtension(ext, "EGL_KHR_no_config_context")) {
    // Surfaceless rendering never uses the config's surface types; any OpenGL-capable config does.
    const EGLint want[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE, 0, EGL_NONE};
    EGLint count = 0;
    if (!eglChooseConfig(display, want, &config, 1, &count) || count < 1)
      return unimplemented("no EGL config renders desktop OpenGL (" + eglErrorText() + ")");
  }
  const EGLint attribs[] = {EGL_CONTEXT_MAJOR_VERSION_KHR,
                            4,
                            EGL_CONTEXT_MINOR_VERSION_KHR,
                            5,
                            EGL_CONTEXT_OPENGL_PROFILE_MASK_KHR,
                            EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT_KHR,
                            EGL_CONTEXT_FLAGS_KHR,
                            debug ? EGL_CONTEXT_OPENGL_DEBUG_BIT_KHR : 0,
                            EGL_NONE};
  EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, attribs);
  if (context == EGL_NO_CONTEXT)
    return unimplemented("no OpenGL 4.5 core context on this EGL display (" + eglErrorText() + ")");
  return context;
}

// Mesa names its software rasterizers' driver "swrast" (llvmpipe, softpipe) or "kms_swrast".
bool softwareDriver(EGLDisplay display) {
  if (!hasExtension(eglQueryString(display, EGL_EXTENSIONS), "EGL_MESA_query_driver")) return false;
  auto driverName = reinterpret_cast<PFNEGLGETDISPLAYDRIVERNAMEPROC>(eglGetProcAddress("eglGetDisplayDriverName"));
  const char* name = driverName ? driverName(display) : nullptr;
  return name != nullptr && (std::string_view(name) == "swrast" || std::string_view(name) == "kms_swrast");
}

}  // namespace

Expected<std::unique_ptr<EglContext>> EglContext::create(EglPlatform platform, bool debug, bool allow_software) {
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  std::vector<std::string> tried;  // why each candidate failed, for the error message
  std::unique_ptr<EglContext> result(new EglContext());

  auto tryDisplay = [&](EGLDisplay display, const std::string& name, bool software) {
    if (display == EGL_NO_DISPLAY) {
      tried.push_back(name + ": no display (" + eglErrorText() + ")");
      return false;
    }
    if (Status s = initializeDisplay(display); !s) {
      tried.push_back(name + ": " + s.message());
      return false;
    }
    software = software || softwareDriver(display);
    if (software && !allow_software) {
      tried.push_back(name + ": a software rasterizer, and software was not allowed");
      releaseDisplay(display);
      return false;
    }
    Expected<EGLContext> context = createContext(display, debug);
    if (!context) {
      tried.push_back(name + ": " + context.status().message());
      releaseDisplay(display);
      return false;
    }
    result->display_ = display;
    result->context_ = *context;
    result->display_name_ = name;
    result->software_ = software;
    return true;
  };

  if (platform != EglPlatform::kSurfaceless) {
    if (hasExtension(client, "EGL_EXT_platform_device") && hasExtension(client, "EGL_EXT_device_enumeration")) {
      auto queryDevices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
      auto queryDeviceString =
          reinterpret_cast<PFNEGLQUERYDEVICESTRINGEXTPROC>(eglGetProcAddress("eglQueryDeviceStringEXT"));
      EGLint count = 0;
      if (queryDevices != nullptr && queryDevices(0, nullptr, &count) && count > 0) {
        std::vector<EGLDeviceEXT> devices(static_cast<size_t>(count));
        queryDevices(count, devices.data(), &count);
        devices.resize(static_cast<size_t>(count));
        // Hardware devices first; software ones only when a device was asked for explicitly (kAuto
        // reaches llvmpipe through the surfaceless platform instead).
        for (int pass = 0; pass < 2; ++pass) {
          for (size_t d = 0; d < devices.size(); ++d) {
            const char* dev_ext = queryDeviceString ? queryDeviceString(devices[d], EGL_EXTENSIONS) : nullptr;
            const bool software = hasExtension(dev_ext, "EGL_MESA_device_software");
            if (software != (pass == 1)) continue;
            if (software && (platform == EglPlatform::kAuto || !allow_software)) continue;
            EGLDisplay display = eglGetPlatformDisplay(EGL_PLATFORM_DEVICE_EXT, devices[d], nullptr);
            if (tryDisplay(display, "EGL device " + std::to_string(d) + (software ? " (software)" : ""), software))
              return result;
          }
        }
      } else {
        tried.push_back("EGL_EXT_platform_device: no devices");
      }
    } else {
      tried.push_back("EGL_EXT_platform_device: not supported by this libEGL");
    }
  }
  if (platform != EglPlatform::kDevice) {
    if (hasExtension(client, "EGL_MESA_platform_surfaceless")) {
      EGLDisplay display = eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
      if (tryDisplay(display, "surfaceless Mesa", false)) return result;
    } else {
      tried.push_back("EGL_MESA_platform_surfaceless: not supported by this libEGL");
    }
  }
  std::string message = "no headless OpenGL 4.5 core context could be made";
  for (const std::string& t : tried) message += "; " + t;
  return unimplemented(message);
}

EglContext::~EglContext() {
  if (context_ != EGL_NO_CONTEXT) eglDestroyContext(display_, context_);
  if (display_ != EGL_NO_DISPLAY) releaseDisplay(display_);
}

EglContext::ScopedCurrent::ScopedCurrent(const EglContext& context) : context_(context) {
  // eglGetCurrentContext answers for the bound API, which is per thread.
  api_ = eglQueryAPI();
  if (api_ != EGL_OPENGL_API) eglBindAPI(EGL_OPENGL_API);
  previous_ = eglGetCurrentContext();
  if (previous_ == context.context_) return;  // nested call on the same thread
  display_ = eglGetCurrentDisplay();
  draw_ = eglGetCurrentSurface(EGL_DRAW);
  read_ = eglGetCurrentSurface(EGL_READ);
  if (!eglMakeCurrent(context.display_, EGL_NO_SURFACE, EGL_NO_SURFACE, context.context_)) {
    status_ = failedPrecondition("cannot make the EGL renderer's context current (" + eglErrorText() +
                                 "); is it in use on another thread?");
    return;
  }
  switched_ = true;
}

EglContext::ScopedCurrent::~ScopedCurrent() {
  if (switched_) {
    if (previous_ != EGL_NO_CONTEXT)
      eglMakeCurrent(display_, draw_, read_, previous_);
    else
      eglMakeCurrent(context_.display_, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  }
  if (api_ != EGL_OPENGL_API && api_ != EGL_NONE) eglBindAPI(api_);
}

}  // namespace flexi::render::egl
