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

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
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
  // The observations, as the Blinn-Phong lobe fit's (LobeFitOptions::Mode): kPaper = each
  // light's mean over the sampled pixels; kPooled = each sampled pixel under each light, with
  // its own N, L and V (saturated samples left out); kAuto = paper on flat normals, pooled on
  // curved ones. On a curved sample the image means leave the lobe unidentified: on uw cat the
  // paper-mode Ward lobe ran to αx = 1, ks ≈ 3.9 and a held-out error of 48.8 codes.
  LobeFitOptions::Mode mode = LobeFitOptions::Mode::kAuto;
  // LM stopping (Ceres semantics).
  int max_iterations = 100;
  double function_tolerance = 1e-10;
  double parameter_tolerance = 1e-10;
  // Fit αx ≠ αy and φ (true) or one isotropic α (false).
  bool anisotropic = true;
  // Starting tangent angles tried (evenly over [0, π)); the lowest final cost wins. >= 1.
  int phi_starts = 4;
  // Threads for the starting angles' solves (each solve is serial, so the result does not
  // depend on it); 0 = all cores.
  int threads = 0;

  bool IsValid(std::string* why) const;
};

struct WardFitSummary {
  bool run = false;
  WardParams params;
  int64_t observations = 0;
  int iterations = 0;       // summed over the starts
  double initial_cost = 0;  // of the isotropic start from the Blinn-Phong lobe
  double final_cost = 0;
  std::string termination;
  double seconds = 0;

  std::string BriefReport() const;
};

// Fits the Ward lobe on `lights`; `init` is the Blinn-Phong lobe on the same lights (start).
WardFitSummary FitWard(const FitInputs& inputs, const std::vector<int>& lights, const WardFitOptions& options,
                       const BlinnPhongParams& init);
// Refines `start` on `lights` by one anisotropic LM solve (options.max_iterations at most): the
// warm start of the cross-validation folds (fit/select.h).
WardFitSummary RefineWard(const FitInputs& inputs, const std::vector<int>& lights, const WardFitOptions& options,
                          const WardParams& start);

// One (light, pixel) sample of the Ward fit with everything in f_w (core/ward.h) that does not
// depend on the lobe's parameters computed once: the fit evaluates only the tangent frame's
// dependence on φ and the exponential per sample and LM iteration. With t = (cos φ, sin φ, 0),
// d = t·N: X = (t − dN)/|t − dN|, |t − dN|² = 1 − 2d² + d²|N|², H·X = (t·H − d·H·N)/|t − dN|,
// H·Y = H·(N × X) = t·(H × N)/|t − dN| (the same frame as core::WardTangentFrame, including its
// fall-back axis φ + 90°). WardTest.PrecomputedCostMatchesTheFormula holds it to core::Ward.
struct WardSample {
  double spec_scale = 0;    // sqrt(N·L / max(N·V, kMinCosView))
  double inv_hn2 = 0;       // 1 / (H·N)²
  double h_dot_n = 0;       // H·N
  double h_x = 0, h_y = 0;  // H·e_x, H·e_y
  double c_x = 0, c_y = 0;  // (H × N)·e_x, (H × N)·e_y
  double n_x = 0, n_y = 0;  // N·e_x, N·e_y
  double n2 = 1;            // |N|²
};
// The sample of normal n, light l, view v (unit, 3 floats each); false where the specular term
// is 0 whatever the parameters (N·L <= 0 or N·H <= 0). *n_dot_l gets max(N·L, 0).
bool MakeWardSample(const float* n, const float* l, const float* v, WardSample* sample, double* n_dot_l);

// Ceres cost of one observation (exposed for the GradientChecker test): target (3 channels)
// against the mean of the Ward radiance over `count` pixels, of which the `samples_count`
// samples are those with a specular term (MakeWardSample) and mean_n_dot_l = Σ max(N·L, 0) / count.
// Parameters: kd[3], ks[3], shape[3] = (u_x, u_y, φ) with α = WardAlphaFromParameter(u).
// Isotropic: u_y is ignored (α_y = α_x).
struct WardCost {
  const WardSample* samples = nullptr;
  int samples_count = 0;
  int count = 1;
  double mean_n_dot_l = 0;
  bool anisotropic = true;
  double target[3] = {0, 0, 0};

  template <typename T>
  bool operator()(const T* kd, const T* ks, const T* shape, T* residual) const {
    using std::cos;
    using std::exp;
    using std::sin;
    using std::sqrt;
    const T ax = core::WardAlphaFromParameter(shape[0]);
    const T ay = anisotropic ? core::WardAlphaFromParameter(shape[1]) : ax;
    const T inv_ax2 = T(1) / (ax * ax), inv_ay2 = T(1) / (ay * ay);
    const T c = cos(shape[2]), s = sin(shape[2]);
    T spec(0);
    for (int i = 0; i < samples_count; ++i) {
      const WardSample& w = samples[i];
      T tx = c, ty = s;
      T d = tx * w.n_x + ty * w.n_y;
      T norm2 = T(1) - T(2) * d * d + d * d * w.n2;
      if (!(norm2 > T(1e-8))) {  // N along t: the perpendicular axis (as core::WardTangentFrame)
        tx = -s, ty = c;
        d = tx * w.n_x + ty * w.n_y;
        norm2 = T(1) - T(2) * d * d + d * d * w.n2;
      }
      const T inv_norm2 = T(1) / norm2;
      const T hx = tx * w.h_x + ty * w.h_y - d * w.h_dot_n;
      const T hy = tx * w.c_x + ty * w.c_y;
      const T e = (hx * hx * inv_ax2 + hy * hy * inv_ay2) * inv_norm2 * w.inv_hn2;
      if (e > T(core::kMaxWardExponent)) continue;
      spec += w.spec_scale * exp(-e);
    }
    const T inv(1.0 / count);
    for (int ch = 0; ch < 3; ++ch) residual[ch] = kd[ch] * mean_n_dot_l + ks[ch] * spec * inv - T(target[ch]);
    return true;
  }
};

// WardCost's residual and its Jacobian written out (row-major 3 × 3 each for kd, ks and shape;
// any may be null): the solves' cost function. Autodiff carried 9 dual numbers through every
// sample's exponential; this is ~4x less work per LM iteration for the same values (checked
// against the autodiff Jacobian in tests/fit/extended_models_test.cpp).
void EvaluateWardCost(const WardCost& cost, const double* kd, const double* ks, const double* shape, double* residual,
                      double* jacobian_kd, double* jacobian_ks, double* jacobian_shape);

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
  // ward+srf: start LM from this Ward lobe (e.g. fitted on a superset of the lights) with one
  // anisotropic solve, skipping the isotropic stage and the φ starts; not owned; nullptr = the
  // full procedure (FitWard).
  const WardParams* ward_start = nullptr;
};

struct ExtendedFitSummary {
  bool run = false;
  WardFitSummary ward;           // ward+srf
  int lobes = 0;                 // multi-phong+srf: k chosen
  std::vector<double> cv_rmse8;  // multi-phong+srf: CV error for k = 1..max_lobes (0 = not tried)
  std::string why;               // how k was chosen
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
