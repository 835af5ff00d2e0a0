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

#include "core/image.h"
#include "viewer/material_layout.h"
#include "viewer/shaders.h"

namespace photorig::viewer {

// RGBA16F or RGBA32F coefficient maps (the normal map is always RGBA32F).
enum class TexturePrecision { kHalf, kFloat };
const char* ToString(TexturePrecision precision);

struct RenderSettings {
  std::array<float, 3> light = {0, 0, 1};  // unit; plane: sample frame, sphere: display frame
  // View vector; nullopt = the material's ("view" param, or per pixel with a "camera").
  std::optional<std::array<float, 3>> view;
  DisplayMode mode = DisplayMode::kFull;
  Geometry geometry = Geometry::kPlane;
  float exposure_ev = 0.0f;        // output × 2^EV before tone mapping
  ToneMap tone = ToneMap::kClamp;
  bool srgb = true;                // sRGB-encode the output (display values)
  float residual_gain = 1.0f;      // kResidual: 0.5 + gain · s·H
  float error_gain = 4.0f;         // kError: |f − photo| × gain
  std::array<float, 3> background = {0, 0, 0};  // off the mask and off the geometry
  float sphere_yaw = 0.0f;         // radians, spins the sphere about its vertical axis
  float sphere_pitch = 0.0f;       // radians, tilts it
  bool hoist = true;               // false: H, f_r and bases per pixel (benchmark baseline)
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

  // Draws into the bound framebuffer's viewport (x, y, width, height), GL window coordinates.
  void Draw(const RenderSettings& settings, int x, int y, int width, int height);
  // Compiles every specialisation this material can use (tests; catches shader bugs early).
  int CompileAll();

 private:
  struct KeyLess {
    bool operator()(const ShaderKey& a, const ShaderKey& b) const { return a.ToString() < b.ToString(); }
  };
  unsigned int Program(const ShaderKey& key);

  PackedMaterial material_;
  std::vector<unsigned int> textures_;  // plane 0 (normal, mask), then the coefficient planes
  unsigned int photo_ = 0;
  unsigned int vao_ = 0;
  std::map<ShaderKey, unsigned int, KeyLess> programs_;
  int filter_ = -1;  // current GL_TEXTURE_MIN/MAG_FILTER of the maps
  int wrap_ = -1;
};

// An offscreen colour target, RGBA32F (snapshots: no quantisation before the file) or RGBA8
// (what a window's framebuffer holds; benchmarks). ReadRgb() returns its pixels top row first.
class OffscreenTarget {
 public:
  OffscreenTarget(int width, int height, bool float_color = true);
  ~OffscreenTarget();
  OffscreenTarget(const OffscreenTarget&) = delete;
  OffscreenTarget& operator=(const OffscreenTarget&) = delete;
  void Bind() const;  // binds and sets the viewport to the whole target
  core::Image ReadRgb() const;
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  int width_, height_;
  unsigned int fbo_ = 0, color_ = 0;
};

}  // namespace photorig::viewer
