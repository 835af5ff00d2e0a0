#pragma once
// photorig fit: dataset → material (+ report). The pipeline of the seed paper (global
// Blinn-Phong lobe by LM, then the per-pixel residual s(P)·H) and the baselines (phong, PTM,
// PTM-LRGB, HSH2, HSH3) on identical inputs, masks and metrics.
//
// Stages (timed in the report): open, decode (parallel, once), normals, lobe, linear
// (residual / baseline coefficients), metrics, write.

#include <array>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/blend.h"
#include "core/dataset.h"
#include "core/image.h"
#include "core/material.h"
#include "fit/extended_models.h"
#include "fit/fit_report.h"
#include "fit/inputs.h"
#include "fit/linear_fit.h"
#include "fit/lobe_fit.h"
#include "fit/metrics.h"
#include "fit/models.h"
#include "fit/normals.h"
#include "fit/select.h"

namespace photorig::fit {

struct FitOptions {
  ModelKind model = ModelKind::kPhongSrf;
  NormalsOptions normals;
  LobeFitOptions lobe;
  LinearFitOptions linear;
  WardFitOptions ward;     // ward+srf
  MultiLobeOptions multi;  // multi-phong+srf
  SampleValidity validity;
  // The values the model is fitted to (docs/formats.md "Encoding"). kAsRead: the samples as the
  // set was read (linear radiance; for an 8-bit set read as linear codes, its codes, which
  // fit::RecordEncoding tags as display values). kDisplay (`--working-space display`): the sRGB
  // encoding of the linear radiance (stored × gain), as relight fits its PTMs and HSHs, so the
  // material holds display values (params "encoding": "srgb", provenance "working_space":
  // "display") and a web/.ptm/.rti export writes it without projection. Normals are estimated on
  // the linear samples; sample validity is judged on them too (the same samples are fitted);
  // the metrics score the decoded rendering against the linear samples (comparable with a
  // linear fit's); the selection scores the display values' 8-bit codes. An 8-bit set read as
  // linear codes is display-valued already: kDisplay changes nothing there.
  enum class WorkingSpace { kAsRead, kDisplay };
  WorkingSpace working_space = WorkingSpace::kAsRead;
  // Lights 0, K, 2K, ... are held out of the fit and scored apart (0 = none; K >= 2).
  int holdout = 0;
  // Leave-one-out: each held-out light is predicted by a fit on ALL other lights (needs
  // holdout >= 2; one extra fit per held-out light).
  bool loo = false;
  // Score the fitted lights on every `fit_metrics_stride`-th masked pixel (1 = all); held-out
  // lights are always scored on every pixel.
  int fit_metrics_stride = 1;
  // Use only every `light_stride`-th light of the set (image subset; 1 = all).
  int light_stride = 1;
  // Worker threads for decoding and fitting; 0 = all cores.
  int threads = 0;
  bool progress = false;             // progress bars on stderr while decoding
  std::string quality = "balanced";  // preset name, informational (see ApplyQuality)
  // --model auto: choose `model` by cross-validation over the fitted lights (fit/select.h);
  // the report gets a "selection" object.
  bool auto_model = false;
  SelectOptions select;
  // When set, FitModel uses this lobe instead of fitting one (the streaming fit fits the lobe
  // once on reduced images, then the per-pixel terms band by band; fit/stream_fit.h).
  const LobeFitSummary* given_lobe = nullptr;
  // --model blend: its parts and weights (core/blend.h). Empty: FitModel chooses them by
  // SelectModel on the lights it fits, with `select` and force_blend (docs/model-selection.md).
  std::vector<core::BlendPart> blend_parts;

  bool IsValid(std::string* why) const;
};

// Applies a --quality preset: "fast", "balanced" or "best" (docs/fit.md lists the knobs).
// Returns false (and why) for an unknown name.
bool ApplyQuality(const std::string& preset, FitOptions* options, std::string* why);

// The result of fitting one model on a light subset of prepared inputs.
struct ModelFit {
  core::Material material;
  LobeFitSummary lobe;
  LinearFitSummary linear;
  ExtendedFitSummary extended;  // ward+srf, multi-phong+srf
  double seconds = 0;
};
ModelFit FitModel(const FitInputs& inputs, const std::vector<int>& lights, const FitOptions& options);

struct FitResult {
  core::Material material;
  FitSummary summary;
  FitInputs inputs;  // as used (normals included); refers to the caller's stack
  std::vector<int> fit_lights, held_out_lights;
};

// Runs the pipeline on a loaded dataset (core::OpenDataset + core::LoadStack + core::LoadMask;
// the CLI times those stages and adds them to the report). The stack must outlive the result.
FitResult FitLoaded(const core::Dataset& dataset, const core::ImageStack& stack, const std::vector<uint8_t>& mask,
                    const FitOptions& options);

// The working space as a choice (docs/model-selection.md, "Working space"): an 8-bit set
// without a colour profile may hold sRGB codes or linear ones. Given the same --model auto fit
// run on both decodings (the fitted and held-out lights are the same), the decoding whose chosen
// candidate has the lower cross-validated RMSE in the file's own codes (ErrorStats::sse_code,
// the one error both decodings measure alike) wins; sRGB (the convention for untagged 8-bit
// files) is kept unless linear is lower by more than `tolerance` (relative). Both selections
// must have run. Returns the report's "decode_choice" (DecodeChoice::linear says which won).
DecodeChoice CompareDecodes(const FitResult& srgb, const FitResult& linear, double tolerance);
// The same decision on two selections' tables (SelectSummary::ToJson) alone, as `bench loo`
// makes it for every predicted light: the chosen candidates' CV errors in file codes (index 0 =
// sRGB, 1 = linear), their SEs and names, whether linear won and the sentence saying why.
struct DecodeComparison {
  bool linear = false;
  double cv[2] = {0, 0}, se[2] = {0, 0};
  std::string name[2];
  std::string why;
};
DecodeComparison CompareSelections(const nlohmann::json& srgb, const nlohmann::json& linear, double tolerance);
// Whether the decode is chosen that way for `dataset` opened with --decode auto: 8-bit samples
// that are not JPEG (JPEG files are sRGB by convention), with --model auto.
bool DecodeIsAChoice(const core::Dataset& dataset, const FitOptions& options);
// What a fit's material holds, recorded in what is written (docs/formats.md, "Encoding"): where
// the 8-bit samples were read as linear codes (--decode linear, or the choice above) the model
// predicts the file's codes / 255, which in an untagged 8-bit file are sRGB display values, so
// params gain "encoding": "srgb" (fit::Reconstructor decodes the sum; an export writes it without
// projection) and provenance "decode": "linear". Returns whether it did; other fits are
// unchanged. The fit's own figures (report, metrics) stay in its working space.
bool RecordEncoding(const core::Dataset& dataset, nlohmann::json* params, nlohmann::json* provenance);
// Whether FitOptions::WorkingSpace::kDisplay re-encodes `dataset`'s samples: all but an 8-bit
// set read as linear codes (whose codes are the display values already).
bool DisplayNeedsEncoding(const core::Dataset& dataset);
// The inputs of a display-space fit (FitOptions::WorkingSpace::kDisplay): `in`'s masked rows
// with every sample the sRGB encoding of stored × gain, in `display` (float storage, allocated
// here; the result points at it), gain 1. Validity is that of `in`'s stored samples, carried by
// value: a saturated sample's channels are set above every valid value (the copy's saturation
// threshold), a black one's (zero weight in the fits) to 0 with black threshold 0.
FitInputs DisplayInputs(const FitInputs& in, core::ImageStack* display, int threads);

struct EvalOptions {
  int threads = 0;
  // How 8-bit images are decoded (auto: sRGB; see core::ReadOptions). Use what the fit used.
  core::ReadOptions::Decode decode = core::ReadOptions::Decode::kAuto;
  SampleValidity validity;
  bool progress = false;
  // Score only where this mask image is set and inside this rectangle (x, y, w, h), as well
  // as on the material's own mask (--mask, --roi); unset = the material's mask alone.
  std::optional<std::filesystem::path> mask;
  std::optional<std::array<int, 4>> roi;
};

// Scores a saved material on every light of a dataset with the same image size; the report
// holds per-light and overall metrics (same JSON layout as the fit report's "metrics").
nlohmann::json EvaluateMaterial(const core::Material& material, const std::filesystem::path& dataset,
                                const EvalOptions& options);

// The fit's HTML page (fit/html_report.cpp, on core/html_report.h): the errors (or "no held-out
// lights"), the model-selection table, the lights on the dome and their error against
// elevation, the normal map, relit views under new lights, and for each light in `lights` the
// captured and relit images with an error map on a data-chosen scale (PNG files in
// "<html stem>_files/", cropped to the sample mask).
void WriteHtmlReport(const std::filesystem::path& html, const nlohmann::json& report, const core::Material& material,
                     const FitInputs& inputs, const std::vector<int>& lights);

}  // namespace photorig::fit
