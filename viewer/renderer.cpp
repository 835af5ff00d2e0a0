#include "viewer/renderer.h"

#include <epoxy/gl.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <sstream>

#include "core/error.h"
#include "core/image_io.h"
#include "viewer/gl_texture.h"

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
    throw ShaderError("GLSL compile failed (" + name + (type == GL_VERTEX_SHADER ? ", vertex" : ", fragment") + "):\n" +
                      log);
  }
  return shader;
}

}  // namespace

const char* ToString(TexturePrecision precision) {
  switch (precision) {
    case TexturePrecision::kHalf:
      return "half";
    case TexturePrecision::kFloat:
      return "float";
    case TexturePrecision::kQuantised:
      return "quantised";
  }
  return "?";
}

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

// Uniform locations of one relighting program, looked up once when it is built.
struct Renderer::Uniforms {
  explicit Uniforms(GLuint p) {
    auto loc = [p](const char* name) { return glGetUniformLocation(p, name); };
    light = loc("u_light"), view = loc("u_view"), half = loc("u_half"), flat_fr = loc("u_flat_fr");
    flat_normal = loc("u_flat_normal"), kd = loc("u_kd"), ks = loc("u_ks"), n = loc("u_n");
    basis = loc("u_basis"), exposure = loc("u_exposure_scale"), residual_gain = loc("u_residual_gain");
    error_gain = loc("u_error_gain"), background = loc("u_background"), source_size = loc("u_source_size");
    intrinsics = loc("u_intrinsics"), sample_from_cam = loc("u_sample_from_cam");
    object_from_world = loc("u_object_from_world"), qoffset = loc("u_qoffset"), qscale = loc("u_qscale");
    ward = loc("u_ward"), lobe_kd = loc("u_lobe_kd"), lobe_ks = loc("u_lobe_ks"), lobe_n = loc("u_lobe_n");
  }
  GLint light, view, half, flat_fr, flat_normal, kd, ks, n, basis, exposure, residual_gain, error_gain, background,
      source_size, intrinsics, sample_from_cam, object_from_world, qoffset, qscale, ward, lobe_kd, lobe_ks, lobe_n;
};

namespace {

// Sampled intermediate → viewport (rows flipped: the intermediate holds GL rows bottom-up).
const char* const kPresentFragment = R"GLSL(#version 330 core
in vec2 v_uv;
out vec4 o_color;
uniform sampler2D u_image;
uniform int u_encode;  // 1: sRGB-encode in the shader (target cannot)
float Srgb(float v) {
  if (v <= 0.0) return 0.0;
  return v <= 0.0031308 ? v * 12.92 : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}
void main() {
  vec3 c = texture(u_image, vec2(v_uv.x, 1.0 - v_uv.y)).rgb;
  if (u_encode == 1) c = vec3(Srgb(c.r), Srgb(c.g), Srgb(c.b));
  o_color = vec4(c, 1.0);
}
)GLSL";

// Whether the bound draw framebuffer's colour buffer is sRGB (encodes on store when enabled).
bool DrawTargetIsSrgb() {
  GLint bound = 0;
  glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &bound);
  GLint encoding = GL_LINEAR;
  glGetFramebufferAttachmentParameteriv(GL_DRAW_FRAMEBUFFER, bound == 0 ? GL_BACK_LEFT : GL_COLOR_ATTACHMENT0,
                                        GL_FRAMEBUFFER_ATTACHMENT_COLOR_ENCODING, &encoding);
  while (glGetError() != GL_NO_ERROR) {
  }  // a driver without the query: treat as linear
  return encoding == GL_SRGB;
}

bool ShowsDisplayValues(DisplayMode mode) { return mode != DisplayMode::kResidual && mode != DisplayMode::kNormals; }

}  // namespace

Renderer::Renderer(PackedMaterial material, TexturePrecision precision) : material_(std::move(material)) {
  for (const PackedMaterial& part : material_.parts) parts_.push_back(std::make_unique<Renderer>(part, precision));
  const bool quantise = precision == TexturePrecision::kQuantised && BenefitsFromQuantisation(material_);
  const GLint internal = precision == TexturePrecision::kFloat ? GL_RGBA32F : GL_RGBA16F;
  textures_.resize(material_.planes.size());
  for (std::size_t i = 0; i < textures_.size(); ++i) {
    TextureSpec spec;
    spec.width = material_.width, spec.height = material_.height;
    // Normals stay 32-bit: with n up to 10^4, pow(N·H, n) turns a half-float normal's 5e-4
    // error into several 8-bit codes. (Flat samples never read this plane.)
    spec.internal_format = i == 0 ? GL_RGBA32F : internal;
    spec.format = GL_RGBA, spec.type = GL_FLOAT, spec.data = material_.planes[i].data();
    textures_[i] = UploadTexture(spec);
  }
  if (quantise) {
    QuantisedCoefficients q = QuantiseCoefficients(material_);
    for (const auto& texels : q.texels) {
      TextureSpec spec;
      spec.width = material_.width, spec.height = material_.height;
      spec.internal_format = GL_RGBA32UI, spec.format = GL_RGBA_INTEGER, spec.type = GL_UNSIGNED_INT;
      spec.data = texels.data();
      words_.push_back(UploadTexture(spec));  // integer textures: nearest only
    }
    qoffset_ = std::move(q.offset);
    qscale_ = std::move(q.scale);
    quantisation_error_ = q.max_error;
  }
  glGenVertexArrays(1, &vao_);
}

Renderer::~Renderer() {
  for (auto& [key, program] : programs_) glDeleteProgram(program.id);
  if (!textures_.empty()) glDeleteTextures(GLsizei(textures_.size()), textures_.data());
  if (!words_.empty()) glDeleteTextures(GLsizei(words_.size()), words_.data());
  for (int i = 0; i < 2; ++i) {
    if (inter_fbo_[i]) glDeleteFramebuffers(1, &inter_fbo_[i]);
    if (inter_tex_[i]) glDeleteTextures(1, &inter_tex_[i]);
  }
  if (present_program_) glDeleteProgram(present_program_);
  for (auto& [source, program] : combine_programs_) glDeleteProgram(program);
  if (sum_fbo_) glDeleteFramebuffers(1, &sum_fbo_);
  if (sum_tex_) glDeleteTextures(1, &sum_tex_);
  if (photo_) glDeleteTextures(1, &photo_);
  if (vao_) glDeleteVertexArrays(1, &vao_);
}

void Renderer::SetPhoto(const core::Image& photo) {
  PHOTORIG_CHECK_EQ(photo.channels(), 3);
  for (auto& part : parts_) part->SetPhoto(photo);
  TextureSpec spec;
  spec.width = photo.width(), spec.height = photo.height();
  spec.internal_format = GL_RGB16F, spec.format = GL_RGB, spec.type = GL_FLOAT, spec.data = photo.data();
  spec.filter = GL_LINEAR;
  photo_ = UploadTexture(spec, photo_);
}

const Renderer::Program& Renderer::GetProgram(const ShaderKey& key) {
  auto it = programs_.find(key);
  if (it != programs_.end()) return it->second;
  Program p;
  p.id = BuildProgram(RelightVertexShader(), RelightFragmentShader(key), key.ToString());
  glUseProgram(p.id);
  glUniform1i(glGetUniformLocation(p.id, "u_normal_mask"), 0);
  for (int i = 0; i < key.coefficient_planes; ++i) {
    const std::string name = "u_coef[" + std::to_string(i) + "]";
    glUniform1i(glGetUniformLocation(p.id, name.c_str()), 1 + i);
  }
  const int words_unit = 1 + key.coefficient_planes;
  for (int i = 0; i < key.quantised_words; ++i) {
    const std::string name = "u_words[" + std::to_string(i) + "]";
    glUniform1i(glGetUniformLocation(p.id, name.c_str()), words_unit + i);
  }
  glUniform1i(glGetUniformLocation(p.id, "u_photo"), words_unit + int(words_.size()));
  p.uniforms = std::make_shared<const Uniforms>(p.id);
  return programs_.emplace(key, std::move(p)).first->second;
}

int Renderer::CompileAll() {
  int count = 0;
  if (!parts_.empty()) {  // a blend draws with its parts' programs (and a combine pass built on use)
    for (auto& part : parts_) count += part->CompileAll();
    return count;
  }
  auto base = [&] {
    ShaderKey key;
    key.model = material_.model;
    key.coefficient_planes = material_.coefficient_planes();
    key.coefficients = material_.coefficients;
    return key;
  };
  // Geometry × normals × view × photo in the full mode (tone map and encoding varied along).
  for (Geometry g : {Geometry::kPlane, Geometry::kSphere})
    for (bool flat : {false, true})
      for (bool perspective : {false, true})
        for (bool photo : {false, true}) {
          ShaderKey key = base();
          key.flat = flat, key.per_pixel_view = perspective, key.geometry = g, key.photo = photo;
          key.naive = !flat && !photo;
          key.tone = static_cast<ToneMap>(count % 3);
          key.encode = (count / 3) % 2 == 0;
          GetProgram(key);
          ++count;
        }
  // The other display modes (the photo ones with a photo).
  for (DisplayMode mode :
       {DisplayMode::kPhong, DisplayMode::kResidual, DisplayMode::kNormals, DisplayMode::kPhoto, DisplayMode::kError}) {
    ShaderKey key = base();
    key.mode = mode;
    key.photo = mode == DisplayMode::kPhoto || mode == DisplayMode::kError;
    GetProgram(key);
    ++count;
  }
  // The quantised fetch, plane only.
  if (!words_.empty())
    for (bool flat : {false, true})
      for (bool perspective : {false, true}) {
        ShaderKey key = base();
        key.flat = flat, key.per_pixel_view = perspective, key.encode = false;
        key.quantised_words = int(words_.size());
        GetProgram(key);
        ++count;
      }
  return count;
}

void Renderer::Shade(const RenderSettings& settings, bool one_to_one, bool target_srgb, int x, int y, int width,
                     int height, float blend_weight) {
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
  key.mode = settings.mode;
  if (wants_photo && !key.photo) key.mode = DisplayMode::kFull;
  key.tone = settings.tone;
  // Encode on store where the target can (the naive baseline always encodes in the shader).
  const bool store_encodes =
      settings.srgb && settings.framebuffer_srgb && target_srgb && settings.hoist && ShowsDisplayValues(key.mode);
  key.encode = settings.srgb && !store_encodes;
  key.raw = blend_weight >= 0.0f;
  if (key.raw) key.encode = false;
  key.decode = material_.display_encoded && !key.raw;
  key.quantised_words = one_to_one && !words_.empty() && settings.hoist ? int(words_.size()) : 0;
  const Program& program = GetProgram(key);
  const Uniforms& u = *program.uniforms;
  last_shader_ = key.ToString();

  // One texel per pixel: nearest sampling reproduces the CPU render exactly; else bilinear.
  const GLint filter = one_to_one ? GL_NEAREST : GL_LINEAR;
  const GLint wrap = sphere ? GL_REPEAT : GL_CLAMP_TO_EDGE;
  if (filter != filter_ || wrap != wrap_) {
    for (GLuint t : textures_) SetTextureSampling(t, filter, wrap);
    filter_ = filter;
    wrap_ = wrap;
  }

  const std::array<float, 3> view = settings.view.value_or(material_.view);
  const std::array<float, 3> light = settings.light;
  // Once per frame, what is the same for every pixel (docs/viewer.md, "Performance").
  const FrameConstants k = ComputeFrameConstants(material_, light, view);

  glUseProgram(program.id);
  glUniform3fv(u.light, 1, light.data());
  glUniform3fv(u.view, 1, view.data());
  glUniform3fv(u.half, 1, k.half.data());
  glUniform3fv(u.flat_fr, 1, k.flat_fr.data());
  const std::array<float, 3> flat = material_.flat_normal.value_or(std::array<float, 3>{0, 0, 1});
  glUniform3fv(u.flat_normal, 1, flat.data());
  glUniform3fv(u.kd, 1, material_.lobe.kd.data());
  glUniform3fv(u.ks, 1, material_.lobe.ks.data());
  glUniform3fv(u.n, 1, material_.lobe.n.data());
  if (core::ModelInfo(material_.model).lobe == core::LobeKind::kWard) glUniform3fv(u.ward, 1, material_.ward.data());
  if (!material_.lobes.empty()) {  // multi-phong+srf: one lobe per label (4, padded)
    float lkd[12], lks[12], ln[12];
    for (int i = 0; i < 4; ++i)
      for (int c = 0; c < 3; ++c) {
        const Lobe& lobe = material_.lobes[std::min<std::size_t>(std::size_t(i), material_.lobes.size() - 1)];
        lkd[3 * i + c] = lobe.kd[c], lks[3 * i + c] = lobe.ks[c], ln[3 * i + c] = lobe.n[c];
      }
    glUniform3fv(u.lobe_kd, 4, lkd);
    glUniform3fv(u.lobe_ks, 4, lks);
    glUniform3fv(u.lobe_n, 4, ln);
  }
  glUniform1fv(u.basis, 9, k.basis.data());
  glUniform1f(u.exposure, std::exp2(settings.exposure_ev));
  glUniform1f(u.residual_gain, settings.residual_gain);
  glUniform1f(u.error_gain, settings.error_gain);
  std::array<float, 3> background = settings.background;  // a display value
  if (store_encodes)
    for (float& c : background) c = core::SrgbToLinear(c);
  glUniform3fv(u.background, 1, background.data());
  glUniform2f(u.source_size, float(material_.source_width), float(material_.source_height));
  if (material_.camera) {
    const PixelCamera& c = *material_.camera;
    glUniform4f(u.intrinsics, c.fx, c.fy, c.cx, c.cy);
    glUniformMatrix3fv(u.sample_from_cam, 1, GL_TRUE, c.sample_from_cam.data());
  }
  if (key.quantised_words > 0) {
    glUniform1fv(u.qoffset, GLsizei(qoffset_.size()), qoffset_.data());
    glUniform1fv(u.qscale, GLsizei(qscale_.size()), qscale_.data());
  }
  // object_from_world = Rx(pitch)^T · Ry(yaw)^T: the sphere spins under a fixed light.
  const float cy = std::cos(settings.sphere_yaw), sy = std::sin(settings.sphere_yaw);
  const float cp = std::cos(settings.sphere_pitch), sp = std::sin(settings.sphere_pitch);
  const float ry[9] = {cy, 0, -sy, 0, 1, 0, sy, 0, cy};  // Ry(yaw)^T, row-major
  const float rx[9] = {1, 0, 0, 0, cp, sp, 0, -sp, cp};  // Rx(pitch)^T, row-major
  float m[9];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      m[i * 3 + j] = ry[i * 3 + 0] * rx[0 * 3 + j] + ry[i * 3 + 1] * rx[1 * 3 + j] + ry[i * 3 + 2] * rx[2 * 3 + j];
  glUniformMatrix3fv(u.object_from_world, 1, GL_TRUE, m);

  for (std::size_t i = 0; i < textures_.size(); ++i) {
    glActiveTexture(GL_TEXTURE0 + GLenum(i));
    glBindTexture(GL_TEXTURE_2D, textures_[i]);
  }
  for (std::size_t i = 0; i < words_.size(); ++i) {
    glActiveTexture(GL_TEXTURE0 + GLenum(textures_.size() + i));
    glBindTexture(GL_TEXTURE_2D, words_[i]);
  }
  if (key.photo) {
    glActiveTexture(GL_TEXTURE0 + GLenum(textures_.size() + words_.size()));
    glBindTexture(GL_TEXTURE_2D, photo_);
  }
  glActiveTexture(GL_TEXTURE0);
  glViewport(x, y, width, height);
  glDisable(GL_BLEND);
  if (key.raw) {  // sum += weight · this part's output
    glEnable(GL_BLEND);
    glBlendColor(blend_weight, blend_weight, blend_weight, blend_weight);
    glBlendEquation(GL_FUNC_ADD);
    glBlendFunc(GL_CONSTANT_COLOR, GL_ONE);
  }
  glDisable(GL_DEPTH_TEST);
  DrawQuad(store_encodes && !key.raw);
  glDisable(GL_BLEND);
}

void Renderer::DrawQuad(bool encode_srgb) {
  if (encode_srgb)
    glEnable(GL_FRAMEBUFFER_SRGB);
  else
    glDisable(GL_FRAMEBUFFER_SRGB);
  glBindVertexArray(vao_);
  glDrawArrays(GL_TRIANGLE_STRIP, 0, 4);
  glBindVertexArray(0);
  glDisable(GL_FRAMEBUFFER_SRGB);
}

void Renderer::DrawBlend(const RenderSettings& settings, int x, int y, int width, int height,
                         const std::array<int, 4>* clip) {
  // The normal map and the photo are not sums: part 0's (every part holds the blend's normals).
  if (settings.mode == DisplayMode::kNormals || settings.mode == DisplayMode::kPhoto) {
    parts_[0]->Draw(settings, x, y, width, height, clip);
    return;
  }
  GLint target = 0;
  glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &target);
  if (!sum_fbo_ || sum_width_ != width || sum_height_ != height) {
    if (sum_fbo_) glDeleteFramebuffers(1, &sum_fbo_);
    TextureSpec spec;
    spec.width = width, spec.height = height;
    spec.internal_format = GL_RGBA32F, spec.format = GL_RGBA, spec.type = GL_FLOAT;
    sum_tex_ = UploadTexture(spec, sum_tex_);
    glGenFramebuffers(1, &sum_fbo_);
    glBindFramebuffer(GL_FRAMEBUFFER, sum_fbo_);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, sum_tex_, 0);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw ShaderError("blend sum framebuffer incomplete");
    sum_width_ = width, sum_height_ = height;
  }
  glBindFramebuffer(GL_FRAMEBUFFER, sum_fbo_);
  glDisable(GL_SCISSOR_TEST);
  glViewport(0, 0, width, height);
  glClearColor(0, 0, 0, 0);
  glClear(GL_COLOR_BUFFER_BIT);
  const bool sphere = settings.geometry == Geometry::kSphere;
  const bool one_to_one = !sphere && width == material_.width && height == material_.height;
  RenderSettings raw = settings;
  if (raw.mode == DisplayMode::kError) raw.mode = DisplayMode::kFull;
  for (std::size_t k = 0; k < parts_.size(); ++k)
    parts_[k]->Shade(raw, one_to_one, false, 0, 0, width, height, material_.weights[k]);
  // The combine pass into the caller's target.
  glBindFramebuffer(GL_FRAMEBUFFER, GLuint(target));
  const bool photo = settings.mode == DisplayMode::kError && parts_[0]->photo_ != 0;
  const DisplayMode mode = settings.mode == DisplayMode::kError && !photo ? DisplayMode::kFull : settings.mode;
  const std::string source = BlendCombineShader(mode, settings.tone, settings.srgb, photo, material_.display_encoded);
  auto it = combine_programs_.find(source);
  if (it == combine_programs_.end())
    it = combine_programs_.emplace(source, BuildProgram(RelightVertexShader(), source, "blend combine")).first;
  const GLuint program = it->second;
  glUseProgram(program);
  glUniform1i(glGetUniformLocation(program, "u_sum"), 0);
  glUniform1i(glGetUniformLocation(program, "u_photo"), 1);
  glUniform2i(glGetUniformLocation(program, "u_origin"), x, y);
  const std::array<float, 3>& bg = settings.background;
  glUniform3f(glGetUniformLocation(program, "u_background"), bg[0], bg[1], bg[2]);
  glUniform1f(glGetUniformLocation(program, "u_exposure_scale"), std::exp2(settings.exposure_ev));
  glUniform1f(glGetUniformLocation(program, "u_residual_gain"), settings.residual_gain);
  glUniform1f(glGetUniformLocation(program, "u_error_gain"), settings.error_gain);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, sum_tex_);
  if (photo) {
    glActiveTexture(GL_TEXTURE1);
    glBindTexture(GL_TEXTURE_2D, parts_[0]->photo_);
    glActiveTexture(GL_TEXTURE0);
  }
  glViewport(x, y, width, height);
  if (clip) {
    glEnable(GL_SCISSOR_TEST);
    glScissor((*clip)[0], (*clip)[1], (*clip)[2], (*clip)[3]);
  }
  glDisable(GL_BLEND);
  DrawQuad(false);
  glDisable(GL_SCISSOR_TEST);
  last_shader_ = "blend of " + std::to_string(parts_.size()) + " parts: " + parts_[0]->last_shader();
}

void Renderer::Present(bool srgb_texture, bool target_srgb, bool encode, int x, int y, int width, int height) {
  if (!present_program_) {
    present_program_ = BuildProgram(RelightVertexShader(), kPresentFragment, "present");
    present_texture_loc_ = glGetUniformLocation(present_program_, "u_image");
    present_encode_loc_ = glGetUniformLocation(present_program_, "u_encode");
  }
  glUseProgram(present_program_);
  glUniform1i(present_texture_loc_, 0);
  // An sRGB intermediate samples as linear light (filtered in linear space): store-encode it
  // again, or encode in the shader where the target cannot. A raw one is copied as it is.
  const bool store_encodes = srgb_texture && target_srgb;
  glUniform1i(present_encode_loc_, srgb_texture && !store_encodes && encode ? 1 : 0);
  glActiveTexture(GL_TEXTURE0);
  glBindTexture(GL_TEXTURE_2D, inter_tex_[srgb_texture ? 1 : 0]);
  glViewport(x, y, width, height);
  glDisable(GL_BLEND);
  DrawQuad(store_encodes);
}

void Renderer::Draw(const RenderSettings& settings, int x, int y, int width, int height,
                    const std::array<int, 4>* clip) {
  if (!parts_.empty()) {
    DrawBlend(settings, x, y, width, height, clip);
    return;
  }
  // The scissor applies to the target's pass only (not to the intermediate's).
  auto scissor = [clip](bool on) {
    if (on && clip) {
      glEnable(GL_SCISSOR_TEST);
      glScissor((*clip)[0], (*clip)[1], (*clip)[2], (*clip)[3]);
    } else {
      glDisable(GL_SCISSOR_TEST);
    }
  };
  const bool sphere = settings.geometry == Geometry::kSphere;
  const bool one_to_one = !sphere && width == material_.width && height == material_.height;
  const bool target_srgb = DrawTargetIsSrgb();
  const bool upscale = !sphere && !one_to_one && settings.shade_at_material_size &&
                       std::int64_t(width) * height > std::int64_t(material_.width) * material_.height;
  if (!upscale) {
    scissor(true);
    Shade(settings, one_to_one, target_srgb, x, y, width, height);
    scissor(false);
    return;
  }
  scissor(false);
  // Shade once per material texel into the intermediate, then one bilinear draw to the viewport.
  GLint target = 0;
  glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &target);
  const bool srgb_inter =
      settings.srgb && settings.framebuffer_srgb && settings.hoist && ShowsDisplayValues(settings.mode);
  const int i = srgb_inter ? 1 : 0;
  if (!inter_fbo_[i]) {
    TextureSpec spec;
    spec.width = material_.width, spec.height = material_.height;
    spec.internal_format = srgb_inter ? GL_SRGB8_ALPHA8 : GL_RGBA8;
    spec.filter = GL_LINEAR;
    inter_tex_[i] = UploadTexture(spec);
    glGenFramebuffers(1, &inter_fbo_[i]);
    glBindFramebuffer(GL_FRAMEBUFFER, inter_fbo_[i]);
    glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_TEXTURE_2D, inter_tex_[i], 0);
    if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      throw ShaderError("intermediate framebuffer incomplete");
  }
  glBindFramebuffer(GL_FRAMEBUFFER, inter_fbo_[i]);
  Shade(settings, true, srgb_inter, 0, 0, material_.width, material_.height);
  glBindFramebuffer(GL_FRAMEBUFFER, GLuint(target));
  scissor(true);
  Present(srgb_inter, target_srgb, settings.srgb, x, y, width, height);
  scissor(false);
}

OffscreenTarget::OffscreenTarget(int width, int height, TargetFormat format)
    : width_(width), height_(height), format_(format) {
  TextureSpec spec;
  spec.width = width, spec.height = height;
  spec.internal_format = format == TargetFormat::kFloat   ? GL_RGBA32F
                         : format == TargetFormat::kSrgb8 ? GL_SRGB8_ALPHA8
                                                          : GL_RGBA8;
  spec.type = format == TargetFormat::kFloat ? GL_FLOAT : GL_UNSIGNED_BYTE;
  color_ = UploadTexture(spec);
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
  if (format_ == TargetFormat::kFloat) {
    glReadPixels(0, 0, width_, height_, GL_RGBA, GL_FLOAT, rgba.data());
  } else {  // the stored codes, not decoded
    std::vector<unsigned char> codes(rgba.size());
    glReadPixels(0, 0, width_, height_, GL_RGBA, GL_UNSIGNED_BYTE, codes.data());
    for (std::size_t i = 0; i < codes.size(); ++i) rgba[i] = float(codes[i]) / 255.0f;
  }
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
