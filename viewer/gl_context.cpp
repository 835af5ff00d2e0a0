#include "viewer/gl_context.h"

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <epoxy/egl.h>
#include <epoxy/gl.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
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

namespace {

bool HaveDisplay() {
  const char* x11 = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  return (x11 != nullptr && *x11 != '\0') || (wayland != nullptr && *wayland != '\0');
}

std::string EglError(const char* step) {
  std::ostringstream s;
  s << step << " failed (EGL error 0x" << std::hex << eglGetError() << ")";
  return s.str();
}

}  // namespace

std::unique_ptr<GlContext> GlContext::Create(const GlContextOptions& options, std::string* why) {
  std::string reason;
  if (!options.IsValid(&reason)) {
    if (why) *why = reason;
    return nullptr;
  }
  if (options.visible) return CreateGlfw(options, why);
  const char* forced = std::getenv("PHOTORIG_GL");
  const std::string force = forced ? forced : "";
  if (force == "egl") return CreateEgl(options, why);
  if (force == "glfw") return CreateGlfw(options, why);
  // Offscreen: EGL first without a display, GLFW first with one; the other if that fails.
  const bool egl_first = !HaveDisplay();
  std::string first_why, second_why;
  auto context = egl_first ? CreateEgl(options, &first_why) : CreateGlfw(options, &first_why);
  if (context) return context;
  context = egl_first ? CreateGlfw(options, &second_why) : CreateEgl(options, &second_why);
  if (context) return context;
  if (why)
    *why = egl_first ? "EGL surfaceless: " + first_why + "; GLFW: " + second_why
                     : "GLFW: " + first_why + "; EGL surfaceless: " + second_why;
  return nullptr;
}

std::unique_ptr<GlContext> GlContext::CreateEgl(const GlContextOptions& options, std::string* why) {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return nullptr;
  };
  // The platform is a client extension: query it before asking for the display.
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (!client || !std::strstr(client, "EGL_MESA_platform_surfaceless"))
    return fail("libEGL has no EGL_MESA_platform_surfaceless (Mesa's libegl-mesa0 provides it)");
  EGLDisplay display = eglGetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  if (display == EGL_NO_DISPLAY) return fail(EglError("eglGetPlatformDisplay(EGL_PLATFORM_SURFACELESS_MESA)"));
  EGLint major = 0, minor = 0;
  if (!eglInitialize(display, &major, &minor)) return fail(EglError("eglInitialize (no Mesa driver?)"));
  if (!eglBindAPI(EGL_OPENGL_API)) return fail(EglError("eglBindAPI(EGL_OPENGL_API)"));
  const EGLint config_attributes[] = {EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
  EGLConfig config = nullptr;
  EGLint configs = 0;
  if (!eglChooseConfig(display, config_attributes, &config, 1, &configs) || configs < 1)
    config = nullptr;  // EGL_KHR_no_config_context: a context without a config
  const EGLint context_attributes[] = {EGL_CONTEXT_MAJOR_VERSION,
                                       3,
                                       EGL_CONTEXT_MINOR_VERSION,
                                       3,
                                       EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                       EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                                       EGL_CONTEXT_OPENGL_DEBUG,
                                       options.debug ? EGL_TRUE : EGL_FALSE,
                                       EGL_NONE};
  EGLContext egl = eglCreateContext(display, config, EGL_NO_CONTEXT, context_attributes);
  if (egl == EGL_NO_CONTEXT) return fail(EglError("eglCreateContext (OpenGL 3.3 core)"));
  if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, egl)) {
    eglDestroyContext(display, egl);
    return fail(EglError("eglMakeCurrent without a surface"));
  }
  std::unique_ptr<GlContext> context(new GlContext());
  context->egl_display_ = display;
  context->egl_context_ = egl;
  context->backend_ = "EGL surfaceless";
  context->Finish(options);
  return context;
}

std::unique_ptr<GlContext> GlContext::CreateGlfw(const GlContextOptions& options, std::string* why) {
  glfwSetErrorCallback(GlfwError);
  g_glfw_error.clear();
  // An X server that resets when its last client leaves (Xvfb without -noreset) refuses
  // connections for a moment: retry briefly before giving up.
  bool initialised = glfwInit() == GLFW_TRUE;
  for (int attempt = 0; attempt < 5 && !initialised && HaveDisplay(); ++attempt) {
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    initialised = glfwInit() == GLFW_TRUE;
  }
  if (!initialised) {
    if (why) *why = "cannot initialise GLFW (no display? run under `xvfb-run -a`): " + g_glfw_error;
    return nullptr;
  }
  ++g_glfw_users;
  std::unique_ptr<GlContext> context(new GlContext());
  context->glfw_ = true;
  context->backend_ = "GLFW";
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
  context->Finish(options);
  return context;
}

void GlContext::Finish(const GlContextOptions& options) {
  const auto* renderer = reinterpret_cast<const char*>(glGetString(GL_RENDERER));
  const auto* version = reinterpret_cast<const char*>(glGetString(GL_VERSION));
  renderer_ = renderer ? renderer : "?";
  version_ = version ? version : "?";
  glGetIntegerv(GL_MAX_TEXTURE_SIZE, &max_texture_size_);
  if (options.debug && (epoxy_gl_version() >= 43 || epoxy_has_gl_extension("GL_KHR_debug"))) {
    glEnable(GL_DEBUG_OUTPUT);
    glEnable(GL_DEBUG_OUTPUT_SYNCHRONOUS);
    glDebugMessageCallback(DebugCallback, this);
    debug_output_ = true;
  }
  while (glGetError() != GL_NO_ERROR) {
  }
}

void GlContext::MakeCurrent() const {
  if (egl_context_)
    eglMakeCurrent(static_cast<EGLDisplay>(egl_display_), EGL_NO_SURFACE, EGL_NO_SURFACE,
                   static_cast<EGLContext>(egl_context_));
  else
    glfwMakeContextCurrent(window_);
}

GlContext::~GlContext() {
  if (egl_context_) {
    auto* display = static_cast<EGLDisplay>(egl_display_);
    eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(display, static_cast<EGLContext>(egl_context_));
  }
  if (window_) glfwDestroyWindow(window_);
  if (glfw_ && --g_glfw_users == 0) glfwTerminate();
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
