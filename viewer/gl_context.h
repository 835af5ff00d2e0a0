#pragma once
// An OpenGL 3.3 core context through GLFW (a window, hidden for offscreen work) with GL
// errors collected from KHR_debug where the driver has it and from glGetError otherwise.
// Only viewer/ includes this; no GL or GLFW header leaks out of it.

#include <memory>
#include <string>
#include <vector>

struct GLFWwindow;

namespace photorig::viewer {

struct GlContextOptions {
  int width = 640;  // window size in screen pixels, >= 1
  int height = 480;
  bool visible = false;  // false: a hidden window, for snapshots and benchmarks
  bool debug = true;     // request a debug context and install the KHR_debug callback
  bool vsync = false;    // swap interval 1 (interactive use)
  std::string title = "photorig view";
  // Offscreen contexts (visible false): Mesa's EGL surfaceless platform where there is no
  // display (DISPLAY and WAYLAND_DISPLAY unset) or where a hidden GLFW window cannot be made;
  // a hidden GLFW window otherwise. PHOTORIG_GL=egl or glfw in the environment forces one.
  // An EGL context has no window (window() is nullptr): draw into framebuffer objects.
  bool IsValid(std::string* why) const;
};

class GlContext {
 public:
  // A current context, or nullptr with *why when none can be created (no display, no GL 3.3).
  static std::unique_ptr<GlContext> Create(const GlContextOptions& options, std::string* why);
  ~GlContext();
  GlContext(const GlContext&) = delete;
  GlContext& operator=(const GlContext&) = delete;

  GLFWwindow* window() const { return window_; }
  // How the context was made: "EGL surfaceless" or "GLFW".
  const std::string& backend() const { return backend_; }
  void MakeCurrent() const;
  const std::string& renderer() const { return renderer_; }  // GL_RENDERER, e.g. "llvmpipe (LLVM 15.0.6, 256 bits)"
  const std::string& version() const { return version_; }    // GL_VERSION
  int max_texture_size() const { return max_texture_size_; }
  bool has_debug_output() const { return debug_output_; }

  // GL errors (glGetError) and KHR_debug messages of type error since the last call.
  std::vector<std::string> TakeErrors();
  // Throws std::runtime_error listing them when there are any; `where` names the step.
  void ThrowOnErrors(const std::string& where);

  // Internal: the KHR_debug callback appends here.
  void AddMessage(std::string message) { messages_.push_back(std::move(message)); }

 private:
  GlContext() = default;
  static std::unique_ptr<GlContext> CreateGlfw(const GlContextOptions& options, std::string* why);
  static std::unique_ptr<GlContext> CreateEgl(const GlContextOptions& options, std::string* why);
  void Finish(const GlContextOptions& options);  // renderer, limits and debug output, once current
  GLFWwindow* window_ = nullptr;
  bool glfw_ = false;            // counted in GLFW's users (glfwTerminate with the last)
  void* egl_display_ = nullptr;  // EGLDisplay / EGLContext (no EGL header here)
  void* egl_context_ = nullptr;
  std::string backend_;
  std::string renderer_, version_;
  int max_texture_size_ = 0;
  bool debug_output_ = false;
  std::vector<std::string> messages_;
};

}  // namespace photorig::viewer
