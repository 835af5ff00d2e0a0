#pragma once
// The streaming fit: `photorig fit` for image sets too large to decode into memory (41
// JPEGs of 12 megapixels are 2.9 GiB as a 16-bit stack). Memory stays bounded by a few bands
// of rows, whatever the image size. Same models, options, report and material as FitLoaded
// (fit/fit.h); docs/fit.md "Streaming fit" describes it.
//
//  Pass 1 — the global terms, on reduced images: every fitted image is decoded once at
//    1/`reduce` size (JPEG: the decoder's DCT scaling, block means of the sRGB codes; other
//    files: linear box means). On these reduced FitInputs run, as in FitLoaded, the normals
//    decision (--normals auto), model selection (--model auto) and the lobe fit (paper mode:
//    the image means over the mask; pooled: sampled pixels).
//  Pass 2 — the per-pixel terms, in bands of `band_rows` rows: all used images are open at
//    once and decoded top to bottom, band by band (core::ImageRowReader); each band becomes a
//    FitInputs of its own, on which the in-memory code runs unchanged (photometric stereo for
//    ps normals, FitModelWithLobe with the pass-1 lobe, ScoreLights for fitted and held-out
//    lights); the band's material rows go straight to the EXR (core::MaterialWriter: a
//    temporary file renamed into place at the end), and a point-sampled preview of the
//    material and of the shown lights is kept for the HTML report.
//
// What differs from FitLoaded, by design: the lobe, the normals verdict and the model choice
// come from the reduced images (the report states the factor and, for the paper lobe on a
// uniform set, the largest difference between the reduced and the exact full-resolution
// image means, measured in pass 2); --loo is not supported.

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/dataset.h"
#include "core/image.h"
#include "core/material.h"
#include "core/material_writer.h"
#include "fit/fit.h"
#include "fit/inputs.h"
#include "fit/lobe_fit.h"
#include "fit/metrics.h"
#include "fit/normals.h"

namespace photorig::fit {

struct StreamFitOptions {
  enum class Mode {
    kAuto,    // stream when the in-memory fit would need more than max_memory_mib
    kAlways,  // always stream
    kNever,   // never stream (FitLoaded)
  };
  Mode mode = Mode::kAuto;
  // Memory budget for the choice (MiB): the in-memory estimate (decoded stack + per-pixel maps,
  // StreamDecision) above this streams. >= 16.
  int64_t max_memory_mib = 768;
  // Rows of every image decoded, fitted and written together. Memory ∝ lights × band_rows ×
  // width × 6 bytes (16-bit storage); larger bands amortise per-band overheads. [1, 4096].
  int band_rows = 64;
  // Pass-1 reduction factor: 1, 2, 4 or 8, or 0 = auto (the largest factor that keeps the
  // reduced image at least 256 pixels on its short side).
  int reduce = 0;
  // Material EXR compression: "auto" (zip when the material is at most zip_max_mib
  // uncompressed, else none: zlib runs at ~40 MB/s, 14 CPU-s for a 12-MP phong+srf material),
  // or one of core::MaterialWriterOptions' names (zip, zips, rle, piz, none).
  std::string compression = "auto";
  int64_t zip_max_mib = 256;
  // Pass 1 for JPEGs: the decoder's DCT scaling (true; block means of sRGB codes, so the image
  // means the lobe sees are biased low by the texture's and noise's contrast — the report's
  // streaming.lobe_means_max_rel_diff) or a full decode box-averaged in linear space (false;
  // exact means, ~2x the pass-1 decode time).
  bool reduce_dct = true;
  // HTML preview: material and shown lights point-sampled to at most this width (pixels).
  int preview_width = 512;
  // Metrics: at most this many masked pixels per light are scored (every N-th; the fitted
  // lights also by FitOptions::fit_metrics_stride). 0 = all. Rendering a sample costs ~100 ns,
  // so scoring 41 lights on every pixel of 12 MP would cost as much as the fit.
  int64_t fit_metric_pixels = int64_t(1) << 18;
  int64_t held_out_metric_pixels = int64_t(1) << 20;
  // Residual tiles (LinearFitOptions::band_rows) are capped at this many pixels, so that a
  // tile's accumulators (64 B a pixel for phong+srf) stay in the core's L2 cache for wide images.
  int tile_pixels = 4096;

  bool IsValid(std::string* why) const;
};

// Memory the in-memory path would need and the streaming path will need, and the verdict.
struct StreamDecision {
  bool stream = false;
  int64_t in_memory_bytes = 0;  // decoded stack + per-pixel maps (normals, views, material)
  int64_t streaming_bytes = 0;  // reduced stack + band buffers + mask + preview
  std::string reason;           // for the report and the console
};
StreamDecision DecideStreaming(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream);

struct StreamFitSummary {
  bool run = false;
  FitSummary fit;                      // same fields and report layout as FitLoaded's ("streaming" added)
  int reduce = 0;                      // pass-1 factor used
  int bands = 0;                       // bands of rows fitted (with masked pixels)
  double lobe_mean_max_rel_diff = -1;  // reduced vs exact image means (paper lobe, uniform); -1 = n/a
  std::string compression;             // of the material written

  std::string BriefReport() const;
};

struct StreamFitResult {
  StreamFitSummary summary;
  // Point-sampled preview for WriteHtmlReport: a material and inputs at preview size, holding
  // the measured samples of `shown_lights` only.
  core::Material preview;
  std::unique_ptr<core::ImageStack> preview_stack;
  FitInputs preview_inputs;           // refers to *preview_stack
  std::vector<uint8_t> preview_mask;  // the mask at the preview's points
  std::vector<int> fit_lights, held_out_lights, shown_lights;
};

// Fits `dataset` (as opened by core::OpenDataset) in two passes over its files and writes
// the material to `material_path` (atomically). `shown_lights_max` limits the preview's
// lights (held-out lights first, else the first fitted light). InputError for options the
// streaming fit does not support (--loo). FitStreamGlobals, then StreamBands over all bands.
StreamFitResult FitStreaming(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                             const std::filesystem::path& material_path, int shown_lights_max = 12);

// --- the stages of FitStreaming, which the tiled fit (fit/tiles.h) runs as separate tasks ------

// Pass 1's result: the global terms every band uses (lights, normals verdict, model, lobe) and
// the report as pass 1 leaves it. ToJson/FromJson round-trip exactly (doubles are written with
// 17 significant digits), so bands fitted from a file of it equal bands fitted from it.
struct StreamGlobals {
  std::vector<int> fit_lights, held_out_lights;
  int reduce = 1;                          // pass-1 factor used
  int dct_images = 0;                      // pass-1 JPEGs reduced by DCT scaling
  ModelKind model = ModelKind::kPhongSrf;  // fitted (auto resolved)
  LobeFitOptions::Mode lobe_mode = LobeFitOptions::Mode::kAuto;
  LobeFitSummary lobe;                              // run = false for models without the lobe
  NormalsSummary normals;                           // the verdict; "ps" = photometric stereo per band
  bool uniform_paper = false;                       // reduced-vs-exact image means are measured
  std::vector<std::array<double, 4>> reduced_sums;  // per fitted light: Σ r, g, b and count
  FitSummary report;                                // pass 1's fields (FitSummary::FromJson reads them back)

  nlohmann::json ToJson() const;
  static StreamGlobals FromJson(const nlohmann::json& json, const std::filesystem::path& source);
};
// `mask`: core::LoadMask(dataset), loaded once by the caller and shared with StreamBands.
StreamGlobals FitStreamGlobals(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                               const std::vector<uint8_t>& mask);

// Pass 2's sums over a run of bands: what a tile hands the merge. Add() sums in order (the
// merged metrics equal the untiled fit's within float rounding: sums associate differently).
struct StreamBandTotals {
  int bands = 0;  // bands with masked pixels
  std::vector<ErrorStats> fit_stats, held_stats;
  LinearFitSummary linear;  // cond_log10_mean unused: cond_sum / solved pixels
  double cond_sum = 0;
  int64_t ps_failed = 0;
  std::vector<std::array<double, 4>> exact_sums;      // StreamGlobals::uniform_paper only
  nlohmann::json seconds = nlohmann::json::object();  // per stage, summed

  void Add(const StreamBandTotals& other);
  nlohmann::json ToJson() const;
  static StreamBandTotals FromJson(const nlohmann::json& json, const std::filesystem::path& source);
};

// Pass 2 of `dataset` with given global terms, in bands of StreamFitOptions::band_rows rows:
// the material's header, the band grid, the preview's sampling and the report. The same
// dataset, options and globals give the same bands, whichever process fits them.
class StreamBands {
 public:
  // Rows go to a sink in order, `rows` × width × channels floats (from a writer thread).
  using RowSink = std::function<void(int rows, const float* data)>;

  // `mask`: core::LoadMask(dataset) (the one FitStreamGlobals saw).
  StreamBands(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
              const StreamGlobals& globals, std::vector<uint8_t> mask);

  int width() const { return width_; }
  int height() const { return height_; }
  int bands() const { return bands_; }
  int band_rows() const { return stream_.band_rows; }
  const core::Material& header() const { return header_; }  // one row; model, params
  const std::vector<std::string>& channel_names() const { return names_; }
  const nlohmann::json& provenance() const { return provenance_; }
  // The final material's params: header()'s, with fit::RecordEncoding's "encoding".
  const nlohmann::json& material_params() const { return params_; }
  // The final material's writer options (compression, R,G,B preview).
  core::MaterialWriterOptions WriterOptions() const;
  // Preview grid rows [first, second) that bands [band_begin, band_end) hold.
  std::pair<int, int> PreviewRows(int band_begin, int band_end) const;

  // Allocates the result's preview (material, shown lights' samples) and lights.
  void StartPreview(int shown_lights_max, StreamFitResult* result) const;
  // Fits bands [band_begin, band_end) and hands their rows to `sink`; keeps their preview
  // samples in `result` (StartPreview first) unless null.
  StreamBandTotals FitBands(int band_begin, int band_end, const RowSink& sink, StreamFitResult* result) const;
  // Point-samples the material rows y0..y0+h (and, when `stack` is given, the shown lights'
  // samples of those rows) into the result's preview.
  void KeepPreview(int y0, int h, const float* rows, const core::ImageStack* stack, StreamFitResult* result) const;
  // The summary and report from the totals over every band; the preview's inputs.
  void Finish(const StreamBandTotals& totals, double seconds, StreamFitResult* result) const;

 private:
  const core::Dataset& dataset_;
  FitOptions options_;
  StreamFitOptions stream_;
  const StreamGlobals& globals_;
  FitOptions chosen_;  // the model and lobe of the globals
  NormalsOptions nopt_;
  bool band_ps_ = false;
  std::vector<float> file_normals_;  // --normals FILE, full resolution
  int width_ = 0, height_ = 0, bands_ = 0;
  core::StackStorage storage_ = core::StackStorage::kUInt16;
  PrepareInputsOptions prep_;
  std::vector<int> used_;  // fitted and held-out lights, ascending
  std::vector<uint8_t> mask_;
  std::optional<core::Image> flat_;
  int64_t mask_pixels_ = 0;
  int row_begin_ = 0, row_end_ = 0;  // rows with masked pixels
  int fit_stride_ = 1, held_stride_ = 1;
  core::Material header_;
  std::vector<std::string> names_;
  int nch_ = 0;
  nlohmann::json provenance_;
  nlohmann::json params_;
  std::string compression_;
  std::vector<int> shown_;
  int step_ = 1, off_x_ = 0, off_y_ = 0, pw_ = 0, ph_ = 0;
};

}  // namespace photorig::fit
