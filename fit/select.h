#pragma once
// Model selection (`photorig fit --model auto`, docs/model-selection.md): every candidate
// model is scored by k-fold cross-validation over the FITTED lights only (the lights held out
// by --holdout are never seen here), on a pixel subsample, and the cheapest model (bytes per
// pixel of its maps) whose cross-validated error is within `tolerance` of the best — or at or
// below the noise floor — is chosen.
//
//   E_m   = Σ_folds Σ (I − Î_m)² / Σ I² over the validation lights of every fold (relative MSE;
//           or the RMSE in 8-bit sRGB codes, SelectOptions::metric)
//   E*    = min_m E_m
//   T     = max(E* · (1 + tolerance), noise floor)          (floor only when use_noise_floor)
//   chosen = argmin_{m : E_m <= T} bytes_per_pixel(m), ties to the lower E_m.
//
// A candidate is a model and, for the one-lobe models under the automatic lobe fit, its lobe fit
// (paper or pooled). The Ceres-lobe candidates (ward+srf, multi-phong+srf) are scored last and
// dropped early when far behind (reject_factor); ward+srf's folds are warm-started (warm_start).
//
// Noise floor: from the dark frames of a capture set when it has them (EstimateDarkNoise), else
// the quantisation floor of the stored samples: step Δ of the file
// (1/255 in sRGB code values for 8-bit, 1/65535 for 16-bit, 0 for float), σ² = (gain·dI/dv·Δ)²/12
// per sample, as a relative MSE Σσ²/ΣI² over the same samples. It is a LOWER bound on the
// noise (shot and read noise come on top), so it only decides when the models already fit
// to the quantisation level.

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/blend.h"
#include "core/dataset.h"
#include "fit/extended_models.h"
#include "fit/inputs.h"
#include "fit/linear_fit.h"
#include "fit/lobe_fit.h"
#include "fit/metrics.h"
#include "fit/models.h"

namespace photorig::fit {

struct SelectOptions {
  // Models to compare; empty = every model (AllModels()).
  std::vector<ModelKind> candidates;
  // Folds over the fitted lights (see fold_mode).
  // 0 = automatic: one fold per light (leave-one-light-out) up to 16 fitted lights, else 6.
  // Clamped to the number of fitted lights; >= 2 otherwise.
  int folds = 0;
  // How fitted lights are grouped into folds: kDirection = k-means on the lights' (x, y)
  // direction components (each fold is a region of the dome, so cross-validation also measures
  // extrapolation to unsampled directions, which is what new lights in a viewer and lights held
  // out at the edge of a set ask for); kInterleaved = light i of the fit list in fold i mod k.
  // Identical for leave-one-light-out.
  enum class FoldMode { kDirection, kInterleaved } fold_mode = FoldMode::kDirection;
  // Cross-validation runs on at most this many masked pixels (an even spread over the mask;
  // the per-pixel terms of every model are independent per pixel). >= 100.
  int max_pixels = 20000;
  // ... and on at most about this many pixel-light samples: pixels = min(max_pixels,
  // max(1000, max_samples / fitted lights)); 0 = max_pixels alone. The CV error's spread comes
  // from the lights (folds), not from the pixels, once there are thousands of them
  // (docs/model-selection.md, "Cost"); this bounds the selection's time and the blend's store
  // of out-of-fold predictions (12 bytes a sample per candidate) on many-light sets. 200 000
  // (was 400 000): every real set's choice is the same at both (docs/model-selection.md, "The
  // sample budget"), at 0.6 of the selection's time on diligent_ball.
  int64_t max_samples = 200000;
  // The blend (docs/model-selection.md, "The blend"): after the single candidates, weighted sums
  // of 2 or 3 of the best `blend_pool` of them, one per model (weights >= 0 summing to 1, by stacking on their
  // out-of-fold predictions, themselves cross-validated fold by fold) are scored, and the best
  // is one more candidate, `blend`, at the bytes of all its parts. blend_pool in [2, 6].
  bool blend = true;
  int blend_pool = 6;
  // Of those sums, the best `blend_shortlist` in the linearised metric (from the folds' Gram
  // matrices) are scored on the samples; the rest are not. >= 1.
  int blend_shortlist = 8;
  // --model auto takes the blend only when its CV error is below the best single model's by
  // more than this fraction and by more than twice the fold-by-fold SE of the difference: the
  // weights are fitted on the very predictions that score it, and on uw cat a 4.1 % CV gain
  // (1.2 SE) came with a 7 % loss on the held-out lights (docs/model-selection.md, "The blend").
  double blend_min_gain = 0.05;
  // --model blend: the blend is chosen whatever its score; its parts may then be one candidate
  // alone (weight 1) where no sum of two or three scores better.
  bool force_blend = false;
  // How a candidate's fold errors make its CV error (CandidateScore::cv_error), which the rule
  // compares (docs/model-selection.md, "Pooled or per fold"): kGeometric, the geometric mean of
  // its per-fold errors (each fold's metric over that fold's samples), so that every fold counts
  // alike in relative terms; kPooled, the metric over all folds' samples at once, where the one
  // or two lights that every model extrapolates worst to dominate (their fold errors are 2-4x
  // the others' on the 12-light sets) and decide between models by a few codes there. The
  // early rejection compares pooled partial errors either way.
  enum class Aggregate { kPooled, kGeometric } aggregate = Aggregate::kGeometric;
  // Relative tolerance on the cross-validated error (0.01 = 1%). Range [0, 1].
  double tolerance = 0.01;
  // How the threshold T is set from the scores (docs/model-selection.md, "The criterion"):
  // kTolerance: T = E*·(1 + tolerance); kOneSe: T = E* + the standard error over folds of the
  // difference between a candidate and the best (paired, fold by fold), at least E*·(1 + tolerance).
  enum class Rule { kTolerance, kOneSe } rule = Rule::kTolerance;
  // Bias correction of the fold errors (docs/model-selection.md, "Burman's correction"): each
  // fold is fitted on (k−1)/k of the lights, which penalises the models with more terms. kBurman
  // (Burman 1989): fold f's error, in the metric's squared scale (MSE of codes, or the relative
  // MSE), gets mse_all(fit on every light) − mse_all(fit without fold f), mse_all over every
  // fitted light of the selection on every `correction_stride`-th subsample pixel (one pixel set
  // for all the fits, so the difference is paired); the per-fold error is then sqrt(max(0, ·))
  // (pooled: the correction weighted by the folds' samples). One more fit per candidate. The early
  // rejection and the blend use the uncorrected errors. kNone = off (the default). stride >= 1.
  enum class CvCorrection { kNone, kBurman } cv_correction = CvCorrection::kNone;
  int correction_stride = 1;
  // The error compared: relative MSE in linear radiance (kRelMse, dominated by the brightest
  // samples, i.e. highlights) or RMSE in 8-bit sRGB codes (kRmse8, closer to what a viewer
  // shows and to what RTI tools report).
  // kRmseCode: RMSE in the file's own codes on an 8-bit scale (ErrorStats::sse_code); the same
  // as kRmse8 on sRGB-decoded sets with unit gains. FitLoaded uses it in place of kRmse8 for an
  // 8-bit set decoded as linear codes (where the sRGB8 of the decoded codes is no display value).
  enum class Metric { kRelMse, kRmse8, kRmseCode } metric = Metric::kRmse8;
  // A model with M per-pixel terms per channel is a candidate only when every training fold
  // holds at least M + min_extra_lights lights: near M = lights least squares interpolates the
  // noise, and cross-validation, which fits on fewer lights than the final fit, cannot see it.
  int min_extra_lights = 2;
  // Accept every model at or below the noise floor (see above).
  bool use_noise_floor = true;
  // Stored sample depth of the dataset (8, 16 or 32 = float) and whether 8-bit files are sRGB
  // coded: the quantisation noise floor.
  int bits_per_sample = 16;
  bool srgb = true;
  // Temporal noise variance per channel of the stored (normalised) samples, from the dataset's
  // dark frames (EstimateDarkNoise); negative = unknown (quantisation floor only).
  std::array<double, 3> dark_variance = {-1, -1, -1};
  std::string dark_source;  // where dark_variance came from (for the report)
  // Early rejection of the candidates with a Ceres lobe per fold (ward+srf, multi-phong+srf; the
  // others cost little and are always scored on every fold): once such a candidate has been scored
  // on `reject_after_folds` folds (0 = automatic: max(2, ceil(folds / 3))), it is dropped when its error pooled over
  // the folds done exceeds reject_factor × that of the best candidate already scored on every fold, over the same folds
  // (candidates are scored one after another, the ones with a Ceres lobe per fold last). A dropped
  // candidate cannot be chosen: unless its remaining folds reversed the ranking by more than the
  // factor it would have been far outside the tolerance. 0 = never reject. 0 or >= 1.
  double reject_factor = 1.25;
  int reject_after_folds = 0;
  // ward+srf in the folds: start each fold's LM from the Ward lobe fitted once (the full multi-start
  // procedure, FitWard) on all the fitted lights and run one anisotropic solve of at most
  // `fold_ward_iterations` iterations (false: the full procedure in every fold). >= 1.
  bool warm_start = true;
  int fold_ward_iterations = 25;
  // The lobe fit is chosen too: when the given lobe fit is automatic (LobeFitOptions::Mode::kAuto,
  // the default: paper on flat normals, pooled on curved ones), the models fitted with one global
  // Blinn-Phong lobe per fold (phong, phong+srf, phong+srf+albedo, phong+srf2) are scored twice, with
  // the paper's lobe fit (image means) and with the pooled one (sampled pixels with their own N, L,
  // V), as two candidates; the chosen candidate's lobe fit is the final fit's
  // (SelectSummary::chosen_lobe_fit). A lobe fit named by the caller (kPaper, kPooled) is kept.
  // With `lobe_fit_on_paper_model`, only the paper's model (phong+srf) is scored with both; the
  // other lobe models are scored with the lobe fit it scores better with (they share its lobe:
  // the lobe fit is a property of the data; on diligent_ball and the uw sets, where all eight
  // were scored, the same lobe fit won for all four models; docs/model-selection.md, "Cost").
  bool try_both_lobe_fits = true;
  bool lobe_fit_on_paper_model = true;
  // The global lobe fits inside the selection (every fold, and the extended candidates' starts)
  // use at most this many sampled pixels and LM iterations (0 = as given; the final fit keeps
  // the given lobe options). Off by default: with the `fast` preset's 256 and 20 on diligent_ball
  // the selection's CPU fell 26 -> 21 s, but at 4000 CV pixels the pooled lobe's CV error rose
  // 3.02 -> 4.04 sRGB8 and the choice moved to the paper lobe, 13% worse on held-out lights
  // (docs/model-selection.md, "Cost").
  int fold_lobe_sample_pixels = 0;
  int fold_lobe_iterations = 0;
  // Options of the extended candidates (ward+srf, multi-phong+srf) inside each fold.
  WardFitOptions ward;
  MultiLobeOptions multi;
  // Worker threads; 0 = all cores.
  int threads = 0;
  // Progress over the candidates on stderr (core/progress.h: a bar on a terminal, lines in a pipe).
  bool progress = false;

  bool IsValid(std::string* why) const;
};

struct CandidateScore {
  ModelKind kind = ModelKind::kPhongSrf;
  // Its lobe fit: "paper" or "pooled" (SelectOptions::try_both_lobe_fits), "" = the given one.
  std::string lobe_fit;
  ErrorStats cv;                     // summed over the validation lights of all folds
  std::vector<ErrorStats> per_fold;  // one per fold (samples == 0: not scored)
  std::vector<double> fold_errors;   // the metric of each scored fold (NaN: not scored)
  double cv_error = 0;               // SelectOptions::aggregate of the metric over the folds scored
  double cv_se = 0;                  // standard error over folds: sd(fold errors) / sqrt(folds)
  double diff_se = 0;                // SE over folds of (this − best), fold by fold (0 for the best)
  std::string dropped_reason;        // why it cannot be chosen ("" = it could)
  int bytes_per_pixel = 0;
  bool acceptable = false;  // E_m <= T
  bool eligible = true;     // enough lights for its terms (min_extra_lights); else not scored
  double seconds = 0;       // fitting + scoring, all folds
  int folds_scored = 0;     // folds its error `cv` covers
  bool rejected = false;    // dropped early (SelectOptions::reject_factor): cv covers folds_scored folds only
  std::vector<core::BlendPart> parts;  // kind == kBlend: its parts and their weights (fitted on every fold)
  // SelectOptions::cv_correction kBurman: each fold's correction, in the metric's squared scale
  // (NaN: not scored); empty = uncorrected (off, a dropped candidate, the blend).
  std::vector<double> fold_corrections;
};

struct SelectSummary {
  bool run = false;
  ModelKind chosen = ModelKind::kPhongSrf;
  std::string chosen_lobe_fit;         // "paper" / "pooled": fit the chosen model with it; "" = as given
  std::vector<CandidateScore> scores;  // sorted by cross-validated error, best first
  int folds = 0;
  int64_t pixels = 0;  // masked pixels used
  int fit_lights = 0;
  std::string metric;      // "rel_mse", "rmse_srgb8" or "rmse_code8"
  std::string aggregate;   // "geometric" or "pooled" (SelectOptions::aggregate)
  std::string rule;        // "tolerance" or "one_se"
  double best_cv = 0;      // E*
  double best_se = 0;      // the best candidate's cv_se
  double threshold = 0;    // T
  double noise_floor = 0;  // relative MSE
  std::string noise_floor_source;
  // "none" or "burman" (SelectOptions::cv_correction)
  std::string cv_correction = "none";
  std::string why;      // one sentence: why the chosen model
  int rejected = 0;     // candidates dropped early
  int multi_lobes = 0;  // multi-phong+srf: lobes used in the folds (0 = not a candidate)
  std::string multi_why;
  // The blend candidate's parts (empty when no blend was scored) and how they were chosen.
  std::vector<core::BlendPart> blend_parts;
  std::string blend_why;
  // SelectOptions::lobe_fit_on_paper_model: which lobe fit the lobe models were scored with, and
  // why ("" = both, or the given one).
  std::string lobe_fit_why;
  double seconds = 0;
  // Wall seconds of each stage, in order ("fold_lobes", "candidates" (with "multi_lobes (in candidates)",
  // multi-phong+srf's choice of k, when it survives its screening), "blend").
  std::vector<std::pair<std::string, double>> stage_seconds;

  std::string BriefReport() const;  // several lines: the table and the reason
  nlohmann::json ToJson() const;
};

// "rel_mse", "rmse_srgb8" or "rmse_code8"; the ErrorStats field of that name.
const char* MetricName(SelectOptions::Metric metric);
double MetricOf(const ErrorStats& e, SelectOptions::Metric metric);

// Noise of a capture set's dark frames (states of kind "dark" with a frame; docs/formats.md):
// with two or more, the temporal variance σ² = mean((d_i − d_j)²)/2 over the masked pixels of
// consecutive pairs (fixed-pattern offsets cancel); with one, its spatial variance over the
// mask (an upper bound: fixed pattern included). In stored normalised units, per channel.
struct DarkNoise {
  bool found = false;
  std::array<double, 3> variance = {0, 0, 0};
  int frames = 0;
  std::string source;  // e.g. "2 dark frames (dark-start, dark-end): temporal variance"
};
DarkNoise EstimateDarkNoise(const core::Dataset& dataset, const std::vector<uint8_t>& mask);

// The selection's options for a fit of `dataset` on `inputs`, the one preparation the
// in-memory, streaming and tiled fits and bench loo share: `base` with the data set's sample
// depth and transfer, threads resolved (0 = `threads`), and the sRGB8 metric scored in the
// file's own codes where an 8-bit set is read as linear codes (those codes are its display
// values: ScoresInFileCodes).
SelectOptions SelectOptionsFor(SelectOptions base, const FitInputs& inputs, const core::Dataset& dataset, int threads);

// Scores the candidates on `inputs` (normals already estimated) over `fit_lights`.
// `lobe` and `linear` are the fit options used for every candidate.
// The candidate's name in reports: the model name, then " (paper lobe)" / " (pooled lobe)" where
// the selection chose the lobe fit too.
std::string CandidateName(const CandidateScore& c);

SelectSummary SelectModel(const FitInputs& inputs, const std::vector<int>& fit_lights, const SelectOptions& options,
                          const LobeFitOptions& lobe, const LinearFitOptions& linear);

}  // namespace photorig::fit
