// photorig fit DATASET -o MATERIAL.exr: the paper's pipeline and its baselines (docs/fit.md);
// --model auto (the default) chooses among them (docs/model-selection.md).
#include "fit/fit.h"

#include <malloc.h>

#include <chrono>
#include <iostream>
#include <optional>

#include "batch/slurm.h"
#include "cli/commands.h"
#include "cli/decode_option.h"
#include "cli/mask_option.h"
#include "cli/validators.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/material.h"
#include "core/material_model.h"
#include "core/subprocess.h"
#include "core/timer.h"
#include "fit/export/export.h"
#include "fit/stream_fit.h"
#include "fit/tiles.h"

namespace photorig::cli {
namespace {

struct FitCliOptions {
  std::string dataset;
  MaskOverride mask_override;
  std::string calibration;
  std::string output;
  std::string model = "auto";
  int cv_folds = 0;
  int cv_pixels = 20000;
  double select_tolerance = 0.01;
  std::string candidates;
  bool no_noise_floor = false;
  std::string select_metric = "rmse8";
  std::string cv_split = "direction";
  std::string select_rule = "tolerance";
  std::string cv_aggregate = "geometric";
  std::string cv_correction = "none";
  int cv_correction_stride = 1;
  double cv_reject = 1.25;
  std::string normals = "auto";
  std::string decode = "auto";
  std::string working_space = "auto";
  std::string quality = "balanced";
  std::string report;
  std::string html;
  bool no_html = false;
  int holdout = 0;
  bool loo = false;
  int threads = 0;
  std::string lobe = "auto";
  std::string loss = "none";
  bool per_channel_n = false;
  double lambda = -1;
  int light_stride = 1;
  int sample_pixels = 0;
  bool progress = false;  // --progress: accepted, progress is on unless -q
  bool quiet = false;
  // Streaming fit (fit/stream_fit.h, docs/fit.md "Streaming fit").
  std::string stream = "auto";
  int64_t max_memory_mib = 768;
  int band_rows = 64;
  int reduce = 0;
  std::string exr_compression = "auto";
  bool exact_pass1 = false;
  int64_t metric_pixels = -1;
  // Tiled fit (fit/tiles.h, docs/fit.md "Tiled fit").
  int tiles = 0;
  std::string tile_stage = "all";
  int tile = -1;
  std::string tile_dir;
  bool keep_tiles = false;
  bool slurm = false;
  std::string partition;
  std::string time;
  std::vector<std::string> sbatch_args;
  int cpus_per_task = 2;
  int64_t mem_per_task_mib = 0;
};

using Clock = std::chrono::steady_clock;
using core::Since;  // core/timer.h

fit::StreamFitOptions StreamOptions(const FitCliOptions& o) {
  fit::StreamFitOptions s;
  if (o.stream == "auto")
    s.mode = fit::StreamFitOptions::Mode::kAuto;
  else if (o.stream == "always")
    s.mode = fit::StreamFitOptions::Mode::kAlways;
  else if (o.stream == "never")
    s.mode = fit::StreamFitOptions::Mode::kNever;
  else
    throw core::InputError({"", 0, 0, "--stream"}, "'" + o.stream + "': expected auto, always or never");
  s.max_memory_mib = o.max_memory_mib;
  s.band_rows = o.band_rows;
  s.reduce = o.reduce;
  s.compression = o.exr_compression;
  s.reduce_dct = !o.exact_pass1;
  if (o.metric_pixels >= 0) s.held_out_metric_pixels = o.metric_pixels;
  std::string why;
  if (!s.IsValid(&why)) throw core::InputError({"", 0, 0, "--max-memory/--band-rows/--reduce/--exr-compression"}, why);
  return s;
}

// Writes the report JSON (default: beside the material) and, unless --no-html, the HTML page
// beside it; returns the report's path.
std::filesystem::path WriteReports(const FitCliOptions& o, const fit::FitSummary& summary,
                                   const core::Material& preview, const fit::FitInputs& preview_inputs,
                                   const std::vector<int>& shown_lights) {
  std::filesystem::path report_path = o.report;
  if (report_path.empty()) {
    report_path = o.output;
    report_path.replace_extension(".report.json");
  }
  const nlohmann::json report = summary.ToJson();
  core::WriteFileAtomic(report_path, report.dump(2) + "\n");
  if (!o.no_html) {
    std::filesystem::path html = o.html;
    if (html.empty()) {
      html = report_path;
      html.replace_extension(".html");
    }
    fit::WriteHtmlReport(html, report, preview, preview_inputs, shown_lights);
  }
  return report_path;
}

void PrintNormalsAndLobe(const fit::FitSummary& summary) {
  if (summary.normals)
    std::cout << "normals: " << summary.normals->used.mode << " (" << summary.normals->used.reason << ")\n";
  if (summary.lobe) std::cout << "lobe: " << summary.lobe->lobe_note << "\n";
}

// The two-pass streaming fit: it writes the material itself, band by band.
void RunStreamingFit(const FitCliOptions& o, const fit::FitOptions& options, const fit::StreamFitOptions& stream,
                     const core::Dataset& dataset, const fit::StreamDecision& decision, double t_open,
                     Clock::time_point start) {
  // Each band allocates a few maps of ~10-20 MB (material rows, normals) and frees them; keep
  // glibc from returning them to the kernel between bands (page faults and zeroing were ~10%
  // of the CPU time on 12-MP images).
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  fit::StreamFitResult r = fit::FitStreaming(dataset, options, stream, o.output);
  fit::FitSummary& summary = r.summary.fit;
  summary.timings_s["open"] = t_open;
  summary.streaming->reason = decision.reason;
  summary.material = std::filesystem::path(o.output).filename().string();
  summary.timings_s["total"] = Since(start);
  const std::filesystem::path report_path = WriteReports(o, summary, r.preview, r.preview_inputs, r.shown_lights);
  if (summary.selection) std::cout << summary.selection->brief << "\n";
  std::cout << r.summary.BriefReport() << "\n";
  std::cout << "memory: " << decision.reason << "\n";
  PrintNormalsAndLobe(summary);
  std::cout << "wrote " << o.output << " and " << report_path.string() << " (total " << Since(start) << " s)\n";
}

// The stage command lines of a tiled fit's Slurm jobs: this command line without the options
// that say which stage to run or how to submit it.
std::vector<std::string> StageCommand(const std::string& stage) {
  static const std::vector<std::string> with_value = {"--tile-stage", "--tile",          "--partition",    "--time",
                                                      "--sbatch-arg", "--cpus-per-task", "--mem-per-task", "--threads"};
  std::vector<std::string> out = {core::SelfExecutable().string()};
  const std::vector<std::string>& args = CommandLine();
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--slurm" || a == "-q" || a == "--quiet") continue;
    const std::string name = a.substr(0, a.find('='));
    if (std::find(with_value.begin(), with_value.end(), name) != with_value.end()) {
      if (name == a) ++i;  // "--tile 3": skip the value too
      continue;
    }
    out.push_back(a);
  }
  out.insert(out.end(), {"--tile-stage", stage, "-q"});
  return out;
}

// `fit --tiles N`: all stages here, one after the other, or one stage (a cluster task), or the
// stages submitted to Slurm.
void RunTiledFit(const FitCliOptions& o, const fit::FitOptions& options, fit::StreamFitOptions stream,
                 const core::Dataset& dataset, double t_open, Clock::time_point start) {
  stream.mode = fit::StreamFitOptions::Mode::kAlways;
  const std::filesystem::path dir = o.tile_dir.empty() ? o.output + ".tiles" : o.tile_dir;
  const int bands = (dataset.info.height + stream.band_rows - 1) / stream.band_rows;
  const int tiles = static_cast<int>(fit::TileBands(bands, o.tiles).size());
  const std::string& stage = o.tile_stage;
  if (stage != "all" && stage != "globals" && stage != "tile" && stage != "merge")
    throw core::InputError({"", 0, 0, "--tile-stage"}, "'" + stage + "': expected all, globals, tile or merge");
  if ((stage == "tile") != (o.tile >= 0))
    throw core::InputError({"", 0, 0, "--tile"}, "--tile I goes with --tile-stage tile, and only with it");
  if (o.slurm) {
    if (stage != "all") throw core::InputError({"", 0, 0, "--slurm"}, "submits every stage: drop --tile-stage");
    batch::SlurmOptions so;
    so.photorig = core::SelfExecutable();
    so.partition = o.partition, so.time = o.time, so.sbatch_args = o.sbatch_args;
    so.cpus_per_task = o.cpus_per_task;
    const fit::StreamDecision d = fit::DecideStreaming(dataset, options, stream);
    // The streaming fit's own estimate, with room for the decoders and the allocator.
    so.memory_mib = o.mem_per_task_mib > 0
                        ? o.mem_per_task_mib
                        : std::max<int64_t>(256, d.streaming_bytes * 3 / 2 / (int64_t(1) << 20) + 256);
    const batch::TiledFitSubmission sub =
        batch::SubmitTiledFit(std::filesystem::absolute(o.output + ".slurm"), tiles, StageCommand, so);
    std::cout << "submitted a tiled fit of " << tiles << " tiles: globals job " << sub.globals_job
              << ", tiles job array " << sub.tiles_job << ", merge job " << sub.merge_job << " (" << so.memory_mib
              << " MiB a task; scripts and logs in " << sub.slurm_dir.string() << ")\n";
    return;
  }
  if (stage == "all" || stage == "globals") {
    const auto t = Clock::now();
    fit::FitTileGlobals(dataset, options, stream, o.tiles, dir);
    if (stage == "globals") {
      std::cout << "tiled fit: global terms of " << tiles << " tiles in " << Since(t) << " s -> "
                << (dir / "globals.json").string() << "\n";
      return;
    }
  }
  if (stage == "all" || stage == "tile") {
    const int n = stage == "tile" ? 1 : fit::TileCount(dir);
    for (int i = 0; i < n; ++i) {
      const int index = stage == "tile" ? o.tile : i;
      const auto t = Clock::now();
      fit::FitTile(dataset, options, stream, dir, index);
      std::cout << "tiled fit: tile " << index << " in " << Since(t) << " s\n";
    }
    if (stage == "tile") return;
  }
  // merge
  mallopt(M_MMAP_THRESHOLD, 64 << 20);
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
  fit::StreamFitResult r = fit::MergeTiles(dataset, options, stream, dir, o.output);
  fit::FitSummary& summary = r.summary.fit;
  summary.timings_s["open"] = t_open;
  summary.streaming->reason = "tiled fit (--tiles " + std::to_string(o.tiles) + ")";
  summary.material = std::filesystem::path(o.output).filename().string();
  summary.timings_s["total"] = Since(start);
  const std::filesystem::path report_path = WriteReports(o, summary, r.preview, r.preview_inputs, r.shown_lights);
  if (!o.keep_tiles) {
    std::error_code ec;
    std::filesystem::remove_all(dir, ec);
  }
  if (summary.selection) std::cout << summary.selection->brief << "\n";
  std::cout << r.summary.BriefReport() << " [" << summary.tiles->tiles.size() << " tiles]\n";
  std::cout << "wrote " << o.output << " and " << report_path.string() << " (total " << Since(start) << " s)\n";
}

// The command line's options as the fit's (InputError naming the option).
fit::FitOptions FitOptionsOf(const FitCliOptions& o) {
  fit::FitOptions options;
  std::string why;
  if (!fit::ApplyQuality(o.quality, &options, &why)) throw core::InputError({"", 0, 0, "--quality"}, why);
  const std::string model_names = "auto, " + core::ModelNameList();
  if (o.model == "auto") {
    options.auto_model = true;
  } else {
    const auto model = fit::ParseModelName(o.model);
    if (!model) throw core::InputError({"", 0, 0, "--model"}, "'" + o.model + "': expected " + model_names);
    options.model = *model;
  }
  options.select.folds = o.cv_folds;
  options.select.max_pixels = o.cv_pixels;
  options.select.tolerance = o.select_tolerance;
  options.select.use_noise_floor = !o.no_noise_floor;
  using Select = fit::SelectOptions;
  options.select.metric = ParseChoice<Select::Metric>(
      "--select-metric", o.select_metric, {{"rmse8", Select::Metric::kRmse8}, {"rel-mse", Select::Metric::kRelMse}});
  options.select.aggregate = ParseChoice<Select::Aggregate>(
      "--cv-aggregate", o.cv_aggregate,
      {{"geometric", Select::Aggregate::kGeometric}, {"pooled", Select::Aggregate::kPooled}});
  options.select.rule = ParseChoice<Select::Rule>(
      "--select-rule", o.select_rule, {{"tolerance", Select::Rule::kTolerance}, {"one-se", Select::Rule::kOneSe}});
  options.select.cv_correction = ParseChoice<Select::CvCorrection>(
      "--cv-correction", o.cv_correction,
      {{"none", Select::CvCorrection::kNone}, {"burman", Select::CvCorrection::kBurman}});
  options.select.correction_stride = o.cv_correction_stride;
  options.select.reject_factor = o.cv_reject;
  options.select.fold_mode = ParseChoice<Select::FoldMode>(
      "--cv-split", o.cv_split,
      {{"direction", Select::FoldMode::kDirection}, {"interleaved", Select::FoldMode::kInterleaved}});
  for (std::size_t at = 0; !o.candidates.empty() && at <= o.candidates.size();) {
    const std::size_t comma = std::min(o.candidates.find(',', at), o.candidates.size());
    const std::string name = o.candidates.substr(at, comma - at);
    const auto kind = fit::ParseModelName(name);
    if (!kind) throw core::InputError({"", 0, 0, "--candidates"}, "'" + name + "': expected " + model_names);
    options.select.candidates.push_back(*kind);
    at = comma + 1;
  }
  if (!options.select.IsValid(&why)) throw core::InputError({"", 0, 0, "model selection"}, why);
  if (o.normals == "auto")
    options.normals.mode = fit::NormalsOptions::Mode::kAuto;
  else if (o.normals == "flat")
    options.normals.mode = fit::NormalsOptions::Mode::kFlat;
  else if (o.normals == "ps")
    options.normals.mode = fit::NormalsOptions::Mode::kPs;
  else {
    options.normals.mode = fit::NormalsOptions::Mode::kFile;
    options.normals.file = o.normals;
    if (!std::filesystem::exists(options.normals.file))
      throw core::InputError({o.normals, 0, 0, "--normals"}, "expected auto, flat, ps or an existing normal-map file");
  }
  if (o.lobe == "paper")
    options.lobe.mode = fit::LobeFitOptions::Mode::kPaper;
  else if (o.lobe == "pooled")
    options.lobe.mode = fit::LobeFitOptions::Mode::kPooled;
  else if (o.lobe == "auto")
    options.lobe.mode = fit::LobeFitOptions::Mode::kAuto;
  else
    throw core::InputError({"", 0, 0, "--lobe"}, "'" + o.lobe + "': expected auto, paper or pooled");
  const auto loss = fit::ParseLoss(o.loss);
  if (!loss) throw core::InputError({"", 0, 0, "--loss"}, "'" + o.loss + "': expected none, huber or cauchy");
  options.lobe.loss = *loss;
  options.lobe.shared_exponent = !o.per_channel_n;
  if (o.sample_pixels > 0) options.lobe.sample_pixels = o.sample_pixels;
  if (o.lambda >= 0) options.linear.lambda = o.lambda;
  options.holdout = o.holdout;
  options.loo = o.loo;
  options.threads = o.threads;
  options.light_stride = o.light_stride;
  // Progress on stderr for the long stages (decode, model selection, streaming passes): a bar on
  // a terminal, lines in a pipe; -q silences it.
  options.progress = !o.quiet;
  options.select.progress = !o.quiet;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "fit options"}, why);
  return options;
}

// The in-memory fit: decode the set once, fit (on both decodings where the decode is a choice),
// write the material and the reports.
void RunInMemoryFit(const FitCliOptions& o, const fit::FitOptions& options, const core::OpenDatasetOptions& open,
                    const core::Dataset& dataset, const fit::StreamDecision& decision, double t_open,
                    Clock::time_point start) {
  auto t = Clock::now();
  const std::vector<uint8_t> mask = core::LoadMask(dataset);
  core::LoadStackOptions load;
  load.threads = o.threads;
  load.progress = !o.quiet;
  load.channels = 3;
  load.flat_saturation = options.validity.saturation;
  // The fit reads only masked pixels: decode the mask's bounding rows (PNG stops after them).
  core::MaskRows(mask, dataset.info.width, &load.row_begin, &load.row_end);
  const core::ImageStack stack = core::LoadStack(dataset, load);
  const double t_decode = Since(t);

  fit::FitResult result = fit::FitLoaded(dataset, stack, mask, options);
  // The working space as a choice: an untagged 8-bit set is also fitted on its linear codes, and
  // the decoding with the lower cross-validated error in file codes is kept (fit::CompareDecodes).
  std::optional<core::Dataset> linear_dataset;
  std::optional<core::ImageStack> linear_stack;
  const core::Dataset* fitted = &dataset;  // opened as the kept decoding reads it
  if (fit::DecodeIsAChoice(dataset, options)) {
    core::OpenDatasetOptions lin = open;
    lin.decode = core::ReadOptions::Decode::kLinear;
    linear_dataset = core::OpenDataset(o.dataset, lin);
    linear_stack = core::LoadStack(*linear_dataset, load);
    fit::FitResult linear = fit::FitLoaded(*linear_dataset, *linear_stack, mask, options);
    fit::DecodeChoice choice = fit::CompareDecodes(result, linear, options.select.tolerance);
    if (choice.linear) result = std::move(linear), fitted = &*linear_dataset;
    std::cout << choice.why << "\n";
    result.summary.decode_choice = std::move(choice);
  }
  fit::FitSummary& summary = result.summary;
  summary.timings_s["open"] = t_open;
  summary.timings_s["decode"] = t_decode;
  summary.stack_bytes = stack.bytes();
  summary.memory_plan = decision.reason;

  t = Clock::now();
  // The file says what it holds: a fit of 8-bit codes read as linear is in display values.
  nlohmann::json params = result.material.params, provenance = result.material.provenance;
  if (fit::RecordEncoding(*fitted, &params, &provenance)) summary.material_encoding = "srgb";
  fit::exporter::WriteMaterialWithPreview(o.output, result.material, params, provenance);  // + R,G,B preview
  summary.timings_s["write"] = Since(t);
  summary.material = std::filesystem::path(o.output).filename().string();
  summary.timings_s["total"] = Since(start);

  std::vector<int> shown = result.held_out_lights;
  if (shown.empty() && !result.fit_lights.empty()) shown = {result.fit_lights.front()};
  if (shown.size() > 12) shown.resize(12);
  const std::filesystem::path report_path = WriteReports(o, summary, result.material, result.inputs, shown);
  if (summary.selection) std::cout << summary.selection->brief << "\n";
  std::cout << summary.BriefReport() << "\n";
  PrintNormalsAndLobe(summary);
  std::cout << "geometry: " << summary.geometry.light_model_note << "\n";
  std::cout << "wrote " << o.output << " and " << report_path.string() << " (total " << Since(start) << " s)\n";
}

// --working-space (docs/formats.md "Encoding"): on an 8-bit set it is the decode (display: the
// codes, --decode linear; linear: --decode srgb), which `dataset` is reopened with; on a deeper
// or float set, display fits the sRGB encoding of the radiance (fit::FitOptions::WorkingSpace),
// in memory only.
void ApplyWorkingSpace(const FitCliOptions& o, fit::FitOptions* options, core::OpenDatasetOptions* open,
                       core::Dataset* dataset) {
  enum class Space { kAuto, kLinear, kDisplay };
  const Space space =
      ParseChoice<Space>("--working-space", o.working_space,
                         {{"auto", Space::kAuto}, {"linear", Space::kLinear}, {"display", Space::kDisplay}});
  if (space == Space::kAuto) return;
  if (dataset->info.bits_per_sample == 8 && !dataset->info.is_float) {
    const bool display = space == Space::kDisplay;
    if (o.decode == (display ? "srgb" : "linear"))
      throw core::InputError({"", 0, 0, "--working-space"},
                             "'" + o.working_space + "' with --decode " + o.decode + " on an 8-bit set: " +
                                 (display ? "display values are the files' codes (--decode linear)"
                                          : "a fit of the codes read as linear holds display values") +
                                 "; expected --decode auto or " + (display ? "linear" : "srgb") +
                                 " (docs/formats.md \"Encoding\")");
    open->decode = display ? core::ReadOptions::Decode::kLinear : core::ReadOptions::Decode::kSrgb;
    *dataset = core::OpenDataset(o.dataset, *open);  // the mask override follows (RunFit)
    return;
  }
  if (space == Space::kDisplay) {
    if (o.tiles > 0 || o.stream == "always")
      throw core::InputError({"", 0, 0, "--working-space"},
                             "'display' on a " + std::to_string(dataset->info.bits_per_sample) +
                                 "-bit set is fitted in memory only; expected no --tiles and --stream auto or never");
    options->working_space = fit::FitOptions::WorkingSpace::kDisplay;
  }
}

void RunFit(const FitCliOptions& o) {
  const auto start = Clock::now();
  fit::FitOptions options = FitOptionsOf(o);
  auto t = Clock::now();
  core::OpenDatasetOptions open;
  open.decode = ParseDecode(o.decode);
  open.calibration = o.calibration;
  core::Dataset dataset = core::OpenDataset(o.dataset, open);
  ApplyWorkingSpace(o, &options, &open, &dataset);
  ApplyMaskOverride(o.mask_override, &dataset);
  // Every output is checked before any work: nothing is written unless all can be.
  {
    std::vector<std::filesystem::path> inputs = core::DatasetFiles(dataset);
    if (options.normals.mode == fit::NormalsOptions::Mode::kFile) inputs.push_back(options.normals.file);
    std::filesystem::path report_path = o.report, html = o.html;
    if (report_path.empty()) report_path = std::filesystem::path(o.output).replace_extension(".report.json");
    if (html.empty()) html = std::filesystem::path(report_path).replace_extension(".html");
    if (o.no_html) html.clear();
    CheckOutputs({{"-o", o.output}, {"--report", report_path}, {"--html", html}}, inputs);
  }
  const double t_open = Since(t);
  const fit::StreamFitOptions stream = StreamOptions(o);
  if (o.tiles > 0) return RunTiledFit(o, options, stream, dataset, t_open, start);
  const fit::StreamDecision decision = fit::DecideStreaming(dataset, options, stream);
  if (decision.stream && options.working_space == fit::FitOptions::WorkingSpace::kDisplay)
    throw core::InputError(
        {"", 0, 0, "--working-space"},
        "'display' on a deeper than 8-bit set is fitted in memory only, and this one would stream (" + decision.reason +
            "); expected more --max-memory, or --stream never");
  if (decision.stream) return RunStreamingFit(o, options, stream, dataset, decision, t_open, start);
  RunInMemoryFit(o, options, open, dataset, decision, t_open, start);
}

}  // namespace

void RegisterFit(CLI::App& app) {
  auto o = std::make_shared<FitCliOptions>();
  CLI::App* sub = app.add_subcommand("fit", "fit a relightable material to a multi-light image set");
  sub->add_option("dataset", o->dataset, "capture set, .lp folder or DiLiGenT folder")->required();
  sub->add_option("--calibration", o->calibration,
                  "capture sets: use this calibration.json (default: the one the set names, else the one beside it)");
  sub->add_option("-o,--output", o->output, "material file (.exr)")->required();
  sub->add_option("--model", o->model,
                  "auto (chosen by cross-validation, docs/model-selection.md) or one of " + core::ModelNameList() +
                      " (phong+srf: the paper)")
      ->capture_default_str();
  sub->add_option("--cv-folds", o->cv_folds,
                  "--model auto: folds over the fitted lights (0 = leave-one-light-out up to 16 lights, else 6)")
      ->capture_default_str()
      ->check(InRange(0, 1000));
  sub->add_option("--cv-pixels", o->cv_pixels, "--model auto: masked pixels used by the cross-validation (at most)")
      ->capture_default_str()
      ->check(InRange(100, 1e9));
  sub->add_option("--select-tolerance", o->select_tolerance,
                  "--model auto: relative tolerance on the CV error (0.01 = 1%)")
      ->capture_default_str()
      ->check(InRange(0, 1));
  sub->add_option("--candidates", o->candidates, "--model auto: comma-separated models to compare (default: all)");
  sub->add_flag("--no-noise-floor", o->no_noise_floor, "--model auto: ignore the noise floor");
  sub->add_option("--select-metric", o->select_metric,
                  "--model auto: error compared, rmse8 (sRGB 8-bit RMSE) or rel-mse")
      ->capture_default_str();
  sub->add_option("--cv-split", o->cv_split, "--model auto: folds as dome regions (direction) or interleaved")
      ->capture_default_str();
  sub->add_option("--select-rule", o->select_rule,
                  "--model auto: tolerance (cheapest within --select-tolerance of the best CV error) or one-se "
                  "(cheapest within one fold-by-fold standard error of the best, at least the tolerance)")
      ->capture_default_str();
  sub->add_option("--cv-aggregate", o->cv_aggregate,
                  "--model auto: a candidate's CV error from its folds' errors: geometric (their geometric mean: "
                  "every fold counts alike) or pooled (over all folds' samples)")
      ->capture_default_str();
  sub->add_option("--cv-correction", o->cv_correction,
                  "--model auto: bias correction of the fold errors for fitting on (k-1)/k of the lights: none or "
                  "burman (each fold's MSE + mse_all(fit on all) - mse_all(fold fit), over every fitted light; "
                  "docs/model-selection.md)")
      ->capture_default_str();
  sub->add_option("--cv-correction-stride", o->cv_correction_stride,
                  "--cv-correction burman: score its all-light terms on every N-th CV pixel")
      ->capture_default_str()
      ->check(InRange(1, 1e6));
  sub->add_option("--cv-reject", o->cv_reject,
                  "--model auto: drop a costly candidate early when this many times the best (0 = never)")
      ->capture_default_str();
  AddDecodeOption(sub, &o->decode,
                  "sRGB; with --model auto on an untagged 8-bit set that is not JPEG, sRGB or linear codes, "
                  "chosen by cross-validation");
  sub->add_option("--working-space", o->working_space,
                  "values the model is fitted to: auto (as read: linear radiance; an 8-bit set's codes with --decode "
                  "linear or where --model auto chooses them), linear, or display (the sRGB encoding of the radiance, "
                  "as relight fits: a display-valued material that web/ptm/rti exports carry without projection; on "
                  "8-bit sets the codes, = --decode linear); docs/formats.md \"Encoding\"")
      ->capture_default_str();
  AddMaskOptions(sub, &o->mask_override);
  sub->add_option("--normals", o->normals, "auto, flat, ps or a normal-map FILE")->capture_default_str();
  sub->add_option("--holdout", o->holdout, "keep lights 0, K, 2K, ... out of the fit and score them apart (0 = none)")
      ->check(InRange(0, 1e6));
  sub->add_flag("--loo", o->loo, "predict each held-out light from a fit on all other lights");
  sub->add_option("--quality", o->quality, "fast, balanced or best (docs/fit.md)")->capture_default_str();
  sub->add_option("--report", o->report, "report JSON (default: beside the material, .report.json)");
  sub->add_option("--html", o->html, "HTML report (default: beside the report, .html)");
  sub->add_flag("--no-html", o->no_html, "do not write the HTML report");
  sub->add_option("--threads", o->threads, "worker threads (0 = all cores)")->check(Threads());
  sub->add_option(
         "--lobe", o->lobe,
         "lobe fit (Blinn-Phong and ward+srf's Ward lobe): paper (image means), pooled (sampled pixels) or auto "
         "(paper on flat normals, pooled on curved)")
      ->capture_default_str();
  sub->add_option("--loss", o->loss, "robust loss of the lobe fit: none, huber, cauchy")->capture_default_str();
  sub->add_flag("--per-channel-n", o->per_channel_n, "one Phong exponent per colour channel");
  sub->add_option("--lambda", o->lambda, "Tikhonov weight of the per-pixel systems (relative, default 1e-3)")
      ->check(InRange(0, 1));
  sub->add_option("--light-stride", o->light_stride, "fit every N-th of the non-held-out lights")
      ->check(InRange(1, 1e6));
  sub->add_option("--sample-pixels", o->sample_pixels, "pixels sampled for the lobe fit (overrides --quality)")
      ->check(InRange(1, 1e8));
  sub->add_flag("-q,--quiet", o->quiet,
                "no progress on stderr (shown by default: a bar on a terminal, lines in a pipe)");
  sub->add_flag("--progress", o->progress, "progress on stderr (the default; kept for scripts)");
  sub->add_option("--stream", o->stream,
                  "streaming fit (two passes over the files, bounded memory): auto (when the in-memory fit would "
                  "exceed --max-memory), always, never")
      ->capture_default_str();
  sub->add_option("--max-memory", o->max_memory_mib, "memory budget of the in-memory fit, MiB (--stream auto)")
      ->capture_default_str()
      ->check(InRange(16, 1e9));
  sub->add_flag("--exact-pass1", o->exact_pass1,
                "streaming: decode JPEGs fully in pass 1 (exact linear image means; default: DCT scaling)");
  sub->add_option("--metric-pixels", o->metric_pixels,
                  "streaming: score each held-out light on at most N masked pixels (default 1048576; 0 = all)")
      ->check(InRange(0, 1e15));
  sub->add_option("--band-rows", o->band_rows, "streaming: image rows decoded and fitted together")
      ->capture_default_str()
      ->check(InRange(1, 4096));
  sub->add_option("--reduce", o->reduce, "streaming: pass-1 reduction 1, 2, 4, 8 (0 = auto)")
      ->capture_default_str()
      ->check(InRange(0, 8));
  sub->add_option("--exr-compression", o->exr_compression,
                  "streaming: material compression auto (zip up to 256 MiB, else none), zip, zips, rle, piz, none")
      ->capture_default_str();
  sub->add_option("--tiles", o->tiles,
                  "tiled fit: split the frame into N tiles of whole bands, fitted as separate tasks with the global "
                  "terms fitted once (docs/fit.md \"Tiled fit\"); the material equals the streaming fit's")
      ->check(InRange(1, 1e6));
  sub->add_option("--tile-stage", o->tile_stage,
                  "tiled fit: run all stages here (all), or one: globals, tile (with --tile I), merge")
      ->capture_default_str();
  sub->add_option("--tile", o->tile, "tiled fit: the tile of --tile-stage tile (0 .. N-1)")->check(InRange(0, 1e6));
  sub->add_option("--tile-dir", o->tile_dir, "tiled fit: folder of the stages' files (default: OUTPUT.tiles)");
  sub->add_flag("--keep-tiles", o->keep_tiles, "tiled fit: keep the tile folder after the merge");
  sub->add_flag("--slurm", o->slurm,
                "tiled fit: submit the stages to Slurm (globals, a job array of tiles, merge; sbatch dependencies)");
  sub->add_option("--partition", o->partition, "--slurm: the partition");
  sub->add_option("--time", o->time, "--slurm: time limit per task (Slurm's forms)");
  sub->add_option("--sbatch-arg", o->sbatch_args, "--slurm: an extra sbatch option (repeatable)");
  sub->add_option("--cpus-per-task", o->cpus_per_task, "--slurm: CPUs of each task")
      ->capture_default_str()
      ->check(InRange(1, 4096));
  sub->add_option("--mem-per-task", o->mem_per_task_mib, "--slurm: MiB per task (default: the streaming estimate)")
      ->check(InRange(64, 1e9));
  sub->callback([o] { RunFit(*o); });
}

}  // namespace photorig::cli
