#include "fit/fit.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/timer.h"
#include "fit/parallel.h"
#include "fit/residual_fit.h"

namespace photorig::fit {
namespace {

using Clock = std::chrono::steady_clock;
using core::Since;  // core/timer.h

// The model selection's options for a fit of `in` (its linear inputs), scored in the fit's
// working space (`display`: FitOptions::WorkingSpace::kDisplay).
SelectOptions SelectionOptions(const core::Dataset& dataset, const FitInputs& in, const FitOptions& options,
                               bool display) {
  SelectOptions sel = SelectOptionsFor(options.select, in, dataset, options.threads);
  // A display-space fit is scored in its display values' 8-bit codes, as an 8-bit set read as
  // linear codes is (SelectOptionsFor).
  if (display) {
    sel.srgb = false;
    if (sel.metric == SelectOptions::Metric::kRmse8) sel.metric = SelectOptions::Metric::kRmseCode;
  }
  // The dark frames' noise is linear: no floor in display values.
  if (const DarkNoise dn = EstimateDarkNoise(dataset, in.mask); dn.found && !display)
    sel.dark_variance = dn.variance, sel.dark_source = dn.source;
  sel.force_blend = !options.auto_model;
  return sel;
}

}  // namespace

bool FitOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  std::string sub;
  if (!normals.IsValid(&sub)) return fail("normals: " + sub);
  if (!lobe.IsValid(&sub)) return fail("lobe: " + sub);
  if (!linear.IsValid(&sub)) return fail("linear: " + sub);
  if (!ward.IsValid(&sub)) return fail("ward: " + sub);
  if (!multi.IsValid(&sub)) return fail("multi: " + sub);
  if (holdout < 0 || holdout == 1) return fail("holdout = " + std::to_string(holdout) + ": expected 0 or >= 2");
  if (loo && holdout < 2) return fail("loo needs holdout >= 2 (the lights to predict)");
  if (fit_metrics_stride < 1) return fail("fit_metrics_stride must be >= 1");
  if (light_stride < 1) return fail("light_stride must be >= 1");
  if (threads < 0) return fail("threads must be >= 0");
  if (!(validity.saturation > validity.black)) return fail("validity: saturation must exceed black");
  return true;
}

bool ApplyQuality(const std::string& preset, FitOptions* o, std::string* why) {
  if (preset == "fast") {
    o->lobe.sample_pixels = 256;
    o->lobe.max_iterations = 20;
    o->lobe.function_tolerance = o->lobe.parameter_tolerance = 1e-6;
    o->linear.band_rows = 32;
    o->fit_metrics_stride = 16;
  } else if (preset == "balanced") {
    o->lobe.sample_pixels = 1024;
    o->lobe.max_iterations = 100;
    o->lobe.function_tolerance = o->lobe.parameter_tolerance = 1e-10;
    o->linear.band_rows = 16;
    o->fit_metrics_stride = 4;
  } else if (preset == "best") {
    o->lobe.sample_pixels = 8192;
    o->lobe.max_iterations = 500;
    o->lobe.function_tolerance = o->lobe.parameter_tolerance = 1e-14;
    o->linear.band_rows = 16;
    o->fit_metrics_stride = 1;
  } else {
    if (why) *why = "--quality '" + preset + "': expected fast, balanced or best";
    return false;
  }
  o->quality = preset;
  return true;
}

namespace {

// A blend: each part fitted on `lights` as a model of its own (the parts with the same lobe fit
// share one lobe fit), then put together (core::MakeBlendMaterial).
ModelFit FitBlend(const FitInputs& inputs, const std::vector<int>& lights, const FitOptions& options) {
  const auto start = Clock::now();
  std::vector<core::BlendPart> parts = options.blend_parts;
  if (parts.empty()) {
    SelectOptions sel = options.select;
    sel.force_blend = true;
    if (sel.threads == 0) sel.threads = options.threads;
    parts = SelectModel(inputs, lights, sel, options.lobe, options.linear).blend_parts;
  }
  ModelFit out;
  std::vector<core::Material> materials;
  std::map<std::string, LobeFitSummary> lobes;  // by lobe fit
  for (const core::BlendPart& part : parts) {
    FitOptions po = options;
    po.model = part.model;
    po.blend_parts.clear();
    if (part.lobe_fit == "paper") po.lobe.mode = LobeFitOptions::Mode::kPaper;
    if (part.lobe_fit == "pooled") po.lobe.mode = LobeFitOptions::Mode::kPooled;
    const auto cached = lobes.find(part.lobe_fit);
    if (UsesLobe(part.model) && cached != lobes.end()) po.given_lobe = &cached->second;
    ModelFit mf = FitModel(inputs, lights, po);
    if (UsesLobe(part.model) && cached == lobes.end()) lobes.emplace(part.lobe_fit, mf.lobe);
    if (!out.lobe.run && mf.lobe.run) out.lobe = mf.lobe;
    if (!out.linear.run && mf.linear.run) out.linear = mf.linear;
    if (!out.extended.run && mf.extended.run) out.extended = mf.extended;
    materials.push_back(std::move(mf.material));
  }
  out.material = core::MakeBlendMaterial(materials, parts);
  out.seconds = Since(start);
  return out;
}

}  // namespace

ModelFit FitModel(const FitInputs& inputs, const std::vector<int>& lights, const FitOptions& options) {
  if (core::IsBlend(options.model)) return FitBlend(inputs, lights, options);
  const auto start = Clock::now();
  ModelFit out;
  out.material = NewMaterial(options.model, inputs);
  if (UsesLobe(options.model)) {
    LobeFitOptions lobe = options.lobe;
    // The lobe fit's grid and Ceres' evaluation of its (batched) residual blocks use the fit's threads.
    lobe.threads = std::max(lobe.threads, ResolveThreads(options.threads));
    out.lobe = options.given_lobe ? *options.given_lobe : FitLobe(inputs, lights, lobe);
    out.material.params.update(out.lobe.params.ToJson());
  }
  if (IsExtendedModel(options.model)) {
    ExtendedFitOptions eo;
    eo.lobe = options.lobe, eo.linear = options.linear, eo.ward = options.ward, eo.multi = options.multi;
    eo.threads = options.threads;
    out.extended = FitExtendedModel(inputs, lights, eo, &out.material);
    out.linear = out.extended.residual;
  } else if (IsResidualModel(options.model)) {
    LinearFitOptions lin = options.linear;
    if (lin.threads == 0) lin.threads = options.threads;
    out.linear = FitResidual(inputs, lights, &out.lobe.params, lin, &out.material);
  } else if (LinearTerms(options.model) > 0) {
    LinearFitOptions lin = options.linear;
    if (lin.threads == 0) lin.threads = options.threads;
    out.linear = FitLinear(inputs, lights, &out.lobe.params, lin, &out.material);
  }
  const core::Basis basis = core::ModelInfo(options.model).basis;
  if (basis == core::Basis::kPtm) out.material.params["basis"] = "ptm6";
  if (basis == core::Basis::kHsh2 || basis == core::Basis::kHsh3) {
    out.material.params["basis"] = "hsh";
    out.material.params["order"] = basis == core::Basis::kHsh2 ? 2 : 3;
  }
  out.seconds = Since(start);
  return out;
}

FitResult FitLoaded(const core::Dataset& dataset, const core::ImageStack& stack, const std::vector<uint8_t>& mask,
                    const FitOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "fit options"}, why);
  const auto start = Clock::now();
  FitResult result;
  FitSummary& summary = result.summary;
  summary.dataset = {dataset.root.filename().string(),
                     core::ToString(dataset.format),
                     core::ToString(dataset.info.transfer),
                     dataset.size(),
                     stack.width(),
                     stack.height()};
  summary.model = ModelName(options.model);
  summary.quality = options.quality;

  PrepareInputsOptions prep;
  prep.validity = options.validity;
  auto t = Clock::now();
  result.inputs = PrepareInputs(dataset, stack, mask, prep);
  FitInputs& in = result.inputs;
  summary.timings_s["prepare"] = Since(t);
  summary.geometry = {core::ToString(in.light_model), in.light_model_note, in.per_pixel_view, in.mask_pixels};

  std::vector<int> held;
  std::vector<int>& fit = result.fit_lights;
  ChooseLights(dataset.size(), options.holdout, options.light_stride, &fit, &held);
  result.held_out_lights = held;
  summary.lights = {fit, held, options.holdout, options.light_stride};
  summary.warnings = CheckFittable(in, fit);

  // Normals.
  t = Clock::now();
  NormalsOptions nopt = options.normals;
  if (nopt.threads == 0) nopt.threads = options.threads;
  const bool needs_normals = UsesNormals(options.model) || options.auto_model;
  NormalsSummary ns;
  if (needs_normals || nopt.mode == NormalsOptions::Mode::kFile) {
    ns = EstimateNormals(nopt, fit, &in);
  } else {
    ns.run = true;
    ns.mode = "flat";
    ns.reason = std::string("model ") + ModelName(options.model) + " does not use normals";
  }
  summary.timings_s["normals"] = Since(t);
  summary.normals = FitSummary::Normals{NormalsModeName(options.normals.mode), ns};

  // --working-space display: the model is fitted to the sRGB encoding of the radiance (the
  // normals above, and the metrics below, on the linear samples).
  core::ImageStack display_stack;
  std::optional<FitInputs> display_in;
  if (options.working_space == FitOptions::WorkingSpace::kDisplay && DisplayNeedsEncoding(dataset)) {
    t = Clock::now();
    display_in = DisplayInputs(in, &display_stack, options.threads);
    summary.timings_s["display_encode"] = Since(t);
    summary.working_space = "display";
  }
  const FitInputs& fit_in = display_in ? *display_in : in;

  // Model selection (--model auto, and --model blend's choice of parts): on the fitted lights only.
  FitOptions chosen = options;
  if (options.auto_model || core::IsBlend(options.model)) {
    t = Clock::now();
    const SelectOptions sel = SelectionOptions(dataset, in, options, display_in.has_value());
    chosen.select = sel;
    const SelectSummary ss = SelectModel(fit_in, fit, sel, options.lobe, options.linear);
    chosen.model = ss.chosen;
    chosen.blend_parts = ss.chosen == ModelKind::kBlend ? ss.blend_parts : std::vector<core::BlendPart>();
    // The selection may choose the lobe fit too (SelectOptions::try_both_lobe_fits).
    if (ss.chosen_lobe_fit == "paper") chosen.lobe.mode = LobeFitOptions::Mode::kPaper;
    if (ss.chosen_lobe_fit == "pooled") chosen.lobe.mode = LobeFitOptions::Mode::kPooled;
    summary.selection = FitSummary::Selection{ss.ToJson(), ss.BriefReport(), ""};
    summary.timings_s["selection"] = Since(t);
  }
  summary.model = ModelName(chosen.model);

  // Model.
  t = Clock::now();
  ModelFit mf = FitModel(fit_in, fit, chosen);
  summary.timings_s["lobe"] = mf.lobe.seconds;
  summary.timings_s["linear"] = mf.linear.seconds;
  summary.timings_s["model"] = Since(t);
  if (mf.lobe.run) summary.lobe = mf.lobe;
  if (mf.linear.run) summary.linear = FitSummary::Linear{mf.linear, options.linear.lambda};
  if (mf.extended.run) summary.extended = mf.extended;
  summary.bytes_per_pixel = BytesPerPixel(chosen.model);
  if (core::IsBlend(chosen.model)) {
    summary.bytes_per_pixel = core::BlendBytesPerPixel(chosen.blend_parts);
    summary.blend_parts = chosen.blend_parts;
  }
  result.material = std::move(mf.material);
  result.material.provenance = {{"tool", "photorig fit"},
                                {"dataset", dataset.root.filename().string()},
                                {"quality", options.quality},
                                {"normals", ns.mode},
                                {"holdout", options.holdout}};
  {  // The data set's lights (fit/export/ judges an export over them).
    nlohmann::json lights = nlohmann::json::array();
    for (int k = 0; k < dataset.size(); ++k) {
      const Eigen::Vector3d d = dataset.lights.lights[k].direction_in_sample;
      lights.push_back({std::round(d.x() * 1e4) / 1e4, std::round(d.y() * 1e4) / 1e4, std::round(d.z() * 1e4) / 1e4});
    }
    result.material.provenance["lights"] = lights;
  }
  if (display_in) {  // display values, tagged as a fit of 8-bit codes is (RecordEncoding)
    result.material.params["encoding"] = "srgb";
    result.material.provenance["working_space"] = "display";
    summary.material_encoding = "srgb";
  }

  // Metrics.
  t = Clock::now();
  const Reconstructor recon(result.material);
  FitSummary::Metrics& metrics = summary.metrics.emplace();
  metrics.fit = ScoreLights(recon, in, fit, options.threads, options.fit_metrics_stride);
  metrics.held_out = ScoreLights(recon, in, held, options.threads, 1);
  metrics.fit_pixel_stride = options.fit_metrics_stride;
  metrics.file_codes = ScoresInFileCodes(in, dataset.info.bits_per_sample);
  summary.fit = Combine(metrics.fit);
  summary.held_out = Combine(metrics.held_out);
  summary.timings_s["metrics"] = Since(t);

  if (options.loo) {
    t = Clock::now();
    std::vector<ErrorStats>& loo_stats = metrics.loo.emplace();
    for (int k : held) {
      std::vector<int> others;
      for (int j = 0; j < dataset.size(); ++j)
        if (j != k) others.push_back(j);
      ModelFit one = FitModel(fit_in, others, chosen);
      if (display_in) one.material.params["encoding"] = "srgb";  // scored decoded, as the fit is
      const Reconstructor r(one.material);
      loo_stats.push_back(ScoreLights(r, in, {k}, options.threads, 1)[0]);
    }
    summary.loo = Combine(loo_stats);
    summary.timings_s["loo"] = Since(t);
  }
  summary.run = true;
  summary.seconds = Since(start);
  summary.timings_s["fit_total"] = summary.seconds;
  return result;
}

bool DecodeIsAChoice(const core::Dataset& dataset, const FitOptions& options) {
  const std::string& f = dataset.info.format;
  return options.auto_model && dataset.info.bits_per_sample == 8 && !dataset.info.is_float && f != "jpeg" &&
         f != "jpg" && dataset.read.decode == core::ReadOptions::Decode::kAuto;
}

bool RecordEncoding(const core::Dataset& dataset, nlohmann::json* params, nlohmann::json* provenance) {
  if (dataset.info.bits_per_sample != 8 || dataset.info.is_float || dataset.info.transfer != core::Transfer::kLinear)
    return false;
  (*params)["encoding"] = "srgb";
  (*provenance)["decode"] = "linear";
  return true;
}

bool DisplayNeedsEncoding(const core::Dataset& dataset) {
  return dataset.info.bits_per_sample != 8 || dataset.info.is_float || dataset.info.transfer != core::Transfer::kLinear;
}

FitInputs DisplayInputs(const FitInputs& in, core::ImageStack* display, int threads) {
  const core::ImageStack& src = *in.stack;
  PHOTORIG_CHECK_EQ(src.channels(), 3);
  *display = core::ImageStack(src.count(), src.width(), src.height(), 3, core::StackStorage::kFloat);
  float gain_max = 0;
  for (const auto& g : in.gain) gain_max = std::max({gain_max, g[0], g[1], g[2]});
  // Above every valid sample's display value (its channels are below the saturation).
  const float saturated = 2.0f * core::LinearToSrgb(in.validity.saturation * gain_max) + 1.0f;
  const bool u16 = src.storage() == core::StackStorage::kUInt16;
  const int rows0 = std::max(0, in.row_begin - in.stack_row0);
  const int rows1 = std::min(src.height(), in.row_end - in.stack_row0);
  ParallelFor(src.count(), threads, [&](int k, int) {
    float* out = display->F32(k).data();
    const uint16_t* s16 = u16 ? src.U16(k).data() : nullptr;
    const float* s32 = u16 ? nullptr : src.F32(k).data();
    const std::array<float, 3>& g = in.gain[k];
    for (std::size_t i = std::size_t(rows0) * src.width(); i < std::size_t(std::max(rows0, rows1)) * src.width(); ++i) {
      float v[3], mx = -std::numeric_limits<float>::infinity();
      for (int c = 0; c < 3; ++c) mx = std::max(mx, v[c] = u16 ? s16[3 * i + c] * (1.0f / 65535.0f) : s32[3 * i + c]);
      for (int c = 0; c < 3; ++c)
        out[3 * i + c] = mx >= in.validity.saturation ? saturated
                         : mx <= in.validity.black    ? 0.0f
                                                      : core::LinearToSrgb(v[c] * g[c]);
    }
  });
  FitInputs d = in;
  d.stack = display;
  for (auto& g : d.gain) g = {1.0f, 1.0f, 1.0f};
  d.validity.saturation = saturated;
  d.validity.black = 0.0f;
  d.stored_srgb = false;  // the stored values are the display values: their codes are Code8(stored)
  return d;
}

DecodeComparison CompareSelections(const nlohmann::json& srgb, const nlohmann::json& linear, double tolerance) {
  auto chosen_cv = [](const nlohmann::json& sel, double* se, std::string* name) {
    // The chosen candidate's pooled CV error in file codes and the SE over folds of its
    // selection-metric error, rescaled to file codes. Where a blend was chosen, the best single
    // model's: the working space is judged by the models, the blend refines within it (on uw cat
    // the sRGB decoding's blend scored below the linear decoding's best model in CV and was 16 %
    // worse on the held-out lights; docs/model-selection.md, "The blend").
    const bool blend = sel.at("chosen") == "blend";
    const nlohmann::json* best = nullptr;
    for (const auto& c : sel.at("candidates"))
      if (blend && c.at("model") != "blend" && c.value("eligible", false) && !c.value("rejected", false) &&
          (!best || c.at("cv_error").get<double>() < best->at("cv_error").get<double>()))
        best = &c;
    for (const auto& c : sel.at("candidates"))
      if (blend ? &c == best : c.value("chosen", false)) {
        *name = c.value("name", c.value("model", std::string("?"))) +
                (blend ? " (the best single model; a blend was chosen)" : "");
        const double code = c.at("cv").at("rmse_code8").get<double>();
        const double err = c.at("cv_error").get<double>();
        *se = err > 0 ? c.at("cv_se").get<double>() * code / err : 0.0;
        return code;
      }
    *se = 0;
    return std::numeric_limits<double>::infinity();
  };
  DecodeComparison d;
  d.cv[0] = chosen_cv(srgb, &d.se[0], &d.name[0]);
  d.cv[1] = chosen_cv(linear, &d.se[1], &d.name[1]);
  d.linear = d.cv[1] < d.cv[0] * (1.0 - tolerance);
  std::ostringstream why;
  why << std::setprecision(4) << "--decode auto on an 8-bit set without a colour profile: both decodings were "
      << "cross-validated; " << (d.linear ? "linear" : "sRGB") << " codes won (CV RMSE in file codes: sRGB "
      << d.name[0] << " " << d.cv[0] << " ± " << d.se[0] << ", linear " << d.name[1] << " " << d.cv[1] << " ± "
      << d.se[1] << "; linear must be lower by more than " << 100.0 * tolerance << "%)";
  d.why = why.str();
  return d;
}

DecodeChoice CompareDecodes(const FitResult& srgb, const FitResult& linear, double tolerance) {
  PHOTORIG_CHECK(srgb.summary.selection.has_value() && linear.summary.selection.has_value());  // both ran
  const DecodeComparison d =
      CompareSelections(srgb.summary.selection->table, linear.summary.selection->table, tolerance);
  DecodeChoice choice;
  choice.linear = d.linear;
  choice.why = d.why;
  // The losing decoding's whole selection, so that a reader sees both tables.
  choice.other_selection = (choice.linear ? srgb : linear).summary.selection->ToJson();
  choice.candidates = {{{"srgb", srgb.summary.selection->table.at("chosen").get<std::string>(), d.cv[0], d.se[0],
                         srgb.summary.held_out.RmseCode()},
                        {"linear", linear.summary.selection->table.at("chosen").get<std::string>(), d.cv[1], d.se[1],
                         linear.summary.held_out.RmseCode()}}};
  return choice;
}

nlohmann::json EvaluateMaterial(const core::Material& material, const std::filesystem::path& dataset_path,
                                const EvalOptions& options) {
  const auto start = Clock::now();
  const Reconstructor recon(material);
  core::OpenDatasetOptions open;
  open.decode = options.decode;
  const core::Dataset dataset = core::OpenDataset(dataset_path, open);
  if (dataset.info.width != material.width() || dataset.info.height != material.height())
    core::ThrowInput(dataset_path, 0,
                     "images are " + std::to_string(dataset.info.width) + "x" + std::to_string(dataset.info.height) +
                         ", the material is " + std::to_string(material.width()) + "x" +
                         std::to_string(material.height()) + ": eval needs the same geometry");
  core::LoadStackOptions lso;
  lso.threads = options.threads;
  lso.progress = options.progress;
  const core::ImageStack stack = core::LoadStack(dataset, lso);
  // Score on the material's own mask (what it was fitted on).
  std::vector<uint8_t> mask(std::size_t(material.width()) * material.height());
  for (int y = 0; y < material.height(); ++y)
    for (int x = 0; x < material.width(); ++x) mask[std::size_t(y) * material.width() + x] = recon.Masked(x, y);
  if (options.mask || options.roi) {
    core::Dataset limited = dataset;
    limited.mask = options.mask;
    limited.roi = options.roi;
    const std::vector<uint8_t> extra = core::LoadMask(limited);
    for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = mask[i] && extra[i];
  }
  PrepareInputsOptions prep;
  prep.validity = options.validity;
  FitInputs in = PrepareInputs(dataset, stack, mask, prep);
  std::vector<int> all(dataset.size());
  for (int k = 0; k < dataset.size(); ++k) all[k] = k;
  // A display-valued material (params "encoding": "srgb") is decoded to linear radiance, as
  // the images are; with 8-bit images read as linear codes (--decode linear) its sum is compared
  // with the codes as stored — the working space of a fit of file codes, its report's figures.
  const bool codes = recon.display_encoded() && dataset.info.bits_per_sample == 8 && !dataset.info.is_float &&
                     dataset.info.transfer == core::Transfer::kLinear;
  const Reconstructor scorer(material, codes ? Reconstructor::Output::kStored : Reconstructor::Output::kLinear);
  const auto stats = ScoreLights(scorer, in, all, options.threads, 1);
  nlohmann::json j;
  j["format"] = "photorig.eval-report/1";
  j["model"] = material.model;
  j["dataset"] = dataset.root.filename().string();
  if (recon.display_encoded())
    j["compared_as"] = codes ? "file codes (a display-valued material against 8-bit images read as linear codes)"
                             : "linear radiance (the display-valued material decoded with the sRGB transfer)";
  j["overall"] = Combine(stats).ToJson();
  nlohmann::json per = nlohmann::json::array();
  for (const auto& s : stats) per.push_back(s.ToJson());
  j["per_light"] = per;
  j["geometry"] = {{"light_model", core::ToString(in.light_model)}, {"light_model_note", in.light_model_note}};
  j["seconds"] = Since(start);
  return j;
}

}  // namespace photorig::fit
