#include "core/render/egl/gl_util.h"

#include <cstdio>

namespace flexi::render::egl {
namespace {

const char* glErrorName(GLenum e) {
  switch (e) {
    case GL_INVALID_ENUM:
      return "GL_INVALID_ENUM";
    case GL_INVALID_VALUE:
      return "GL_INVALID_VALUE";
    case GL_INVALID_OPERATION:
      return "GL_INVALID_OPERATION";
    case GL_INVALID_FRAMEBUFFER_OPERATION:
      return "GL_INVALID_FRAMEBUFFER_OPERATION";
    case GL_OUT_OF_MEMORY:
      return "GL_OUT_OF_MEMORY";
    case GL_STACK_OVERFLOW:
      return "GL_STACK_OVERFLOW";
    case GL_STACK_UNDERFLOW:
      return "GL_STACK_UNDERFLOW";
    default:
      return "unknown GL error";
  }
}

std::string shaderLog(GLuint shader) {
  GLint length = 0;
  glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(length > 0 ? length : 1), '\0');
  glGetShaderInfoLog(shader, static_cast<GLsizei>(log.size()), nullptr, log.data());
  return log.c_str();
}

std::string programLog(GLuint program) {
  GLint length = 0;
  glGetProgramiv(program, GL_INFO_LOG_LENGTH, &length);
  std::string log(static_cast<size_t>(length > 0 ? length : 1), '\0');
  glGetProgramInfoLog(program, static_cast<GLsizei>(log.size()), nullptr, log.data());
  return log.c_str();
}

}  // namespace

Buffer createBuffer() {
  GLuint id = 0;
  glCreateBuffers(1, &id);
  return Buffer(id);
}

Texture createTexture2D(GLenum internal_format, int width, int height, int levels) {
  GLuint id = 0;
  glCreateTextures(GL_TEXTURE_2D, 1, &id);
  glTextureStorage2D(id, levels, internal_format, width, height);
  glTextureParameteri(id, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTextureParameteri(id, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glTextureParameteri(id, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTextureParameteri(id, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  glTextureParameteri(id, GL_TEXTURE_MAX_LEVEL, levels - 1);
  return Texture(id);
}

Renderbuffer createRenderbuffer(GLenum internal_format, int width, int height) {
  GLuint id = 0;
  glCreateRenderbuffers(1, &id);
  glNamedRenderbufferStorage(id, internal_format, width, height);
  return Renderbuffer(id);
}

Expected<Framebuffer> createFramebuffer(std::initializer_list<GLuint> colors, GLuint depth_renderbuffer) {
  GLuint id = 0;
  glCreateFramebuffers(1, &id);
  Framebuffer fb(id);
  std::vector<GLenum> draw;
  for (GLuint texture : colors) {
    const GLenum attachment = GL_COLOR_ATTACHMENT0 + static_cast<GLenum>(draw.size());
    glNamedFramebufferTexture(id, attachment, texture, 0);
    draw.push_back(attachment);
  }
  glNamedFramebufferDrawBuffers(id, static_cast<GLsizei>(draw.size()), draw.data());
  if (depth_renderbuffer != 0)
    glNamedFramebufferRenderbuffer(id, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_renderbuffer);
  const GLenum status = glCheckNamedFramebufferStatus(id, GL_DRAW_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "framebuffer incomplete (status 0x%04X)", static_cast<unsigned>(status));
    return failedPrecondition(buf);
  }
  return fb;
}

Expected<Program> linkProgram(std::initializer_list<std::pair<GLenum, std::string>> stages) {
  Program program(glCreateProgram());
  std::vector<GLuint> shaders;
  std::string error;
  for (const auto& [stage, source] : stages) {
    const GLuint shader = glCreateShader(stage);
    const char* text = source.c_str();
    glShaderSource(shader, 1, &text, nullptr);
    glCompileShader(shader);
    GLint ok = GL_FALSE;
    glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
    if (!ok) error += "GLSL compile error: " + shaderLog(shader);
    glAttachShader(program.get(), shader);
    shaders.push_back(shader);
  }
  if (error.empty()) {
    glLinkProgram(program.get());
    GLint ok = GL_FALSE;
    glGetProgramiv(program.get(), GL_LINK_STATUS, &ok);
    if (!ok) error = "GLSL link error: " + programLog(program.get());
  }
  for (GLuint shader : shaders) {
    glDetachShader(program.get(), shader);
    glDeleteShader(shader);
  }
  // Not unimplemented: a 4.5 core context that rejects our GLSL is a bug (ours or the driver's).
  if (!error.empty()) return failedPrecondition(error);
  return program;
}

void GlErrorLog::install() {
  glEnable(GL_DEBUG_OUTPUT);
  glDebugMessageCallback(&GlErrorLog::callback, this);
  // Only what explains a failure: errors and high-severity messages (drivers are chatty otherwise).
  glDebugMessageControl(GL_DONT_CARE, GL_DONT_CARE, GL_DONT_CARE, 0, nullptr, GL_FALSE);
  glDebugMessageControl(GL_DONT_CARE, GL_DEBUG_TYPE_ERROR, GL_DONT_CARE, 0, nullptr, GL_TRUE);
  glDebugMessageControl(GL_DONT_CARE, GL_DONT_CARE, GL_DEBUG_SEVERITY_HIGH, 0, nullptr, GL_TRUE);
}

void APIENTRY GlErrorLog::callback(GLenum, GLenum, GLuint, GLenum, GLsizei length, const GLchar* message,
                                   const void* user) {
  auto* log = static_cast<GlErrorLog*>(const_cast<void*>(user));
  std::lock_guard lock(log->mutex_);
  if (log->messages_.size() < 16)
    log->messages_.emplace_back(message,
                                length >= 0 ? static_cast<size_t>(length) : std::char_traits<char>::length(message));
}

Status GlErrorLog::check(const std::string& what) {
  std::string names;
  bool out_of_memory = false;
  for (int guard = 0; guard < 16; ++guard) {
    const GLenum e = glGetError();
    if (e == GL_NO_ERROR) break;
    out_of_memory = out_of_memory || e == GL_OUT_OF_MEMORY;
    names += names.empty() ? glErrorName(e) : std::string(", ") + glErrorName(e);
  }
  std::vector<std::string> messages;
  {
    std::lock_guard lock(mutex_);
    messages.swap(messages_);
  }
  if (names.empty()) return Status::ok();
  std::string text = what + ": " + names;
  for (const std::string& m : messages) text += "; " + m;
  return out_of_memory ? resourceExhausted(text) : failedPrecondition(text);
}

}  // namespace flexi::render::egl
