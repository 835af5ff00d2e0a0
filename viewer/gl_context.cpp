#include "viewer/gl_context.h"

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <epoxy/gl.h>

#include <chrono>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace photorig::viewer {
namespace {

std::string g_glfw_error;  // last GLFW error text (GLFW reports through a C callback)
int g_glfw_users = 0;      // contexts alive: glfwTerminate when the last one goes

void GlfwError(int code, const char* text) {
  std::ostringstream s;
  s << "GLFW error " << code << ": " << (text ? text : "?");
  g_glfw_error = s.str();
}

void GLAPIENTRY DebugCallback(GLenum source, GLenum type, GLuint id, GLenum severity, GLsizei length,
                              const GLchar* message, const void* user) {
  (void)source;
  (void)length;
  if (type != GL_DEBUG_TYPE_ERROR && severity != GL_DEBUG_SEVERITY_HIGH) return;
  std::ostringstream s;
  s << "KHR_debug (id " << id << "): " << (message ? message : "");
  static_cast<GlContext*>(const_cast<void*>(user))->AddMessage(s.str());
}

const char* ErrorName(GLenum e) {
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
    default:
      return "GL error";
  }
}

}  // namespace

bool GlContextOptions::IsValid(std::string* why) const {
  if (width < 1 || height < 1) {
    if (why)
      *why = "GlContextOptions: width and height must be >= 1 (got " + std::to_string(width) + "x" +
             std::to_string(height) + ")";
    return false;
  }
  return true;
}

std::unique_ptr<GlContext> GlContext::Create(const GlContextOptions& options, std::string* why) {
  std::string reason;
  if (!options.IsValid(&reason)) {
    if (why) *why = reason;
    return nullptr;
  }
  glfwSetErrorCallback(GlfwError);
  g_glfw_error.clear();
  // An X server that resets when its last client leaves (Xvfb without -noreset) refuses
  // connections for a moment: retry briefly before giving up.
  bool initialised = glfwInit() == GLFW_TRUE;
  for (int attempt = 0; attempt < 5 && !initialised; ++attempt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    initialised = glfwInit() == GLFW_TRUE;
  }
  if (!initialised) {
    if (why) *why = "cannot initialise GLFW (no display? run under `xvfb-run -a`): " + g_glfw_error;
    return nullptr;
  }
  ++g_glfw_users;
  std::unique_ptr<GlContext> context(new GlContext());
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_OPENGL_DEBUG_CONTEXT, options.debug ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_VISIBLE, options.visible ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_DOUBLEBUFFER, GLFW_TRUE);
  glfwWindowHint(GLFW_SRGB_CAPABLE, GLFW_TRUE);  // lets the renderer sRGB-encode on store (renderer.h)
  context->window_ = glfwCreateWindow(options.width, options.height, options.title.c_str(), nullptr, nullptr);
  if (!context->window_) {
    if (why) *why = "cannot create an OpenGL 3.3 core context: " + g_glfw_error;
    return nullptr;  // the destructor terminates GLFW
  }
  glfwMakeContextCurrent(context->window_);
  glfwSwapInterval(options.vsync ? 1 : 0);
  const auto* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  const auto* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  context->renderer_ = renderer ? renderer : "?";
  context->version_ = version ? version : "?";
  glGetIntegerv(GL_MAX_TEXTURE_SIZE, &context->max_texture_size_);
  if (options.debug && (epoxy_gl_version() >= 43 || epoxy_has_gl_extension("GL_KHR_debug"))) {
    glEnable(GL_DEBUG_OUTPUT);
    glEnable(GL_DEBUG_OUTPUT_SYNCHRONOUS);
    glDebugMessageCallback(DebugCallback, context.get());
    context->debug_output_ = true;
  }
  while (glGetError() != GL_NO_ERROR) {
  }
  return context;
}

void GlContext::MakeCurrent() const { glfwMakeContextCurrent(window_); }

GlContext::~GlContext() {
  if (window_) glfwDestroyWindow(window_);
  if (--g_glfw_users == 0) glfwTerminate();
}

std::vector<std::string> GlContext::TakeErrors() {
  for (GLenum e = glGetError(); e != GL_NO_ERROR; e = glGetError()) messages_.push_back(ErrorName(e));
  std::vector<std::string> out;
  out.swap(messages_);
  return out;
}

void GlContext::ThrowOnErrors(const std::string& where) {
  const auto errors = TakeErrors();
  if (errors.empty()) return;
  std::ostringstream s;
  s << "OpenGL errors during " << where << ":";
  for (const auto& e : errors) s << "\n  " << e;
  throw std::runtime_error(s.str());
}

}  // namespace photorig::viewer
