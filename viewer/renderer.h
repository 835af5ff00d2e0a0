#pragma once
// The relighting renderer: a packed material's textures, one compiled program per shader
// specialisation (built on first use, compile and link logs checked), and the draw call.
// Needs a current GL context (GlContext); GL handles are plain unsigned ints here so that no
// GL header leaks out of viewer/.

#include <array>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/image.h"
#include "viewer/material_layout.h"
#include "viewer/shaders.h"

namespace photorig::viewer {

// RGBA16F or RGBA32F coefficient maps (the normal map is always RGBA32F), or kQuantised:
// 14-bit fixed point, nine coefficients to one RGBA32UI texel (QuantisedCoefficients; one
// fetch for the paper's model, 16 instead of 24 bytes per pixel), used where the shader
// samples one texel per pixel, with RGBA16F maps for the other paths (sphere, filtered
// resampling); models with fewer than 4 coefficients keep their one RGBA16F plane. On Mesa's
// llvmpipe an RGBA32UI fetch costs about as much as three RGBA16F ones (docs/benchmarks.md,
// "Viewer"), so kHalf stays the interactive default.
enum class TexturePrecision { kHalf, kFloat, kQuantised };
const char* ToString(TexturePrecision precision);

struct RenderSettings {
  std::array<float, 3> light = {0, 0, 1};  // unit; plane: sample frame, sphere: display frame
  // View vector; nullopt = the material's ("view" param, or per pixel with a "camera").
  std::optional<std::array<float, 3>> view;
  DisplayMode mode = DisplayMode::kFull;
  Geometry geometry = Geometry::kPlane;
  float exposure_ev = 0.0f;  // output × 2^EV before tone mapping
  ToneMap tone = ToneMap::kClamp;
  bool srgb = true;                             // sRGB-encode the output (display values)
  float residual_gain = 1.0f;                   // kResidual: 0.5 + gain · s·H
  float error_gain = 4.0f;                      // kError: |f − photo| × gain
  std::array<float, 3> background = {0, 0, 0};  // off the mask and off the geometry
  float sphere_yaw = 0.0f;                      // radians, spins the sphere about its vertical axis
  float sphere_pitch = 0.0f;                    // radians, tilts it
  bool hoist = true;                            // false: H, f_r and bases per pixel (benchmark baseline)
  // Plane, viewport larger than the material: shade at the material's own size into a texture
  // and draw that scaled (bilinear) to the viewport, instead of shading every viewport pixel
  // from bilinearly sampled maps. Interactive viewer and benchmark; snapshots shade per pixel.
  bool shade_at_material_size = false;
  // Let the framebuffer sRGB-encode on store (GL_FRAMEBUFFER_SRGB) when the bound target is
  // sRGB-capable and the mode shows display values; else the shader encodes (a pow per channel).
  bool framebuffer_srgb = true;
};

// A program specialisation failed to compile or link, or GL reported an error.
class ShaderError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Compiles vertex + fragment sources; throws ShaderError with the info logs on failure.
unsigned int BuildProgram(const std::string& vertex, const std::string& fragment, const std::string& name);

class Renderer {
 public:
  Renderer(PackedMaterial material, TexturePrecision precision);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  const PackedMaterial& material() const { return material_; }
  // Photo for kPhoto / kError (linear RGB, any size; sampled with the material's uv).
  void SetPhoto(const core::Image& photo);
  bool has_photo() const { return photo_ != 0; }

  // Draws into the bound draw framebuffer's viewport (x, y, width, height), GL window
  // coordinates. Leaves GL_FRAMEBUFFER_SRGB disabled and the target framebuffer bound.
  // `clip` (x, y, width, height): only those target pixels are written (a zoomed view whose
  // viewport reaches past its pane); the scissor test is left disabled.
  void Draw(const RenderSettings& settings, int x, int y, int width, int height,
            const std::array<int, 4>* clip = nullptr);
  // The specialisation the last Draw used (ShaderKey::ToString), for reports.
  const std::string& last_shader() const { return last_shader_; }
  // Max quantisation error of the coefficients (kQuantised), 0 otherwise.
  float quantisation_error() const { return quantisation_error_; }
  // Compiles every specialisation this material can use (tests; catches shader bugs early).
  int CompileAll();

 private:
  struct KeyLess {
    bool operator()(const ShaderKey& a, const ShaderKey& b) const { return a.ToString() < b.ToString(); }
  };
  struct Uniforms;  // locations, looked up once per program (renderer.cpp)
  struct Program {
    unsigned int id = 0;
    std::shared_ptr<const Uniforms> uniforms;
  };
  const Program& GetProgram(const ShaderKey& key);
  // One relighting pass into the bound framebuffer; `target_srgb`: it encodes on store.
  // blend_weight >= 0: a blend's part, its raw output added × blend_weight (ShaderKey::raw).
  void Shade(const RenderSettings& settings, bool one_to_one, bool target_srgb, int x, int y, int width, int height,
             float blend_weight = -1.0f);
  // A blend: its parts' raw outputs summed with their weights into an RGBA32F target, then one
  // combine pass (BlendCombineShader) into the bound framebuffer.
  void DrawBlend(const RenderSettings& settings, int x, int y, int width, int height, const std::array<int, 4>* clip);
  // The full-screen quad with the bound program, the framebuffer's sRGB encoding on store on
  // or off; leaves it off.
  void DrawQuad(bool encode_srgb);
  // Draws the intermediate texture scaled into the bound framebuffer (rows flipped back).
  void Present(bool srgb_texture, bool target_srgb, bool encode, int x, int y, int width, int height);

  PackedMaterial material_;
  std::vector<unsigned int> textures_;  // plane 0 (normal, mask), then the coefficient planes
  std::vector<unsigned int> words_;     // kQuantised: the RGBA32UI texels
  std::vector<float> qoffset_, qscale_;
  float quantisation_error_ = 0;
  unsigned int photo_ = 0;
  unsigned int vao_ = 0;
  std::map<ShaderKey, Program, KeyLess> programs_;
  int filter_ = -1;  // current GL_TEXTURE_MIN/MAG_FILTER of the maps
  int wrap_ = -1;
  // Intermediate targets at the material's size (shade_at_material_size): [0] RGBA8 for raw
  // display values, [1] SRGB8_ALPHA8 for encoded-on-store output.
  unsigned int inter_fbo_[2] = {0, 0}, inter_tex_[2] = {0, 0};
  unsigned int present_program_ = 0;
  int present_texture_loc_ = -1, present_encode_loc_ = -1;
  std::string last_shader_;
  // blend: one renderer per part, the sum target and the combine programs (by shader source).
  std::vector<std::unique_ptr<Renderer>> parts_;
  unsigned int sum_fbo_ = 0, sum_tex_ = 0;
  int sum_width_ = 0, sum_height_ = 0;
  std::map<std::string, unsigned int> combine_programs_;
};

// An offscreen colour target's format: RGBA32F (snapshots: no quantisation before the file),
// RGBA8 (a plain window framebuffer) or SRGB8_ALPHA8 (an sRGB-capable window framebuffer, the
// one the viewer asks for; the renderer lets it encode on store).
enum class TargetFormat { kFloat, kRgba8, kSrgb8 };

// An offscreen colour target. ReadRgb() returns its pixels top row first (8-bit targets: the
// stored codes / 255, i.e. display values).
class OffscreenTarget {
 public:
  OffscreenTarget(int width, int height, TargetFormat format);
  OffscreenTarget(int width, int height, bool float_color = true)
      : OffscreenTarget(width, height, float_color ? TargetFormat::kFloat : TargetFormat::kRgba8) {}
  ~OffscreenTarget();
  OffscreenTarget(const OffscreenTarget&) = delete;
  OffscreenTarget& operator=(const OffscreenTarget&) = delete;
  void Bind() const;  // binds and sets the viewport to the whole target
  core::Image ReadRgb() const;
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  int width_, height_;
  TargetFormat format_;
  unsigned int fbo_ = 0, color_ = 0;
};

}  // namespace photorig::viewer
