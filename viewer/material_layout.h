#pragma once
// How a material file becomes GPU textures: the model's layout (core/material_model.h; the
// shaders are held to fit/models.h's CPU reconstruction by tests/viewer/gl_test.cpp), the
// packing of its per-pixel terms into RGBA textures, downsampling to the GL size limit, and
// the per-frame quantities that are the same for every pixel (half vector, flat-normal f_r,
// the light basis of the linear models). No GL here: everything is testable on the CPU.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/material.h"
#include "core/material_model.h"

namespace photorig::viewer {

// The models are the catalogue's (core/material_model.h): names, channel layouts, lobes, bases.
using Model = core::MaterialModel;
using core::AllModels;
using core::CoefficientChannels;
using core::ModelName;
using core::ParseModelName;

// Per-pixel coefficient slots the viewer uploads are core::CoefficientChannels (terms, then
// extras such as rgb.* and label; never "cond"). The light and pixel bases are core's
// (LightBasis, PixelBasis), which the GLSL mirrors.

// The global Blinn-Phong lobe (paper eq. 2) from the material's params JSON.
struct Lobe {
  std::array<float, 3> kd = {0, 0, 0};
  std::array<float, 3> ks = {0, 0, 0};
  std::array<float, 3> n = {1, 1, 1};  // clamped to [core::kMinExponent, core::kMaxExponent]
};

// A perspective camera over the sample (params "camera"): the view direction differs per pixel.
struct PixelCamera {
  float fx = 1, fy = 1, cx = 0, cy = 0;                                // pixels, of the material's full size
  std::array<float, 9> sample_from_cam = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major rotation
};

// The material packed for upload: `textures` RGBA planes of width × height floats each.
//  - plane 0: normal.x, normal.y, normal.z, mask;
//  - planes 1..: the coefficient channels in file order followed by the mask, four per plane
//    (slot i of the coefficients is plane 1 + i / 4, component i % 4).
struct PackedMaterial {
  Model model = Model::kPhongSrf;
  int width = 0, height = 0;                       // of the textures (after downsampling)
  int source_width = 0, source_height = 0;         // of the file
  int downsample = 1;                              // factor applied (1, 2, 4, ...)
  int coefficients = 0;                            // number of coefficient slots (without the mask)
  std::vector<std::vector<float>> planes;          // RGBA, row 0 = the material's row 0 (top)
  Lobe lobe;                                       // Phong models only (ward+srf: kd, ks)
  std::array<float, 3> ward = {0.2f, 0.2f, 0.0f};  // ward+srf: alpha_x, alpha_y, phi (rad)
  std::vector<Lobe> lobes;                         // multi-phong+srf: 4, the last repeated past the file's count
  std::array<float, 3> view = {0, 0, 1};           // params "view" (unit)
  std::optional<PixelCamera> camera;
  // Set when every masked pixel has the same normal (a flat sample, the paper's setting):
  // then f_r is one value per frame and the shader needs no normal fetch.
  std::optional<std::array<float, 3>> flat_normal;
  // blend (core/blend.h): its parts, each packed as a material of its own, and their weights
  // (the blend itself then holds the shared normal and mask plane only).
  std::vector<PackedMaterial> parts;
  std::vector<float> weights;
  // params "encoding": "srgb": the model's sum is an sRGB display value (a fit of 8-bit codes, a
  // web/.ptm/.rti read back); the shaders decode it (a blend: its weighted sum) before display.
  bool display_encoded = false;

  int coefficient_planes() const { return (coefficients + 1 + 3) / 4; }  // +1: the mask slot
};

struct PackOptions {
  // Largest texture side the GL allows (GL_MAX_TEXTURE_SIZE); larger materials are box-
  // downsampled by powers of two until both sides fit. Must be >= 1.
  int max_texture_size = 16384;
  bool IsValid(std::string* why) const;
};

struct PackSummary {
  bool ok = false;
  int downsample = 1;
  std::string message;  // e.g. "material 20000x10 exceeds GL_MAX_TEXTURE_SIZE 16384: downsampled by 2"
  std::string BriefReport() const;
};

// Validates the model name, channels and params (InputError naming material.source) and packs.
PackedMaterial PackMaterial(const core::Material& material, const PackOptions& options, PackSummary* summary = nullptr);

// What is the same for every pixel of a frame with a directional light and one view vector,
// computed on the CPU with core/blinn_phong.h exactly as the CPU renderer does.
struct FrameConstants {
  std::array<float, 3> half = {0, 0, 1};     // normalize(L + V), 0 when L = -V
  std::array<float, 3> flat_fr = {0, 0, 0};  // f_r per channel for the flat normal (if any)
  std::array<float, 9> basis = {};           // the light basis (ptm, hsh) or, for a flat sample,
                                             // the residual models' basis
};
FrameConstants ComputeFrameConstants(const PackedMaterial& material, const std::array<float, 3>& light,
                                     const std::array<float, 3>& view);

// The coefficients quantised to 14-bit fixed point, nine to a 128-bit texel (RGBA32UI), so
// that the paper's model (9 s values + mask) costs one texture fetch per pixel instead of three
// RGBA16F ones (docs/viewer.md, "Performance"). Slot i lies in word i / 9 at bits
// [14·(i % 9), 14·(i % 9) + 14) of its 128 bits (little-endian over the four uints); the mask is
// bit 126 of word 0. Value = offset[i] + scale[i] · code, code in [0, 16383], with offset / scale
// the slot's minimum / (range / 16383) over the masked pixels: the error is at most scale[i] / 2,
// never more than a half float's at the slot's largest magnitude (range <= 2 max |v|).
struct QuantisedCoefficients {
  static constexpr int kBits = 14;
  static constexpr int kSlotsPerWord = 9;
  int words = 0;                                   // 128-bit texels per pixel: ceil(coefficients / 9), >= 1
  std::vector<std::vector<std::uint32_t>> texels;  // per word: width × height × 4 uints
  std::vector<float> offset, scale;                // per coefficient slot
  float max_error = 0;                             // largest |decoded − packed value| over all slots
};
QuantisedCoefficients QuantiseCoefficients(const PackedMaterial& material);
// Whether the viewer uses QuantiseCoefficients for this material: it has at least 4
// coefficients (fewer fit one RGBA16F plane with the mask, one fetch already).
bool BenefitsFromQuantisation(const PackedMaterial& material);

}  // namespace photorig::viewer
