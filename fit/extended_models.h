#pragma once
// The models beyond one global Blinn-Phong lobe (issue 8), each with the paper's per-pixel
// residual s(P)·H on top (eq. 3–5, with the lobe replaced):
//
//  - ward+srf: one global anisotropic Ward lobe (core/ward.h: kd, ks per channel; αx, αy and
//    the tangent angle φ shared) fitted by Levenberg-Marquardt (Ceres, WardCost below),
//    initialised from the Blinn-Phong fit (α = sqrt(2/n)) with a few starting axes for φ.
//    The paper's future work: brushed metal, hair, CDs.
//  - multi-phong+srf: samples holding several materials. Pixels are clustered by k-means on
//    their normalised colour and specular response over the fitted lights (PixelFeatures);
//    one Blinn-Phong lobe (fit/lobe_fit.h) is fitted per cluster; the number of clusters
//    k = 1..max_lobes is chosen by cross-validation over the fitted lights (the smallest k
//    within `tolerance` of the best; the label costs one byte a pixel whatever k is, so the
//    choice is by error). The label is the material's "label" channel.
//
// Both write a material made by NewMaterial (fit/linear_fit.h) and render through
// fit::Reconstructor; the residual s is fitted per pixel by FitSrfOverLobe (3×3 normal
// equations with the same relative Tikhonov weight λ as the paper's stage).

#include <nlohmann/json.hpp>

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/material.h"
#include "core/ward.h"
#include "fit/inputs.h"
#include "fit/linear_fit.h"
#include "fit/lobe_fit.h"
#include "fit/models.h"

namespace photorig::fit {

struct WardFitOptions {
  // Pixels over the mask whose mean radiance per light is the observation (the paper's
  // procedure, as LobeFitOptions::Mode::kPaper; 1 pixel suffices on a flat sample). >= 1.
  int sample_pixels = 512;
  // LM stopping (Ceres semantics).
  int max_iterations = 100;
  double function_tolerance = 1e-10;
  double parameter_tolerance = 1e-10;
  // Fit αx ≠ αy and φ (true) or one isotropic α (false).
  bool anisotropic = true;
  // Starting tangent angles tried (evenly over [0, π)); the lowest final cost wins. >= 1.
  int phi_starts = 4;

  bool IsValid(std::string* why) const;
};

struct WardFitSummary {
  bool run = false;
  WardParams params;
  int64_t observations = 0;
  int iterations = 0;         // summed over the starts
  double initial_cost = 0;    // of the isotropic start from the Blinn-Phong lobe
  double final_cost = 0;
  std::string termination;
  double seconds = 0;

  std::string BriefReport() const;
};

// Fits the Ward lobe on `lights`; `init` is the Blinn-Phong lobe on the same lights (start).
WardFitSummary FitWard(const FitInputs& inputs, const std::vector<int>& lights, const WardFitOptions& options,
                       const BlinnPhongParams& init);

// Ceres cost of one observation (exposed for the GradientChecker test): target (3 channels)
// against the mean of the Ward radiance over `count` pixels (normal n[3i..], light l[3i..],
// view v[3i..]). Parameters: kd[3], ks[3], shape[3] = (u_x, u_y, φ) with
// α = WardAlphaFromParameter(u). Isotropic: u_y is ignored (α_y = α_x).
struct WardCost {
  const float* n = nullptr;
  const float* l = nullptr;
  const float* v = nullptr;
  int count = 1;
  bool anisotropic = true;
  double target[3] = {0, 0, 0};

  template <typename T>
  bool operator()(const T* kd, const T* ks, const T* shape, T* residual) const {
    const T ax = core::WardAlphaFromParameter(shape[0]);
    const T ay = anisotropic ? core::WardAlphaFromParameter(shape[1]) : ax;
    T sum[3] = {T(0), T(0), T(0)};
    for (int i = 0; i < count; ++i) {
      const T nn[3] = {T(double(n[3 * i])), T(double(n[3 * i + 1])), T(double(n[3 * i + 2]))};
      const T ll[3] = {T(double(l[3 * i])), T(double(l[3 * i + 1])), T(double(l[3 * i + 2]))};
      const T vv[3] = {T(double(v[3 * i])), T(double(v[3 * i + 1])), T(double(v[3 * i + 2]))};
      const T nl = core::Dot3(nn, ll);
      if (!(nl > T(0))) continue;
      T half[3], x[3], y[3];
      core::HalfVector(ll, vv, half);
      core::WardTangentFrame(nn, shape[2], x, y);
      const T shape_value = core::WardSpecularShape(core::Dot3(half, x), core::Dot3(half, y), core::Dot3(half, nn),
                                                    nl, core::Dot3(nn, vv), ax, ay);
      for (int c = 0; c < 3; ++c) sum[c] += kd[c] * nl + ks[c] * shape_value;
    }
    const T inv(1.0 / count);
    for (int c = 0; c < 3; ++c) residual[c] = sum[c] * inv - T(target[c]);
    return true;
  }
};

struct MultiLobeOptions {
  // Largest number of lobes (clusters) tried, 1..kMaxLobes.
  int max_lobes = kMaxLobes;
  // Folds over the lights for the choice of k (interleaved), >= 2; clamped to the lights.
  int folds = 3;
  // The smallest k whose cross-validated error (RMSE in 8-bit sRGB) is within this fraction of
  // the best is chosen. [0, 1].
  double tolerance = 0.01;
  // Pixels used by k-means and by the choice of k (an even subsample of the mask). >= 100.
  int max_pixels = 4000;
  // A cluster smaller than this fraction of the pixels is merged into its nearest neighbour.
  double min_cluster_fraction = 0.02;
  // Fixed k (1..kMaxLobes) instead of choosing it; 0 = choose.
  int lobes = 0;

  bool IsValid(std::string* why) const;
};

// Per-pixel clustering features over `lights` (masked pixels only, 4 floats a pixel, 0 off the
// mask): chromaticity r/(r+g+b), g/(r+g+b) of the mean radiance, log10 of its mean
// luminance, and the specular response log10(max luminance / mean luminance).
std::vector<float> PixelFeatures(const FitInputs& inputs, const std::vector<int>& lights);

// k-means (k-means++ with a fixed seed, 30 rounds) on the standardised features of the masked
// pixels; returns a label per pixel (0 off the mask) ordered by cluster size (0 = largest).
std::vector<uint8_t> ClusterPixels(const FitInputs& inputs, const std::vector<float>& features, int k,
                                   const MultiLobeOptions& options);

struct ExtendedFitOptions {
  LobeFitOptions lobe;
  LinearFitOptions linear;
  WardFitOptions ward;
  MultiLobeOptions multi;
  int threads = 0;
  // ward+srf: the Blinn-Phong lobe already fitted on the same lights (the Ward start), not
  // owned; nullptr = fit it here.
  const BlinnPhongParams* phong_start = nullptr;
};

struct ExtendedFitSummary {
  bool run = false;
  WardFitSummary ward;                // ward+srf
  int lobes = 0;                      // multi-phong+srf: k chosen
  std::vector<double> cv_rmse8;       // multi-phong+srf: CV error for k = 1..max_lobes (0 = not tried)
  std::string why;                    // how k was chosen
  LinearFitSummary residual;
  double seconds = 0;

  nlohmann::json ToJson() const;
};

// Fits `material->model` (IsExtendedModel) on `lights` into `material` (from NewMaterial):
// its params ("ward" or "lobes") and per-pixel channels.
ExtendedFitSummary FitExtendedModel(const FitInputs& inputs, const std::vector<int>& lights,
                                    const ExtendedFitOptions& options, core::Material* material);

// The lobe at one pixel: radiance per channel for pixel p (index y·width + x), normal n, light
// l, view v.
using PixelLobe = std::function<void(int64_t p, const float* n, const float* l, const float* v, float* rgb)>;

// Per pixel and channel s = argmin Σ_k (H_k·s − (I_k − lobe_k))² + λ|s|² over the valid samples of
// `lights` (not saturated, not black, N·L > 0), into the material's channels s.R.x .. s.B.z.
LinearFitSummary FitSrfOverLobe(const FitInputs& inputs, const std::vector<int>& lights, const PixelLobe& lobe,
                                const LinearFitOptions& options, core::Material* material);

}  // namespace photorig::fit
