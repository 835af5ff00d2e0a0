#pragma once
// Per-pixel linear least squares: the paper's residual stage (eq. 4, s = argmin Σ w (H·s − δ)²
// + λ|s|² on δ = I − f_r, a 3×3 system per pixel and channel) and the linear baselines (PTM,
// HSH) in one streaming kernel. The normal equations are accumulated once per pixel (the
// weights are shared by the colour channels) and solved by Cholesky; the right-hand sides are
// per channel. Tiled over bands of rows and multi-threaded; inner loops read the 16-bit (or
// float) stack directly.
//
// Weights: a sample gets weight 0 when saturated or black (SampleValidity) and, for
// phong+srf, when its light is below the pixel's horizon (N·L <= 0, attached shadow).

#include <cstdint>
#include <string>
#include <vector>

#include "core/material.h"
#include "fit/inputs.h"
#include "fit/models.h"

namespace photorig::fit {

// log10 condition number written when a pixel has too few valid samples to solve (s = 0).
inline constexpr float kCondNoData = 16.0f;

struct LinearFitOptions {
  // Tikhonov weight λ relative to the mean diagonal of the normal matrix (scale-free):
  // λ_eff = lambda · trace(AᵀWA)/m. Range [0, 1]; 0 = plain least squares (still guarded).
  double lambda = 1e-3;
  // Rows per tile (work unit of a thread). >= 1.
  int band_rows = 16;
  // Worker threads; 0 = all cores.
  int threads = 0;
  // A pixel whose log10 condition number exceeds this counts as ill-conditioned in the summary.
  double ill_conditioned_log10 = 4.0;

  bool IsValid(std::string* why) const;
};

struct LinearFitSummary {
  bool run = false;
  int64_t pixels = 0;            // masked pixels solved
  int64_t samples = 0;           // pixel-samples visited (pixels × lights)
  int64_t weighted_samples = 0;  // of which had weight 1
  int64_t no_data_pixels = 0;    // fewer valid samples than unknowns: coefficients 0
  int64_t ill_conditioned_pixels = 0;
  double cond_log10_mean = 0;  // phong+srf only
  double cond_log10_max = 0;
  double seconds = 0;

  std::string BriefReport() const;
};

// A material of `kind` with "mask" and "normal.*" filled from `inputs` and all other
// channels 0; params get "view"/"camera" and "light_model".
core::Material NewMaterial(ModelKind kind, const FitInputs& inputs);

// Fills the linear channels of `material` (made by NewMaterial for a kind with LinearTerms>0)
// from the samples of `lights`. `lobe` is required for phong+srf (δ = I − f_r).
LinearFitSummary FitLinear(const FitInputs& inputs, const std::vector<int>& lights, const BlinnPhongParams* lobe,
                           const LinearFitOptions& options, core::Material* material);

}  // namespace photorig::fit
