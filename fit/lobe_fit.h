#pragma once
// The global Blinn-Phong lobe (paper eq. 2) by Levenberg-Marquardt (Ceres).
//
//  - Paper mode (the paper's BTF procedure): one observation per image and channel, the mean
//    radiance over the mask. The model is the mean of f_r over the same pixels, each with its
//    own N, L, V (for a flat sample under directional light all pixels agree and this is the
//    paper's fit on the sample's BRDF). Where normals or lights vary per pixel the means are
//    taken over `sample_pixels` pixels spread over the mask, for model and data alike.
//  - Pooled mode: every valid sample of `sample_pixels` pixels is its own observation.
//
// kd, ks >= 0 by bounds; n = ExponentFromParameter(u) stays in (1, 1e4) smoothly; n shared
// by the channels or per channel. Initialised by a grid over n with kd, ks by non-negative
// linear least squares, then refined by LM. When the lobe explains (almost) nothing, it is
// dropped: ks = 0, n = 1 (unidentified), lobe = false, and the summary says so.

#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "fit/inputs.h"
#include "fit/models.h"

namespace photorig::fit {

struct LobeFitOptions {
  // kAuto: paper mode on flat normals (the paper's BTF procedure), pooled where the normals
  // vary per pixel — there the image means of a curved or bumpy sample leave the lobe
  // unidentified (held-out rel MSE, paper -> pooled: diligent_ball 1.38 -> 1.42 %, uw gray
  // 1.31 -> 1.20 %, the simulated bumpy sample 18.5 -> 1.8 %).
  enum class Mode { kPaper, kPooled, kAuto };
  Mode mode = Mode::kAuto;
  // One n for R, G, B (true) or one per channel.
  bool shared_exponent = true;
  // Robust loss on each observation, with scale loss_scale (radiance units).
  enum class Loss { kNone, kHuber, kCauchy };  // "none", "huber", "cauchy" (ParseLoss)
  Loss loss = Loss::kNone;
  double loss_scale = 0.05;
  // Pixels sampled over the mask (paper mode with varying N/L/V, and pooled mode). >= 1.
  int sample_pixels = 1024;
  // LM stopping: iterations and tolerances (Ceres semantics).
  int max_iterations = 100;
  double function_tolerance = 1e-10;
  double parameter_tolerance = 1e-10;
  double gradient_tolerance = 1e-12;
  // The lobe is dropped when it lowers the cost of the diffuse-only fit by less than this
  // fraction of the data energy (0.5 Σ target²). [0, 1).
  double drop_cost_fraction = 1e-7;
  // Pooled mode: also drop the lobe when it does not pay for its parameters by the Bayesian
  // information criterion: with m = 3 × observations residuals and k = 3 (ks) + 1 or 3 (n)
  // extra parameters, it is kept only when m · ln(C_diffuse / C_lobe) > k · ln m. A narrow
  // lobe fitted to a handful of pixels at N·H ≈ 1 (n → 10⁴, ks ≫ 1) lowers the cost by a few
  // parts in 10⁵ and would light unseen directions with a spike (uw gray, sRGB-decoded:
  // held-out rel MSE 43.7 % with it, 1.20 % without). Paper mode is exempt: its K image
  // means leave model misfit, not noise, and the per-pixel residual takes up what the lobe
  // leaves (diligent_ball: the lobe lowers the means' cost by only 2.6 %, yet held-out
  // rel MSE is 1.38 % with it and 2.36 % without).
  bool information_criterion = true;
  int threads = 1;  // Ceres threads

  bool IsValid(std::string* why) const;
};

struct LobeFitSummary {
  bool run = false;
  BlinnPhongParams params;
  std::string mode;          // "paper" or "pooled" (what ran; "auto" resolved)
  int64_t observations = 0;  // residual blocks
  int iterations = 0;
  double initial_cost = 0;  // after the grid initialisation
  double final_cost = 0;
  std::string termination;  // Ceres' termination message
  bool converged = false;
  std::string lobe_note;  // why the lobe was kept or dropped
  double seconds = 0;

  std::string BriefReport() const;
  // The fit report's "lobe" object (mode, params, observations, iterations, costs,
  // termination, converged, note), and back (run = true; InputError naming `source`).
  nlohmann::json ToJson() const;
  static LobeFitSummary FromJson(const nlohmann::json& json, const std::string& source);
};

// The names of LobeFitOptions::Loss ("none", "huber", "cauchy"), and the parse of --loss.
const char* LossName(LobeFitOptions::Loss loss);
std::optional<LobeFitOptions::Loss> ParseLoss(std::string_view name);

LobeFitSummary FitLobe(const FitInputs& inputs, const std::vector<int>& lights, const LobeFitOptions& options);

// The mode FitLobe runs for these normals (kAuto resolved; kPaper and kPooled as given).
LobeFitOptions::Mode ResolveLobeMode(LobeFitOptions::Mode mode, bool flat_normals);

// The Ceres cost of one observation: target (3 channels) against the mean of f_r over
// `count` (N·L, N·H) pairs. Exposed for the GradientChecker test. kNParams = 1 (shared n)
// or 3 (per channel). Parameters: kd[3], ks[3], u[kNParams] with n = ExponentFromParameter(u).
template <int kNParams>
struct LobeCost {
  const float* nl = nullptr;
  const float* nh = nullptr;
  int count = 1;
  double target[3] = {0, 0, 0};
  const double* log_nh = nullptr;  // Evaluate: ln(nh) per sample where nh > 0 (precomputed), or null

  template <typename T>
  bool operator()(const T* kd, const T* ks, const T* u, T* residual) const;
  // The same residual with its Jacobian written out (row-major 3 × 3, 3 × 3, 3 × kNParams; any
  // may be null): the solver's cost function. Autodiff carried 7 (or 9) dual numbers through
  // every sample's power; checked against it in tests/fit/blinn_phong_test.cpp.
  void Evaluate(const double* kd, const double* ks, const double* u, double* residual, double* jacobian_kd,
                double* jacobian_ks, double* jacobian_u) const;
};

// Pooled mode's batched cost without a robust loss: `count` samples, each its own 3
// residuals (not averaged), with an analytic Jacobian of the same f_r as LobeCost<kNParams>
// with count = 1 (the cut below which the lobe is 0 included). One Ceres block per batch
// instead of one autodiff block per sample: ~20x less work per LM iteration. `targets`
// holds 3 values per sample. Jacobians are row-major (3·count rows × 3, 3, kNParams
// columns); any may be null. Checked against LobeCost in tests/fit/blinn_phong_test.cpp.
template <int kNParams>
struct PooledLobeBatch {
  const float* nl = nullptr;
  const float* nh = nullptr;
  const double* targets = nullptr;
  int count = 0;
  const double* log_nh = nullptr;  // ln(nh) per sample where nh > 0 (precomputed), or null

  void Evaluate(const double* kd, const double* ks, const double* u, double* residuals, double* jacobian_kd,
                double* jacobian_ks, double* jacobian_u) const;
};

}  // namespace photorig::fit

#include "fit/lobe_fit_impl.h"
