#pragma once
// The material-model catalogue: every model the material file can hold, in ONE table
// (kMaterialModels in material_model.cpp) that fit/, the CPU renderer, viewer/ and cli/ read.
// Each entry names the model, its global lobe, the per-pixel basis its coefficient channels
// multiply, its channel layout in the material EXR (an on-disk contract, docs/formats.md
// "Material models") and what the fit needs for it. The formulas themselves live beside it:
// the bases here (PixelBasis, LightBasis; core/rti_basis.h for PTM and HSH), the lobes in
// core/blinn_phong.h and core/ward.h, the reconstruction in fit/models.cpp and the GLSL in
// viewer/shaders.cpp. Adding a model: docs/development.md, "Adding a material model".
//
//  model            lobe                 basis (terms per colour)    channels besides mask, normal.x|y|z
//  phong+srf        Blinn-Phong          H (3)                        s.R.x s.R.y s.R.z s.G.* s.B.*, cond
//  phong            Blinn-Phong          none (0)                     (none)
//  ptm              none                 PTM of L (6)                 ptm.R.0..5, ptm.G.0..5, ptm.B.0..5
//  ptm-lrgb         none                 PTM of L (6), luminance      ptm.Y.0..5, rgb.R, rgb.G, rgb.B
//  hsh2             none                 HSH order 2 of L (4)         hsh.R.0..3, hsh.G.0..3, hsh.B.0..3
//  hsh3             none                 HSH order 3 of L (9)         hsh.R.0..8, hsh.G.0..8, hsh.B.0..8
//  lambert          none                 N·L⁺ (1)                     albedo.R, albedo.G, albedo.B
//  phong+srf+albedo Blinn-Phong          H, N·L⁺ (4)                  s.R.x s.R.y s.R.z a.R, s.G.* a.G, s.B.* a.B
//  phong+srf2       Blinn-Phong          H, Hx², Hy², Hx·Hy (6)       q.R.0..5, q.G.0..5, q.B.0..5
//  ward+srf         Ward                 H (3)                        s.R.x .. s.B.z
//  multi-phong+srf  Blinn-Phong per label H (3)                       s.R.x .. s.B.z, label
//  blend            the parts'               the parts'                     b0.<part 0's channels>, b1.<...>, ...
//                   (a weighted sum of 2 or 3 of the models above: core/blend.h)

#include <algorithm>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace photorig::core {

// The models, in catalogue order (the order of AllModels(), of `--model` help and of the
// viewer's shader defines). The value indexes kMaterialModels.
enum class MaterialModel {
  kPhongSrf,
  kPhong,
  kPtm,
  kPtmLrgb,
  kHsh2,
  kHsh3,
  kLambert,
  kPhongSrfAlbedo,
  kPhongSrf2,
  kWardSrf,
  kMultiPhongSrf,
  kBlend,  // a weighted sum of other models' predictions (core/blend.h); its layout is its parts'
};

// The model's global lobe f_r, read from the material's params JSON.
enum class LobeKind {
  kNone,                // f_r = 0 (the per-pixel terms are the whole model)
  kBlinnPhong,          // one Blinn-Phong lobe (core/blinn_phong.h): params kd, ks, n, lobe
  kWard,                // one anisotropic Ward lobe (core/ward.h): params "ward"
  kBlinnPhongPerLabel,  // 1..4 Blinn-Phong lobes, params "lobes", picked per pixel by "label"
};

// What a model's per-pixel coefficients multiply. Per colour c, f_c = f_r,c + Σ_j a_cj b_j
// (ptm-lrgb: f_c = rgb_c · Σ_j a_Yj b_j).
enum class Basis {
  kNone,                  // no per-pixel terms
  kHalfVector,            // b = H: the paper's s(P)·H (eq. 3-5)                               3
  kPtm,                   // PTM of L (core/rti_basis.h)                                      6
  kHsh2,                  // hemispherical harmonics of L, order 2 (core/rti_basis.h)          4
  kHsh3,                  // order 3                                                          9
  kNormalDotLight,        // b = max(N·L, 0)                                                  1
  kHalfVectorAndShading,  // b = (Hx, Hy, Hz, max(N·L, 0))                                    4
  kHalfVectorQuadratic,   // b = (Hx, Hy, Hz, Hx², Hy², Hx·Hy)                                6
};

// Terms per colour channel of a basis (the numbers on the right above).
inline constexpr int BasisTerms(Basis basis) {
  switch (basis) {
    case Basis::kNone:
      return 0;
    case Basis::kHalfVector:
      return 3;
    case Basis::kPtm:
      return 6;
    case Basis::kHsh2:
      return 4;
    case Basis::kHsh3:
      return 9;
    case Basis::kNormalDotLight:
      return 1;
    case Basis::kHalfVectorAndShading:
      return 4;
    case Basis::kHalfVectorQuadratic:
      return 6;
  }
  return 0;
}
inline constexpr int kMaxBasisTerms = 9;
// The basis depends on the light only (ptm, hsh): the same for every pixel of a frame.
inline constexpr bool IsLightBasis(Basis basis) {
  return basis == Basis::kPtm || basis == Basis::kHsh2 || basis == Basis::kHsh3;
}
// The basis depends on the pixel's normal (lambert, phong+srf+albedo, phong+srf2): the
// "residual" bases, fitted by fit::FitResidual and evaluated by PixelBasis.
inline constexpr bool IsPixelBasis(Basis basis) {
  return basis == Basis::kNormalDotLight || basis == Basis::kHalfVectorAndShading ||
         basis == Basis::kHalfVectorQuadratic;
}

// One catalogue entry. The lobe and basis pairs the fit knows (fit/fit.cpp FitModel): kNone or
// kBlinnPhong with a pixel basis or kNone; kNone with a light basis (per colour or luminance);
// kBlinnPhong, kWard or kBlinnPhongPerLabel with kHalfVector. The channel layout is written as patterns: "{c}" expands
// to R, G, B (the colour loop outermost, patterns of one entry in the order written), "{j}" to 0 .. BasisTerms - 1;
// patterns are separated by spaces. A material file holds, in this order: mask, normal.x, normal.y, normal.z, then
// `terms`, `extras`, `diagnostics`.
struct MaterialModelInfo {
  MaterialModel model;
  const char* name;  // the model's name in files and on the command line
  LobeKind lobe;
  Basis basis;
  bool luminance;           // the terms are one luminance set times a per-pixel colour (ptm-lrgb)
  const char* terms;        // the coefficient channels the basis multiplies
  const char* extras;       // other per-pixel channels the reconstruction reads ("rgb.{c}", "label")
  const char* diagnostics;  // channels written for inspection, read by no renderer ("cond")
  bool needs_normals;       // the fit needs per-pixel normals (the shading depends on N)
  bool streamable;          // fit::FitStreaming supports it (fit/stream_fit.h)
  const char* summary;      // one line for help texts and reports
};

// THE catalogue, indexed by MaterialModel. The layouts are an on-disk contract: change an
// entry's channels only with a new material format version.
inline constexpr MaterialModelInfo kMaterialModels[] = {
    {MaterialModel::kPhongSrf, "phong+srf", LobeKind::kBlinnPhong, Basis::kHalfVector, false, "s.{c}.x s.{c}.y s.{c}.z",
     "", "cond", true, true, "the paper's model: one Blinn-Phong lobe + a per-pixel s(P)·H"},
    {MaterialModel::kPhong, "phong", LobeKind::kBlinnPhong, Basis::kNone, false, "", "", "", true, true,
     "one global Blinn-Phong lobe, no per-pixel terms"},
    {MaterialModel::kPtm, "ptm", LobeKind::kNone, Basis::kPtm, false, "ptm.{c}.{j}", "", "", false, true,
     "polynomial texture map, 6 terms per colour"},
    {MaterialModel::kPtmLrgb, "ptm-lrgb", LobeKind::kNone, Basis::kPtm, true, "ptm.Y.{j}", "rgb.{c}", "", false, true,
     "PTM of the luminance times a per-pixel colour"},
    {MaterialModel::kHsh2, "hsh2", LobeKind::kNone, Basis::kHsh2, false, "hsh.{c}.{j}", "", "", false, true,
     "hemispherical harmonics of order 2, 4 terms per colour"},
    {MaterialModel::kHsh3, "hsh3", LobeKind::kNone, Basis::kHsh3, false, "hsh.{c}.{j}", "", "", false, true,
     "hemispherical harmonics of order 3, 9 terms per colour"},
    {MaterialModel::kLambert, "lambert", LobeKind::kNone, Basis::kNormalDotLight, false, "albedo.{c}", "", "", true,
     true, "a per-pixel albedo times max(N·L, 0)"},
    {MaterialModel::kPhongSrfAlbedo, "phong+srf+albedo", LobeKind::kBlinnPhong, Basis::kHalfVectorAndShading, false,
     "s.{c}.x s.{c}.y s.{c}.z a.{c}", "", "", true, true, "phong+srf plus a per-pixel diffuse a(P)·max(N·L, 0)"},
    {MaterialModel::kPhongSrf2, "phong+srf2", LobeKind::kBlinnPhong, Basis::kHalfVectorQuadratic, false, "q.{c}.{j}",
     "", "", true, true, "one Blinn-Phong lobe + a per-pixel quadratic in H"},
    {MaterialModel::kWardSrf, "ward+srf", LobeKind::kWard, Basis::kHalfVector, false, "s.{c}.x s.{c}.y s.{c}.z", "", "",
     true, false, "one anisotropic Ward lobe (global tangent angle) + s(P)·H"},
    {MaterialModel::kMultiPhongSrf, "multi-phong+srf", LobeKind::kBlinnPhongPerLabel, Basis::kHalfVector, false,
     "s.{c}.x s.{c}.y s.{c}.z", "label", "", true, false,
     "1..4 Blinn-Phong lobes, one per pixel cluster (label), + s(P)·H"},
    {MaterialModel::kBlend, "blend", LobeKind::kNone, Basis::kNone, false, "", "", "", true, false,
     "a cross-validated weighted sum of 2 or 3 models' predictions (stacking)"},
};
inline constexpr int kMaterialModelCount = int(sizeof(kMaterialModels) / sizeof(kMaterialModels[0]));
static_assert(
    [] {
      for (int i = 0; i < kMaterialModelCount; ++i)
        if (int(kMaterialModels[i].model) != i) return false;
      return true;
    }(),
    "kMaterialModels must list the models in MaterialModel order");

// The catalogue entry of a model.
inline constexpr const MaterialModelInfo& ModelInfo(MaterialModel model) { return kMaterialModels[int(model)]; }
// Every model, in catalogue order.
const std::vector<MaterialModel>& AllModels();
const char* ModelName(MaterialModel model);
// The model of a name; also accepts the alias "paper" (phong+srf). nullopt for unknown names.
std::optional<MaterialModel> ParseModelName(std::string_view name);
// "phong+srf, phong, ptm, ..." (catalogue order), for help texts and error messages.
std::string ModelNameList(const char* separator = ", ");

// The model's global lobe is one Blinn-Phong lobe (phong, phong+srf, phong+srf+albedo,
// phong+srf2): params kd, ks, n.
inline bool UsesLobe(MaterialModel model) { return ModelInfo(model).lobe == LobeKind::kBlinnPhong; }
// The model reads per-pixel normals (every model but the light-basis ones).
inline bool UsesNormals(MaterialModel model) { return ModelInfo(model).needs_normals; }
// Models whose lobe is fitted jointly with the per-pixel terms by fit::FitExtendedModel
// (fit/extended_models.h): the Ward and per-label lobes (ward+srf, multi-phong+srf).
inline bool IsExtendedModel(MaterialModel model) {
  const LobeKind lobe = ModelInfo(model).lobe;
  return lobe == LobeKind::kWard || lobe == LobeKind::kBlinnPhongPerLabel;
}
// Models with a per-pixel (normal-dependent) basis, fitted by fit::FitResidual: lambert,
// phong+srf+albedo, phong+srf2.
inline bool IsResidualModel(MaterialModel model) { return IsPixelBasis(ModelInfo(model).basis); }
// Models whose coefficients multiply a basis of the light alone: ptm, ptm-lrgb, hsh2, hsh3.
inline bool IsLightBasisModel(MaterialModel model) { return IsLightBasis(ModelInfo(model).basis); }
// A blend of other models (core/blend.h): its channels are mask, normals and its parts' channels
// under the prefixes "b0.", "b1.", ... (MaterialChannels lists the fixed part only).
inline bool IsBlend(MaterialModel model) { return model == MaterialModel::kBlend; }
// Whether fit::FitStreaming supports the model.
inline bool Streamable(MaterialModel model) { return ModelInfo(model).streamable; }

// Number of per-pixel linear terms per colour channel (0 for phong).
inline int LinearTerms(MaterialModel model) { return BasisTerms(ModelInfo(model).basis); }

// Every channel the model's material holds, in file order (mask, normals, terms, extras,
// diagnostics).
const std::vector<std::string>& MaterialChannels(MaterialModel model);
// The coefficient channels the basis multiplies, in file order: colour c's term j is entry
// c · LinearTerms + j (luminance models: entry j).
const std::vector<std::string>& TermChannels(MaterialModel model);
// The per-pixel channels a renderer uploads besides mask and normals: terms then extras.
const std::vector<std::string>& CoefficientChannels(MaterialModel model);
// Bytes per pixel of the stored maps (float32), the size a viewer uploads; the "label" channel
// counts as one byte (an integer 0..3; the EXR stores it as a float).
int BytesPerPixel(MaterialModel model);

// --- the bases' CPU formulas ---------------------------------------------------------------------

// A light basis (IsLightBasis) at unit light l (sample frame) into out[0 .. BasisTerms);
// returns the term count (0, writing nothing, for other bases).
int LightBasis(Basis basis, const float* l, float* out);
inline int LightBasis(MaterialModel model, const float* l, float* out) {
  return LightBasis(ModelInfo(model).basis, l, out);
}

// A pixel basis (IsPixelBasis) from normal n, light l and half vector h into
// out[0 .. BasisTerms); returns the term count (0, writing nothing, for other bases).
inline int PixelBasis(Basis basis, const float* n, const float* l, const float* h, float* out) {
  const float nl = std::max(0.0f, n[0] * l[0] + n[1] * l[1] + n[2] * l[2]);
  switch (basis) {
    case Basis::kNormalDotLight:
      out[0] = nl;
      return 1;
    case Basis::kHalfVectorAndShading:
      out[0] = h[0], out[1] = h[1], out[2] = h[2], out[3] = nl;
      return 4;
    case Basis::kHalfVectorQuadratic:
      out[0] = h[0], out[1] = h[1], out[2] = h[2];
      out[3] = h[0] * h[0], out[4] = h[1] * h[1], out[5] = h[0] * h[1];
      return 6;
    default:
      return 0;
  }
}
inline int ResidualBasis(MaterialModel model, const float* n, const float* l, const float* h, float* out) {
  return PixelBasis(ModelInfo(model).basis, n, l, h, out);
}

}  // namespace photorig::core
