#pragma once
// The fit report (docs/formats.md "Fit report", `photorig.fit-report/1`) as typed fields: what
// the fit's stages found, and what its users (the CLI, the benchmarks, the streaming and tiled
// fits, the HTML page) read. FitSummary::ToJson() is the one writer of the report's JSON; the
// in-memory, streaming and tiled fits fill the same fields.

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/blend.h"
#include "fit/extended_models.h"
#include "fit/linear_fit.h"
#include "fit/lobe_fit.h"
#include "fit/metrics.h"
#include "fit/normals.h"

namespace photorig::fit {

// How `--decode auto` chose the working space of an 8-bit set without a colour profile
// (CompareDecodes): the report's "decode_choice".
struct DecodeChoice {
  bool linear = false;  // "chosen": "linear" (true) or "srgb"
  std::string why;      // one sentence, with both decodings' CV errors
  struct Candidate {
    std::string decode;  // "srgb" or "linear"
    std::string model;   // the decoding's chosen model
    double cv_error = 0, cv_se = 0, held_out_rmse_code8 = 0;
  };
  std::array<Candidate, 2> candidates;  // sRGB, then linear
  nlohmann::json other_selection;       // the losing decoding's "selection" object

  nlohmann::json ToJson() const;
};

struct FitSummary {
  bool run = false;
  std::string model;    // the fitted model's name (--model auto: the chosen one)
  std::string quality;  // the --quality preset
  ErrorStats fit;       // aggregate over fitted lights
  ErrorStats held_out;  // aggregate over held-out lights (samples 0 when none)
  ErrorStats loo;       // aggregate over held-out lights, leave-one-out (when requested)
  double seconds = 0;   // wall, the fit (timings_s.fit_total)

  struct Dataset {
    std::string path;  // the folder's name
    std::string format, transfer;
    int lights = 0, width = 0, height = 0;
  } dataset;
  struct Lights {
    std::vector<int> fit, held_out;  // dataset indices
    int holdout = 0, light_stride = 1;
  } lights;
  std::vector<std::string> warnings;  // degenerate inputs (CheckFittable)
  struct Geometry {
    std::string light_model, light_model_note;
    bool per_pixel_view = false;
    int64_t mask_pixels = 0;
  } geometry;
  // The normals: the mode asked for and what EstimateNormals found (used = its mode).
  struct Normals {
    std::string requested;
    NormalsSummary used;
  };
  std::optional<Normals> normals;
  // --model auto (and --model blend's choice of parts): the selection's own object
  // (SelectSummary::ToJson), its brief text and, for the streaming fit, a note.
  struct Selection {
    nlohmann::json table;
    std::string brief, note;

    nlohmann::json ToJson() const;  // the report's "selection": the table with brief (and note)
  };
  std::optional<Selection> selection;
  std::optional<LobeFitSummary> lobe;  // lobe models
  int lobe_reduce = 0;                 // the streaming fit: the pass-1 reduction the lobe was fitted at (0 = none)
  struct Linear {
    LinearFitSummary fit;
    double lambda = 0;
  };
  std::optional<Linear> linear;                // models with per-pixel terms
  std::optional<ExtendedFitSummary> extended;  // ward+srf, multi-phong+srf
  int bytes_per_pixel = 0;                     // of the material (0: not known yet, pass 1)
  std::vector<core::BlendPart> blend_parts;    // a blend's parts ("blend": {"parts"}); empty otherwise
  struct Metrics {
    std::vector<ErrorStats> fit, held_out;  // per light
    int fit_pixel_stride = 1;
    // "rmse_metric": the RMSE the fit is judged in, rmse_code8 (the file's codes: an 8-bit set
    // read as linear codes, ScoresInFileCodes) or rmse_srgb8.
    bool file_codes = false;
    std::optional<int> held_out_pixel_stride;    // the streaming fit
    std::optional<std::vector<ErrorStats>> loo;  // --loo: per held-out light (aggregate: FitSummary::loo)
  };
  std::optional<Metrics> metrics;
  struct Streaming {
    std::string reason;  // why the fit streamed (set by the caller)
    int band_rows = 0, bands_fitted = 0, reduce = 0, reduce_jpeg_dct_images = 0, residual_tile_rows = 0;
    std::string compression;
    int preview_step = 0;
    int64_t in_memory_bytes_estimate = 0, streaming_bytes_estimate = 0;
    double lobe_means_max_rel_diff = -1;
  };
  std::optional<Streaming> streaming;
  struct Tiles {
    struct Tile {
      std::array<int, 2> bands{}, rows{};
      double seconds = 0;
    };
    std::vector<Tile> tiles;
    double globals_seconds = 0, merge_seconds = 0, task_seconds = 0;
  };
  std::optional<Tiles> tiles;  // the tiled fit
  std::optional<DecodeChoice> decode_choice;
  // Seconds by stage ("timings_s"; the stages differ between the in-memory, streaming and tiled
  // fits, and the CLI adds open, decode, write and total).
  std::map<std::string, double> timings_s;
  // Set by the CLI.
  std::string material;  // the material's file name
  // "srgb" when the material holds display values (a fit of 8-bit codes read as linear;
  // fit::RecordEncoding, docs/formats.md "Encoding"; or a --working-space display fit).
  std::optional<std::string> material_encoding;
  // "display" for a --working-space display fit of a linear set (FitOptions::WorkingSpace).
  std::optional<std::string> working_space;
  std::optional<int64_t> stack_bytes;      // the in-memory fit's decoded stack
  std::optional<std::string> memory_plan;  // the in-memory fit: why it did not stream

  std::string BriefReport() const;
  // The report: every field above under its key (docs/formats.md "Fit report").
  nlohmann::json ToJson() const;
  // Reads back the fields a report of the streaming fit's pass 1 holds (format, dataset, model,
  // quality, lights, warnings, geometry, selection, lobe, timings_s), for the tiled fit's file
  // of global terms; InputError naming `source`. ToJson(FromJson(j)) == j for such a report.
  static FitSummary FromJson(const nlohmann::json& json, const std::filesystem::path& source);
};

}  // namespace photorig::fit
