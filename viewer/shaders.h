#pragma once
// The viewer's GLSL (version 330 core), embedded as C++ strings. One fragment shader per
// model and situation, specialised by #defines so that what is the same for every pixel is
// computed once per frame on the CPU (viewer/material_layout.h FrameConstants) and the
// per-pixel work is only what truly varies (docs/viewer.md, "Performance").

#include <string>

#include "viewer/material_layout.h"

namespace photorig::viewer {

enum class Geometry { kPlane, kSphere };
const char* ToString(Geometry geometry);

// What the fragment shader outputs (uniform u_mode).
enum class DisplayMode {
  kFull = 0,      // f* (eq. 5) or the model's reconstruction
  kPhong = 1,     // f_r only (Phong models; the full reconstruction for the others)
  kResidual = 2,  // s(P)·H shifted by 0.5 and scaled, as in the paper's figure 1
  kNormals = 3,   // 0.5 + 0.5·N (sample frame)
  kPhoto = 4,     // the nearest captured photo (with a dataset)
  kError = 5,     // |f* − photo| × gain (with a dataset)
};
const char* ToString(DisplayMode mode);

enum class ToneMap { kClamp = 0, kReinhard = 1, kAces = 2 };
const char* ToString(ToneMap tone);

// Selects one specialisation of the relighting fragment shader.
struct ShaderKey {
  Model model = Model::kPhongSrf;
  int coefficient_planes = 1;   // PackedMaterial::coefficient_planes()
  int coefficients = 0;         // PackedMaterial::coefficients
  bool flat = false;            // one normal for the whole sample: f_r and H come as uniforms
  bool per_pixel_view = false;  // perspective camera: V from the pixel's ray
  Geometry geometry = Geometry::kPlane;
  bool photo = false;  // a photo texture is bound (modes kPhoto, kError)
  bool naive = false;  // no per-frame hoisting: H, f_r and the light basis per pixel
  // Compile-time output path (uniform branches cost every pixel on a software rasteriser,
  // which runs both sides of an `if` under a mask):
  DisplayMode mode = DisplayMode::kFull;
  ToneMap tone = ToneMap::kClamp;
  bool encode = true;       // sRGB-encode in the shader (false: linear out, for an sRGB
                            // framebuffer that encodes on store, or for raw output)
  int quantised_words = 0;  // > 0: coefficients from QuantisedCoefficients (RGBA32UI texels)
  // A blend's part (viewer::Renderer): the mode's linear quantity (f, f_r or the residual),
  // unclamped, alpha 1 on the mask and 0 off it, for the combine pass to sum.
  bool raw = false;
  // A display-valued material (PackedMaterial::display_encoded): f and f_r are sRGB-decoded
  // (clamped to [0, 1]) before display, as fit::Reconstructor does.
  bool decode = false;

  bool operator==(const ShaderKey&) const = default;
  std::string ToString() const;
};

// Full-screen quad from gl_VertexID (4 vertices, triangle strip); v_uv (0,0) = top left.
const std::string& RelightVertexShader();
std::string RelightFragmentShader(const ShaderKey& key);

// A blend's combine pass: the weighted sum of its parts' raw outputs (RGBA32F texture u_sum)
// shown in `mode` as the relighting shader would (Display(), residual and error views).
std::string BlendCombineShader(DisplayMode mode, ToneMap tone, bool encode, bool photo, bool decode = false);

// Overlay text: a bitmap-font atlas (R8) drawn as textured quads in pixel coordinates.
const std::string& TextVertexShader();
const std::string& TextFragmentShader();

}  // namespace photorig::viewer
