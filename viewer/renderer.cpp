#include "viewer/renderer.h"

#include <epoxy/gl.h>

#include <cmath>
#include <sstream>

#include "core/error.h"

namespace photorig::viewer {
namespace {

std::string ShaderLog(GLuint shader) {
  GLint length = 0;
  glGetShaderiv(shader, GL_INFO_LOG_LENGTH, &length);
  std::string log(std::size_t(std::max(length, 1)), '\0');
  glGetShaderInfoLog(shader, length, nullptr, log.data());
  return log.c_str();
}

std::string ProgramLog(GLuint program) {
  GLint length = 0;
  glGetProgramiv(program, GL_INFO_LOG_LENGTH, &length);
  std::string log(std::size_t(std::max(length, 1)), '\0');
  glGetProgramInfoLog(program, length, nullptr, log.data());
  return log.c_str();
}

GLuint Compile(GLenum type, const std::string& source, const std::string& name) {
  const GLuint shader = glCreateShader(type);
  const char* text = source.c_str();
  glShaderSource(shader, 1, &text, nullptr);
  glCompileShader(shader);
  GLint ok = GL_FALSE;
  glGetShaderiv(shader, GL_COMPILE_STATUS, &ok);
  if (ok != GL_TRUE) {
    const std::string log = ShaderLog(shader);
    glDeleteShader(shader);
    throw ShaderError("GLSL compile failed (" + name + (type == GL_VERTEX_SHADER ? ", vertex" : ", fragment") +
                      "):\n" + log);
  }
  return shader;
}

void SetFilter(const std::vector<GLuint>& textures, GLint filter, GLint wrap_s) {
  for (GLuint t : textures) {
    glBindTexture(GL_TEXTURE_2D, t);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, filter);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, filter);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, wrap_s);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  }
}

}  // namespace

const char* ToString(TexturePrecision precision) { return precision == TexturePrecision::kHalf ? "half" : "float"; }

unsigned int BuildProgram(const std::string& vertex, const std::string& fragment, const std::string& name) {
  const GLuint vs = Compile(GL_VERTEX_SHADER, vertex, name);
  GLuint fs = 0;
  try {
    fs = Compile(GL_FRAGMENT_SHADER, fragment, name);
  } catch (...) {
    glDeleteShader(vs);
    throw;
  }
  const GLuint program = glCreateProgram();
  glAttachShader(program, vs);
  glAttachShader(program, fs);
  glLinkProgram(program);
  glDeleteShader(vs);
  glDeleteShader(fs);
  GLint ok = GL_FALSE;
  glGetProgramiv(program, GL_LINK_STATUS, &ok);
  if (ok != GL_TRUE) {
    const std::string log = ProgramLog(program);
    glDeleteProgram(program);
    throw ShaderError("GLSL link failed (" + name + "):\n" + log);
  }
  return program;
}

Renderer::Renderer(PackedMaterial material, TexturePrecision precision) : material_(std::move(material)) {
  const GLint internal = precision == TexturePrecision::kHalf ? GL_RGBA16F : GL_RGBA32F;
  textures_.resize(material_.planes.size());
  glGenTextures(GLsizei(textures_.size()), textures_.data());
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  for (std::size_t i = 0; i < textures_.size(); ++i) {
    glBindTexture(GL_TEXTURE_2D, textures_[i]);
    glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
    // Normals stay 32-bit: with n up to 10^4, pow(N·H, n) turns a half-float normal's 5e-4
    // error into several 8-bit codes. (Flat samples never read this plane.)
    glTexImage2D(GL_TEXTURE_2D, 0, i == 0 ? GL_RGBA32F : internal, material_.width, material_.height, 0, GL_RGBA, GL_FLOAT,
                 material_.planes[i].data());
  }
  glGenVertexArrays(1, &vao_);
}

Renderer::~Renderer() {
  for (auto& [key, program] : programs_) glDeleteProgram(program);
  if (!textures_.empty()) glDeleteTextures(GLsizei(textures_.size()), textures_.data());
  if (photo_) glDeleteTextures(1, &photo_);
  if (vao_) glDeleteVertexArrays(1, &vao_);
}

void Renderer::SetPhoto(const core::Image& photo) {
  PHOTORIG_CHECK_EQ(photo.channels(), 3);
  if (!photo_) glGenTextures(1, &photo_);
  glBindTexture(GL_TEXTURE_2D, photo_);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTexImage2D(GL_TEXTURE_2D, 0, GL_RGB16F, photo.width(), photo.height(), 0, GL_RGB, GL_FLOAT, photo.data());
}

unsigned int Renderer::Program(const ShaderKey& key) {
  auto it = programs_.find(key);
  if (it != programs_.end()) return it->second;
  const GLuint program = BuildProgram(RelightVertexShader(), RelightFragmentShader(key), key.ToString());
  glUseProgram(program);
  glUniform1i(glGetUniformLocation(program, "u_normal_mask"), 0);
  for (int i = 0; i < key.coefficient_planes; ++i) {
    const std::string name = "u_coef[" + std::to_string(i) + "]";
    glUniform1i(glGetUniformLocation(program, name.c_str()), 1 + i);
  }
  glUniform1i(glGetUniformLocation(program, "u_photo"), 1 + key.coefficient_planes);
  programs_.emplace(key, program);
  return program;
}

int Renderer::CompileAll() {
  int count = 0;
  for (Geometry g : {Geometry::kPlane, Geometry::kSphere})
    for (bool flat : {false, true})
      for (bool perspective : {false, true})
        for (bool photo : {false, true}) {
          ShaderKey key{material_.model, material_.coefficient_planes(), material_.coefficients, flat, perspective, g, photo, !flat && !photo};
          Program(key);
          ++count;
        }
  return count;
}

void Renderer::Draw(const RenderSettings& settings, int x, int y, int width, int height) {
  const bool sphere = settings.geometry == Geometry::kSphere;
  const bool wants_photo = settings.mode == DisplayMode::kPhoto || settings.mode == DisplayMode::kError;
  ShaderKey key;
  key.model = material_.model;
  key.coefficient_planes = material_.coefficient_planes();
  key.coefficients = material_.coefficients;
  key.flat = material_.flat_normal.has_value() && !sphere && settings.hoist;
  key.naive = !settings.hoist;
  key.per_pixel_view = material_.camera.has_value() && !settings.view && !sphere;
  key.geometry = settings.geometry;
  key.photo = wants_photo && photo_ != 0;
  const GLuint program = Program(key);

  // One texel per pixel: nearest sampling reproduces the CPU render exactly; else bilinear.
  const bool one_to_one = !sphere && width == material_.width && height == material_.height;
  const GLint filter = one_to_one ? GL_NEAREST : GL_LINEAR;
  const GLint wrap = sphere ? GL_REPEAT : GL_CLAMP_TO_EDGE;
  if (filter != filter_ || wrap != wrap_) {
    SetFilter(textures_, filter, wrap);
    filter_ = filter;
    wrap_ = wrap;
  }

  const std::array<float, 3> view = settings.view.value_or(material_.view);
  const std::array<float, 3> light = settings.light;
  // Once per frame, what is the same for every pixel (docs/viewer.md, "Performance").
  const FrameConstants k = ComputeFrameConstants(material_, light, view);

  glUseProgram(program);
  auto loc = [&](const char* name) { return glGetUniformLocation(program, name); };
  glUniform3fv(loc("u_light"), 1, light.data());
  glUniform3fv(loc("u_view"), 1, view.data());
  glUniform3fv(loc("u_half"), 1, k.half.data());
  glUniform3fv(loc("u_flat_fr"), 1, k.flat_fr.data());
  const std::array<float, 3> flat = material_.flat_normal.value_or(std::array<float, 3>{0, 0, 1});
  glUniform3fv(loc("u_flat_normal"), 1, flat.data());
  glUniform3fv(loc("u_kd"), 1, material_.lobe.kd.data());
  glUniform3fv(loc("u_ks"), 1, material_.lobe.ks.data());
  glUniform3fv(loc("u_n"), 1, material_.lobe.n.data());
  glUniform1fv(loc("u_basis"), 9, k.basis.data());
  glUniform1i(loc("u_mode"), static_cast<int>(settings.mode));
  glUniform1f(loc("u_exposure_scale"), std::exp2(settings.exposure_ev));
  glUniform1i(loc("u_tonemap"), static_cast<int>(settings.tone));
  glUniform1i(loc("u_encode"), settings.srgb ? 1 : 0);
  glUniform1f(loc("u_residual_gain"), settings.residual_gain);
  glUniform1f(loc("u_error_gain"), settings.error_gain);
  glUniform3fv(loc("u_background"), 1, settings.background.data());
  glUniform2f(loc("u_source_size"), float(material_.source_width), float(material_.source_height));
  if (material_.camera) {
    const PixelCamera& c = *material_.camera;
    glUniform4f(loc("u_intrinsics"), c.fx, c.fy, c.cx, c.cy);
    glUniformMatrix3fv(loc("u_sample_from_cam"), 1, GL_TRUE, c.sample_from_cam.data());
  }
  // object_from_world = Rx(pitch)^T · Ry(yaw)^T: the sphere spins under a fixed light.
  const float cy = std::cos(settings.sphere_yaw), sy = std::sin(settings.sphere_yaw);
  const float cp = std::cos(settings.sphere_pitch), sp = std::sin(settings.sphere_pitch);
  const float ry[9] = {cy, 0, -sy, 0, 1, 0, sy, 0, cy};  // Ry(yaw)^T, row-major
  const float rx[9] = {1, 0, 0, 0, cp, sp, 0, -sp, cp};  // Rx(pitch)^T, row-major
  float m[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m[i * 3 + j] = ry[i * 3 + 0] * rx[0 * 3 + j] + ry[i * 3 + 1] * rx[1 * 3 + j] + ry[i * 3 + 2] * rx[2 * 3 + j];
  glUniformMatrix3fv(loc("u_object_from_world"), 1, GL_TRUE, m);

  for (std::size_t i = 0; i < textures_.size(); ++i) {
    glActiveTexture(GL_TEXTURE0 + GLenum(i));
    glBindTexture(GL_TEXTURE_2D, textures_[i]);
  }
  if (key.photo) {
    glActiveTexture(GL_TEXTURE0 + GLenum(textures_.size()));
    glBindTexture(GL_TEXTURE_2D, photo_);
  }
  glActiveTexture(GL_TEXTURE0);
  glViewport(x, y, width, height);
  glDisable(GL_BLEND);
  glDisable(GL_DEPTH_TEST);
  glBindVertexArray(vao_);
  glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  glBindVertexArray(0);
}

OffscreenTarget::OffscreenTarget(int width, int height, bool float_color) : width_(width), height_(height) {
  PHOTORIG_CHECK_GE(width, 1);
  PHOTORIG_CHECK_GE(height, 1);
  glGenTextures(1, &color_);
  glBindTexture(GL_TEXTURE_2D, color_);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, 0);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTexParameteri(GL_TEXTURE_2D, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glTexImage2D(GL_TEXTURE_2D, 0, float_color ? GL_RGBA32F : GL_RGBA8, width, height, 0, GL_RGBA,
               float_color ? GL_FLOAT : GL_UNSIGNED_BYTE, nullptr);
  glGenFramebuffers(1, &fbo_);
  glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, color_, 0);
  const GLenum status = glCheckFramebufferStatus(GL_FRAMEBUFFER);
  if (status != GL_FRAMEBUFFER_COMPLETE) {
    std::ostringstream s;
    s << "offscreen framebuffer " << width << "x" << height << " incomplete (status 0x" << std::hex << status << ")";
    throw ShaderError(s.str());
  }
}

OffscreenTarget::~OffscreenTarget() {
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (fbo_) glDeleteFramebuffers(1, &fbo_);
  if (color_) glDeleteTextures(1, &color_);
}

void OffscreenTarget::Bind() const {
  glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  glViewport(0, 0, width_, height_);
}

core::Image OffscreenTarget::ReadRgb() const {
  glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  std::vector<float> rgba(std::size_t(width_) * height_ * 4);
  glReadPixels(0, 0, width_, height_, GL_RGBA, GL_FLOAT, rgba.data());
  core::Image out(width_, height_, 3);
  for (int y = 0; y < height_; ++y) {
    const float* row = &rgba[std::size_t(height_ - 1 - y) * width_ * 4];  // GL rows go bottom-up
    for (int x = 0; x < width_; ++x)
      for (int c = 0; c < 3; ++c) {
        const float v = row[x * 4 + c];
        out.at(x, y, c) = std::isfinite(v) ? v : 0.0f;
      }
  }
  return out;
}

}  // namespace photorig::viewer
