#pragma once
// Benchmarks of the fit (`photorig bench trade|loo`, docs/benchmarks.md): the speed/accuracy
// trade over models × quality presets × lobe fits with its Pareto front and chart, and the
// leave-one-light-out protocol (relight-cli's) for every model and for --model auto.

#include <functional>
#include <string>
#include <vector>

#include "core/dataset.h"
#include "core/svg_plot.h"
#include "fit/fit.h"

namespace photorig::fit {

// "auto" and the catalogue's models (core/material_model.h), in catalogue order; without the
// extended models unless `extended`.
std::vector<std::string> AutoAndModels(bool extended);

struct TradeOptions {
  // Model names (core/material_model.h) or "auto" (model selection): by default auto and every
  // model of the catalogue.
  std::vector<std::string> models = AutoAndModels(/*extended=*/true);
  std::vector<std::string> qualities = {"fast", "balanced", "best"};  // ApplyQuality presets
  // Lobe fits swept for the models with one Blinn-Phong lobe: auto (paper on flat normals,
  // pooled on curved), paper, pooled. The other models and auto run once, with the first.
  std::vector<std::string> lobe_fits = {"auto"};
  NormalsOptions::Mode normals = NormalsOptions::Mode::kAuto;
  int holdout = 8;  // held-out light spacing, >= 2
  int threads = 0;  // 0 = all cores

  bool IsValid(std::string* why) const;
};

struct TradeRow {
  std::string model, quality;  // quality: preset, plus " paper"/" pooled" for an explicit lobe fit
  double seconds = 0;          // wall, the fit
  double cpu_seconds = 0;      // process CPU time of the fit
  double fit_rel_mse = 0, held_rel_mse = 0, held_psnr = 0, held_rmse8 = 0;
  double held_rmse_code = 0;  // held-out RMSE in the files' own 8-bit codes
  int bytes_per_pixel = 0;
  std::string chosen;  // auto: the model it chose
  bool pareto = false;
};

struct TradeSummary {
  std::vector<TradeRow> rows;
  double decode_seconds = 0;  // once, shared by every row
  std::string title;          // dataset and holdout, for the chart

  std::string Markdown() const;  // sorted by held-out RMSE8
  std::string Csv() const;
  // Fit CPU time against held-out RMSE8 (log axes), one colour per model, Pareto rows marked.
  core::SvgDocument Chart() const;
};

// Marks the rows no other row beats in all of (CPU time, bytes per pixel, held-out RMSE8)
// and betters in one (CPU time, not wall: the figures are taken on shared machines).
void MarkPareto(std::vector<TradeRow>* rows);

// Decodes the dataset once and fits every row; `on_row` (optional) sees each row as it ends.
TradeSummary RunTrade(const core::Dataset& dataset, const TradeOptions& options,
                      const std::function<void(const TradeRow&)>& on_row = {});

struct LooOptions {
  // By default auto and the catalogue's models without the extended ones (ward+srf,
  // multi-phong+srf: their joint fits per left-out light are slow).
  std::vector<std::string> models = AutoAndModels(/*extended=*/false);
  std::string quality = "balanced";
  int every = 1;                                 // predict every N-th light only, >= 1
  int cv_pixels = 20000;                         // auto: pixels of its cross-validation
  double tolerance = SelectOptions().tolerance;  // auto: SelectOptions::tolerance
  // auto: SelectOptions::cv_correction
  SelectOptions::CvCorrection cv_correction = SelectOptions().cv_correction;
  int correction_stride = SelectOptions().correction_stride;  // auto: SelectOptions::correction_stride
  int threads = 0;

  bool IsValid(std::string* why) const;
};

struct LooModelResult {
  std::string model;
  ErrorStats stats;    // over the predicted lights
  double seconds = 0;  // all lights
  int lights = 0;
  std::vector<std::pair<std::string, int>> chosen;  // auto: how often each model was chosen
};

struct LooSummary {
  std::vector<LooModelResult> models;  // in LooOptions::models order
  std::string csv;                     // light,model,chosen,rel_mse,rmse_srgb8,seconds,rmse_code8
  // auto: every predicted light's selection, [{"light": k, "selection": SelectSummary::ToJson()}],
  // so that a rule can be studied on the tables the selection saw.
  nlohmann::json selections = nlohmann::json::array();

  std::string Markdown() const;
};

// For each predicted light k: normals, model selection (auto) and the fit see only the other
// lights; k is scored on every masked pixel. `on_light` (optional) after each light. With
// `linear_codes` (the same set opened with --decode linear; for an untagged 8-bit set opened
// with --decode auto, fit::DecodeIsAChoice), the auto rows choose the decoding for every
// predicted light as `photorig fit` does (fit::CompareSelections) and are fitted and scored in
// it; their "selections" entries say which ("decode", "decode_why"). Compare rows by their
// file-code RMSE then: rel MSE and sRGB8 are of each row's own decoding.
LooSummary RunLoo(const core::Dataset& dataset, const LooOptions& options,
                  const std::function<void(int light)>& on_light = {}, const core::Dataset* linear_codes = nullptr);

}  // namespace photorig::fit
