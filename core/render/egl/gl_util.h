#pragma once
// OpenGL helpers of the EGL backend: owning object names, shader programs, and GL errors as Status.
//
// Entry points. The backend calls the functions GLVND's libOpenGL exports (GL_GLEXT_PROTOTYPES
// with <GL/glcorearb.h>) rather than loading them through eglGetProcAddress: libOpenGL exports
// every core entry point up to 4.6 and forwards each call to the vendor library of the current
// context, so calls are checked against the Khronos prototypes at compile time, a missing entry
// point fails at link time, and there is no loader table to keep in sync. Only core 4.5 functions
// are used, and the context is checked to be 4.5 core before the first of them is called.
//
// Every function here must be called with the owning context current.

#define GL_GLEXT_PROTOTYPES 1
#include <GL/glcorearb.h>

#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "core/common/status.h"

namespace flexi::render::egl {

inline void deleteBuffer(GLuint id) { glDeleteBuffers(1, &id); }
inline void deleteTexture(GLuint id) { glDeleteTextures(1, &id); }
inline void deleteFramebuffer(GLuint id) { glDeleteFramebuffers(1, &id); }
inline void deleteRenderbuffer(GLuint id) { glDeleteRenderbuffers(1, &id); }
inline void deleteVertexArray(GLuint id) { glDeleteVertexArrays(1, &id); }
inline void deleteQuery(GLuint id) { glDeleteQueries(1, &id); }
inline void deleteProgram(GLuint id) { glDeleteProgram(id); }

/// An owned GL object name; deleted (with the context current) when reset or destroyed.
template <void (*kDelete)(GLuint)>
class GlName {
 public:
  GlName() = default;
  explicit GlName(GLuint id) : id_(id) {}
  ~GlName() { reset(); }
  GlName(GlName&& other) noexcept : id_(std::exchange(other.id_, 0)) {}
  GlName& operator=(GlName&& other) noexcept {
    if (this != &other) {
      reset();
      id_ = std::exchange(other.id_, 0);
    }
    return *this;
  }
  GlName(const GlName&) = delete;
  GlName& operator=(const GlName&) = delete;

  GLuint get() const { return id_; }
  explicit operator bool() const { return id_ != 0; }
  void reset(GLuint id = 0) {
    if (id_ != 0) kDelete(id_);
    id_ = id;
  }

 private:
  GLuint id_ = 0;
};

using Buffer = GlName<deleteBuffer>;
using Texture = GlName<deleteTexture>;
using Framebuffer = GlName<deleteFramebuffer>;
using Renderbuffer = GlName<deleteRenderbuffer>;
using VertexArray = GlName<deleteVertexArray>;
using Query = GlName<deleteQuery>;
using Program = GlName<deleteProgram>;

Buffer createBuffer();
/// glTextureStorage2D of the given format, no filtering (texelFetch only), CLAMP_TO_EDGE.
Texture createTexture2D(GLenum internal_format, int width, int height, int levels = 1);
Renderbuffer createRenderbuffer(GLenum internal_format, int width, int height);
/// A framebuffer drawing to `colors` in order (attachment i = colour output location i), with an
/// optional depth renderbuffer. Error when the driver finds it incomplete.
Expected<Framebuffer> createFramebuffer(std::initializer_list<GLuint> colors, GLuint depth_renderbuffer = 0);

/// Links a program from (stage, GLSL source) pairs; failedPrecondition with the compiler or linker
/// log on failure.
Expected<Program> linkProgram(std::initializer_list<std::pair<GLenum, std::string>> stages);

/// Collects the context's KHR_debug messages of type error (and of high severity) and turns GL
/// errors into a Status. The debug callback may be called on a driver thread, hence the mutex.
class GlErrorLog {
 public:
  /// Enables GL_DEBUG_OUTPUT with this log as the callback target (the object must not move).
  void install();
  /// OK when glGetError reports nothing; else resourceExhausted for GL_OUT_OF_MEMORY and
  /// failedPrecondition for any other error, with `what`, the error names and the debug messages.
  /// Clears the collected messages either way.
  Status check(const std::string& what);

 private:
  static void APIENTRY callback(GLenum source, GLenum type, GLuint id, GLenum severity, GLsizei length,
                                const GLchar* message, const void* user);
  std::mutex mutex_;
  std::vector<std::string> messages_;
};

}  // namespace flexi::render::egl
