#pragma once
// Material models: their CPU formulas and the ONE CPU reconstruction
// (Reconstructor::RenderPixel) that `photorig render`, `photorig eval` and the fit's metrics all
// use. The models themselves (names, channel layouts, term counts) are the catalogue's,
// core/material_model.h; docs/formats.md ("Material models") documents the layouts.
//
// Global params (JSON header) by lobe: Blinn-Phong kd, ks, n, lobe, view, light_model; Ward
// "ward" {kd, ks, alpha_x, alpha_y, phi_rad}, view; per label "lobes" [{kd, ks, n, lobe}, ...];
// ptm*: basis "ptm6"; hsh*: basis "hsh", order 2 or 3.
//
// Reconstruction for light L (unit, sample frame) and view V:
//  phong(+srf): f_c = BlinnPhong(N, L, V; kd_c, ks_c, n_c) (+ s_c . H),  H = normalize(L + V)
//  ptm:         f_c = sum_j a_cj b_j(L),   b = (Lx², Ly², Lx·Ly, Lx, Ly, 1)
//  ptm-lrgb:    f_c = rgb_c · sum_j a_Yj b_j(L)
//  hsh:         f_c = sum_j a_cj h_j(θ, φ) of L (hemispherical harmonics; 0 below the horizon
//               is NOT imposed: the basis is evaluated at θ clamped to 90°)
//  (any model with params "encoding": "srgb" — ptm*/hsh* exported or relight web/.ptm/.rti read
//   back, fit/export/, or a fit of 8-bit file codes, fit::RecordEncoding — the sum s above is an
//   sRGB display value: f_c = SrgbToLinear(clamp(s, 0, 1)); a blend decodes its weighted sum)
//  lambert:     f_c = albedo_c · max(N·L, 0)
//  phong+srf+albedo: f_c = BlinnPhong(...) + s_c · H + a_c · max(N·L, 0)
//  phong+srf2:  f_c = BlinnPhong(...) + Σ_j q_cj r_j(H),  r = (Hx, Hy, Hz, Hx², Hy², Hx·Hy)
//  ward+srf:    f_c = Ward(N, L, V; kd_c, ks_c, αx, αy, φ) + s_c · H   (core/ward.h)
//  multi-phong+srf: f_c = BlinnPhong(...; lobes[label(P)]) + s_c · H   (label = round(channel))
//  blend:       f_c = Σ_k w_k f_k,c  (the parts' reconstructions, core/blend.h)
// (the last five were added for model selection, docs/model-selection.md)
// Floats, unclamped, linear RGB at unit light intensity.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/material.h"
#include "core/material_model.h"
#include "core/rti_basis.h"

namespace photorig::fit {

// The models are the catalogue's (core/material_model.h): fit code names them ModelKind.
using ModelKind = core::MaterialModel;
using core::AllModels;
using core::BytesPerPixel;
using core::IsExtendedModel;
using core::IsResidualModel;
using core::LinearTerms;
using core::MaterialChannels;
using core::ModelName;
using core::ParseModelName;
using core::ResidualBasis;
using core::Streamable;
using core::UsesLobe;
using core::UsesNormals;

// The global Blinn-Phong lobe (paper eq. 2): per channel kd, ks, n.
struct BlinnPhongParams {
  std::array<double, 3> kd = {0, 0, 0};
  std::array<double, 3> ks = {0, 0, 0};
  std::array<double, 3> n = {1, 1, 1};
  bool lobe = true;  // false when ks -> 0 and the lobe was dropped (ks = 0, n fixed)

  nlohmann::json ToJson() const;
  static BlinnPhongParams FromJson(const nlohmann::json& params, const std::string& source);
};

// The global anisotropic Ward lobe (core/ward.h): per channel kd, ks; shared αx, αy and the
// tangent angle φ (radians, sample frame, from +x toward +y; φ ≡ φ + π). Fits store the
// canonical form αx >= αy, φ in [0, π): φ is the direction the highlight is stretched along.
struct WardParams {
  std::array<double, 3> kd = {0, 0, 0};
  std::array<double, 3> ks = {0, 0, 0};
  double alpha_x = 0.2, alpha_y = 0.2;
  double phi = 0;

  nlohmann::json ToJson() const;  // {"ward": {"kd", "ks", "alpha_x", "alpha_y", "phi_rad"}}
  static WardParams FromJson(const nlohmann::json& params, const std::string& source);
};

// The lobes of multi-phong+srf: params "lobes" (array of BlinnPhongParams JSON, 1..kMaxLobes).
inline constexpr int kMaxLobes = 4;
std::vector<BlinnPhongParams> LobesFromJson(const nlohmann::json& params, const std::string& source);
nlohmann::json LobesToJson(const std::vector<BlinnPhongParams>& lobes);

// --- bases -------------------------------------------------------------------------------------

// PTM biquadratic basis (6 terms) and hemispherical harmonics of order 2 (4) or 3 (9) at light
// l: the one definition in core/rti_basis.h, shared with viewer/.
using core::HshBasis;
using core::PtmBasis;

// Basis of a linear model (ptm*, hsh*) at light l; returns the term count (0 for others).
using core::LightBasis;
inline int LinearBasis(ModelKind kind, const float* l, float* out) { return core::LightBasis(kind, l, out); }

// The lobes alone, per colour channel (no per-pixel terms): Ward at normal n, light l, view v;
// Blinn-Phong at n, l and half vector `half` (ks taken as 0 when the lobe was dropped).
void WardLobe(const WardParams& ward, const float* n, const float* l, const float* v, float* rgb);
void PhongLobe(const BlinnPhongParams& lobe, const float* n, const float* l, const float* half, float* rgb);

// --- reconstruction ----------------------------------------------------------------------------

// The CPU reconstruction of a saved (or freshly fitted) material. Construction validates the
// model name and channels (InputError naming material.source otherwise).
class Reconstructor {
 public:
  // kLinear: RenderPixel returns linear RGB (a display-valued material's sum decoded); kStored:
  // the model's sum as stored (file codes / 255 for a display-valued material; the same as
  // kLinear for a linear one) — how `eval` compares such a material with linear-read codes.
  enum class Output { kLinear, kStored };
  explicit Reconstructor(const core::Material& material, Output output = Output::kLinear);

  ModelKind kind() const { return kind_; }
  int width() const { return material_->width(); }
  int height() const { return material_->height(); }
  bool Masked(int x, int y) const { return material_->at(x, y, mask_) > 0.5f; }
  const BlinnPhongParams& lobe() const { return lobe_; }
  const WardParams& ward() const { return ward_; }
  const std::vector<BlinnPhongParams>& lobes() const { return lobes_; }  // multi-phong+srf
  // blend: its parts (each renders one model) and their weights; empty for other models.
  const std::vector<Reconstructor>& parts() const { return parts_; }
  const std::vector<float>& part_weights() const { return weights_; }
  // Params "encoding": "srgb": the model's sum is an sRGB display value (8-bit code / 255).
  bool display_encoded() const { return display_; }
  // View direction at pixel (x, y): from params "view" or the "camera" object.
  void ViewAt(int x, int y, float* v) const;
  // Linear RGB at pixel (x, y) for unit light direction l and view v (sample frame).
  void RenderPixel(int x, int y, const float* l, const float* v, float* rgb) const;
  // The model's sum before any display decoding (the Output::kStored value).
  void RenderStored(int x, int y, const float* l, const float* v, float* rgb) const;
  // A whole image for a directional light (per-pixel view where calibrated); 0 off the mask.
  core::Image Render(const Eigen::Vector3f& light, const std::optional<Eigen::Vector3f>& view) const;

 private:
  const core::Material* material_;
  ModelKind kind_;
  BlinnPhongParams lobe_;
  WardParams ward_;
  std::vector<BlinnPhongParams> lobes_;
  // blend (core/blend.h): the parts' materials (shared by copies) and their reconstructors.
  std::shared_ptr<const std::vector<core::Material>> part_materials_;
  std::vector<Reconstructor> parts_;
  std::vector<float> weights_;
  int label_ = -1;
  int mask_ = -1;
  int normal_[3] = {-1, -1, -1};
  int rgb_[3] = {-1, -1, -1};
  int terms_ = 0;
  std::vector<int> coef_;  // channel index of coefficient j of colour c at [c * terms_ + j] (LRGB: j only)
  Eigen::Vector3f view_ = Eigen::Vector3f::UnitZ();
  bool display_ = false;  // params "encoding": "srgb": the sum is a display value
  bool srgb_ = false;     // display_ and Output::kLinear: RenderPixel decodes the sum
  bool camera_ = false;
  Eigen::Matrix3d cam_from_sample_r_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d cam_from_sample_t_ = Eigen::Vector3d::Zero();
  double fx_ = 1, fy_ = 1, cx_ = 0, cy_ = 0;
};

}  // namespace photorig::fit
