#pragma once
// Material models: their names, their channel layouts in the material EXR, and the ONE CPU
// reconstruction (Reconstructor::RenderPixel) that `photorig render`, `photorig eval` and the
// fit's metrics all use. The layouts are documented in docs/formats.md ("Material models").
//
//  model       channels (besides "mask", "normal.x|y|z")          params (JSON header)
//  phong+srf   s.R.x s.R.y s.R.z s.G.* s.B.*, cond                 kd, ks, n, lobe, view, light_model
//  phong       (none)                                             kd, ks, n, lobe, view, light_model
//  ptm         ptm.R.0..5, ptm.G.0..5, ptm.B.0..5                 basis "ptm6"
//  ptm-lrgb    ptm.Y.0..5, rgb.R, rgb.G, rgb.B                    basis "ptm6"
//  hsh2        hsh.R.0..3, hsh.G.0..3, hsh.B.0..3                 basis "hsh", order 2
//  hsh3        hsh.R.0..8, hsh.G.0..8, hsh.B.0..8                 basis "hsh", order 3
//  lambert     albedo.R, albedo.G, albedo.B                       (none)
//  phong+srf+albedo  s.R.x s.R.y s.R.z a.R, s.G.* a.G, s.B.* a.B  kd, ks, n, lobe, view, light_model
//  phong+srf2  q.R.0..5, q.G.0..5, q.B.0..5                       kd, ks, n, lobe, view, light_model
//  ward+srf    s.R.x s.R.y s.R.z s.G.* s.B.*                      ward {kd, ks, alpha_x, alpha_y, phi}, view
//  multi-phong+srf  s.R.x .. s.B.z, label                         lobes [{kd, ks, n, lobe}, ...], view
//
// Reconstruction for light L (unit, sample frame) and view V:
//  phong(+srf): f_c = BlinnPhong(N, L, V; kd_c, ks_c, n_c) (+ s_c . H),  H = normalize(L + V)
//  ptm:         f_c = sum_j a_cj b_j(L),   b = (Lx², Ly², Lx·Ly, Lx, Ly, 1)
//  ptm-lrgb:    f_c = rgb_c · sum_j a_Yj b_j(L)
//  hsh:         f_c = sum_j a_cj h_j(θ, φ) of L (hemispherical harmonics; 0 below the horizon
//               is NOT imposed: the basis is evaluated at θ clamped to 90°)
//  (ptm, ptm-lrgb, hsh with params "encoding": "srgb" — exported or relight web/.ptm/.rti read
//   back, fit/export/ — the sum s is an sRGB display value: f_c = SrgbToLinear(clamp(s, 0, 1)))
//  lambert:     f_c = albedo_c · max(N·L, 0)
//  phong+srf+albedo: f_c = BlinnPhong(...) + s_c · H + a_c · max(N·L, 0)
//  phong+srf2:  f_c = BlinnPhong(...) + Σ_j q_cj r_j(H),  r = (Hx, Hy, Hz, Hx², Hy², Hx·Hy)
//  ward+srf:    f_c = Ward(N, L, V; kd_c, ks_c, αx, αy, φ) + s_c · H   (core/ward.h)
//  multi-phong+srf: f_c = BlinnPhong(...; lobes[label(P)]) + s_c · H   (label = round(channel))
// (the last five were added for model selection, docs/model-selection.md)
// Floats, unclamped, linear RGB at unit light intensity.

#include <Eigen/Core>
#include <array>
#include <cmath>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/material.h"
#include "core/rti_basis.h"

namespace photorig::fit {

enum class ModelKind {
  kPhongSrf,
  kPhong,
  kPtm,
  kPtmLrgb,
  kHsh2,
  kHsh3,
  kLambert,
  kPhongSrfAlbedo,
  kPhongSrf2,
  kWardSrf,        // anisotropic Ward lobe (one global tangent angle) + s·H (fit/extended_models.h)
  kMultiPhongSrf,  // 1..4 Blinn-Phong lobes, one per pixel cluster (label channel) + s·H
};

const char* ModelName(ModelKind kind);  // "phong+srf", "phong", "ptm", "ptm-lrgb", "hsh2", "hsh3"
std::optional<ModelKind> ParseModelName(const std::string& name);
std::vector<ModelKind> AllModels();
// The global Blinn-Phong lobe is part of the model (phong, phong+srf, phong+srf+albedo, phong+srf2).
bool UsesLobe(ModelKind kind);
// The model reads per-pixel normals (the lobe models and lambert).
bool UsesNormals(ModelKind kind);
// Models fitted by FitExtendedModel (fit/extended_models.h): ward+srf, multi-phong+srf.
bool IsExtendedModel(ModelKind kind);
// Models whose per-pixel terms are fitted by FitResidual (fit/residual_fit.h), not FitLinear:
// lambert, phong+srf+albedo, phong+srf2.
bool IsResidualModel(ModelKind kind);

// Number of per-pixel linear terms per colour channel (0 for phong).
int LinearTerms(ModelKind kind);
// Bytes per pixel of the stored maps (float32), the size a viewer uploads; the "label" channel
// of multi-phong+srf counts as one byte (an integer 0..3; the EXR stores it as a float).
int BytesPerPixel(ModelKind kind);
// Every channel the model's material holds, in file order.
std::vector<std::string> MaterialChannels(ModelKind kind);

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

// Basis of a linear model (ptm*, hsh*) at light l; returns the term count.
int LinearBasis(ModelKind kind, const float* l, float* out);

// Per-pixel basis of a residual model (IsResidualModel) from normal n, light l and half vector
// h; returns the term count (1, 4 or 6).
inline int ResidualBasis(ModelKind kind, const float* n, const float* l, const float* h, float* out) {
  const float nl = std::max(0.0f, n[0] * l[0] + n[1] * l[1] + n[2] * l[2]);
  switch (kind) {
    case ModelKind::kLambert:
      out[0] = nl;
      return 1;
    case ModelKind::kPhongSrfAlbedo:
      out[0] = h[0], out[1] = h[1], out[2] = h[2], out[3] = nl;
      return 4;
    case ModelKind::kPhongSrf2:
      out[0] = h[0], out[1] = h[1], out[2] = h[2];
      out[3] = h[0] * h[0], out[4] = h[1] * h[1], out[5] = h[0] * h[1];
      return 6;
    default:
      return 0;
  }
}

// The lobes alone, per colour channel (no per-pixel terms): Ward at normal n, light l, view v;
// Blinn-Phong at n, l and half vector `half` (ks taken as 0 when the lobe was dropped).
void WardLobe(const WardParams& ward, const float* n, const float* l, const float* v, float* rgb);
void PhongLobe(const BlinnPhongParams& lobe, const float* n, const float* l, const float* half, float* rgb);

// --- reconstruction ----------------------------------------------------------------------------

// The CPU reconstruction of a saved (or freshly fitted) material. Construction validates the
// model name and channels (InputError naming material.source otherwise).
class Reconstructor {
 public:
  explicit Reconstructor(const core::Material& material);

  ModelKind kind() const { return kind_; }
  int width() const { return material_->width(); }
  int height() const { return material_->height(); }
  bool Masked(int x, int y) const { return material_->at(x, y, mask_) > 0.5f; }
  const BlinnPhongParams& lobe() const { return lobe_; }
  const WardParams& ward() const { return ward_; }
  const std::vector<BlinnPhongParams>& lobes() const { return lobes_; }  // multi-phong+srf
  // View direction at pixel (x, y): from params "view" or the "camera" object.
  void ViewAt(int x, int y, float* v) const;
  // Linear RGB at pixel (x, y) for unit light direction l and view v (sample frame).
  void RenderPixel(int x, int y, const float* l, const float* v, float* rgb) const;
  // A whole image for a directional light (per-pixel view where calibrated); 0 off the mask.
  core::Image Render(const Eigen::Vector3f& light, const std::optional<Eigen::Vector3f>& view) const;

 private:
  const core::Material* material_;
  ModelKind kind_;
  BlinnPhongParams lobe_;
  WardParams ward_;
  std::vector<BlinnPhongParams> lobes_;
  int label_ = -1;
  int mask_ = -1;
  int normal_[3] = {-1, -1, -1};
  int rgb_[3] = {-1, -1, -1};
  int terms_ = 0;
  std::vector<int> coef_;  // channel index of coefficient j of colour c at [c * terms_ + j] (LRGB: j only)
  Eigen::Vector3f view_ = Eigen::Vector3f::UnitZ();
  bool srgb_ = false;  // params "encoding": "srgb" (ptm*, hsh*): the sum is a display value (fit/export/)
  bool camera_ = false;
  Eigen::Matrix3d cam_from_sample_r_ = Eigen::Matrix3d::Identity();
  Eigen::Vector3d cam_from_sample_t_ = Eigen::Vector3d::Zero();
  double fx_ = 1, fy_ = 1, cx_ = 0, cy_ = 0;
};

}  // namespace photorig::fit
