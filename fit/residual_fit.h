#pragma once
// Per-pixel least squares for the residual models added for model selection (lambert,
// phong+srf+albedo, phong+srf2; fit/models.h lists their bases). Per pixel and channel:
//   q = argmin Σ_k w_k (r(N, L_k, H_k) · q − δ_k)² + λ|q|²,  δ = I − f_r (lambert: δ = I),
// one M×M system per pixel (M = 1, 4 or 6), shared by the colour channels. A sample gets
// weight 0 when saturated or black (SampleValidity) or below the pixel's horizon (N·L <= 0).

#include <cstdint>
#include <vector>

#include "core/material.h"
#include "fit/inputs.h"
#include "fit/linear_fit.h"
#include "fit/models.h"

namespace photorig::fit {

// Fills the residual channels of `material` (made by NewMaterial for a kind with
// IsResidualModel) from the samples of `lights`. `lobe` is required for the lobe models.
// Uses options.lambda, band_rows, threads and ill_conditioned_log10 (no "cond" channel).
LinearFitSummary FitResidual(const FitInputs& inputs, const std::vector<int>& lights, const BlinnPhongParams* lobe,
                             const LinearFitOptions& options, core::Material* material);

}  // namespace photorig::fit
