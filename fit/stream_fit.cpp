#include "fit/stream_fit.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <future>
#include <sstream>

#include "core/error.h"
#include "core/image_io.h"
#include "core/image_stream.h"
#include "core/log.h"
#include "core/material_writer.h"
#include "core/progress.h"
#include "core/timer.h"
#include "fit/export/export.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

using Clock = std::chrono::steady_clock;
using core::Since;  // core/timer.h

constexpr int64_t kMiB = int64_t(1) << 20;

// Models whose global terms are the Blinn-Phong lobe (or none): the lobe comes from pass 1,
// everything else is per pixel (core::Streamable, the catalogue's `streamable`). ward+srf and
// multi-phong+srf fit their own global terms and are not streamed.
std::vector<ModelKind> StreamableModels() {
  std::vector<ModelKind> out;
  for (ModelKind k : AllModels())
    if (Streamable(k)) out.push_back(k);
  return out;
}

// The storage LoadStack would choose (16-bit unless float files, differing exposures or a
// flat field).
core::StackStorage StorageOf(const core::Dataset& d) {
  const bool scaled = std::any_of(d.exposure_scale.begin(), d.exposure_scale.end(), [](double s) { return s != 1.0; });
  return d.info.is_float || scaled || d.flat_field ? core::StackStorage::kFloat : core::StackStorage::kUInt16;
}
int64_t SampleBytes(core::StackStorage s) { return s == core::StackStorage::kUInt16 ? 2 : 4; }

int ChooseReduce(int requested, int width, int height) {
  if (requested > 0) return requested;
  for (int r : {8, 4, 2})
    if (std::min((width + r - 1) / r, (height + r - 1) / r) >= 256) return r;
  return 1;
}

// A copy of the dataset for a resampled pixel grid: new pixel i sits on full-resolution pixel
// position scale·i + offset (x and y), so the camera (when calibrated) sees through the same
// points: fx' = fx/scale, cx' = 0.5 − (offset + 0.5 − cx)/scale (Unproject is affine in u, v
// before distortion).
core::Dataset Resampled(const core::Dataset& d, double scale, double offset_x, double offset_y, int width, int height) {
  core::Dataset out = d;
  out.info.width = width;
  out.info.height = height;
  if (out.camera) {
    auto& in = out.camera->intrinsics;
    in.fx /= scale, in.fy /= scale;
    in.cx = 0.5 - (offset_x + 0.5 - in.cx) / scale;
    in.cy = 0.5 - (offset_y + 0.5 - in.cy) / scale;
    in.width = width, in.height = height;
  }
  return out;
}

int ModelChannels(const FitOptions& o) {
  std::size_t n = 0;
  if (o.auto_model) {
    for (ModelKind k : StreamableModels()) n = std::max(n, MaterialChannels(k).size());
  } else {
    n = MaterialChannels(o.model).size();
  }
  return static_cast<int>(n);
}

std::string Mib(int64_t bytes) {
  std::ostringstream s;
  s.precision(bytes >= 100 * kMiB ? 0 : 1);
  s << std::fixed << double(bytes) / double(kMiB) << " MiB";
  return s.str();
}

// Mean radiance of each light over the mask of `in` (the paper lobe's observations on a
// uniform set), per channel.
std::vector<std::array<double, 4>> MaskSums(const FitInputs& in, const std::vector<int>& lights, int threads) {
  std::vector<std::array<double, 4>> out(lights.size(), {0, 0, 0, 0});
  const bool u16 = in.stack->storage() == core::StackStorage::kUInt16;
  const std::size_t ppi = in.stack->pixels_per_image();
  const uint16_t* base16 = u16 ? in.stack->U16(0).data() : nullptr;
  const float* base32 = u16 ? nullptr : in.stack->F32(0).data();
  const int64_t p0 = int64_t(in.row_begin) * in.width, p1 = int64_t(in.row_end) * in.width;
  ParallelFor(static_cast<int>(lights.size()), threads, [&](int i, int) {
    const int k = lights[i];
    double s[3] = {0, 0, 0};
    int64_t n = 0;
    if (u16) {
      // Integer sums: exact, and several times faster than the generic accessor.
      uint64_t si[3] = {0, 0, 0};
      const uint16_t* img = base16 + std::size_t(k) * ppi * 3;
      for (int64_t p = p0; p < p1; ++p) {
        const uint64_t m = in.mask[p];
        si[0] += m * img[3 * p], si[1] += m * img[3 * p + 1], si[2] += m * img[3 * p + 2];
        n += int64_t(m);
      }
      for (int c = 0; c < 3; ++c) s[c] = double(si[c]) / 65535.0;
    } else {
      const float* img = base32 + std::size_t(k) * ppi * 3;
      for (int64_t p = p0; p < p1; ++p) {
        if (!in.mask[p]) continue;
        for (int c = 0; c < 3; ++c) s[c] += img[3 * p + c];
        ++n;
      }
    }
    for (int c = 0; c < 3; ++c) out[i][c] = s[c] * in.gain[k][c];
    out[i][3] = double(n);
  });
  return out;
}

}  // namespace

bool StreamFitOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (max_memory_mib < 16) return fail("max_memory_mib = " + std::to_string(max_memory_mib) + ": expected >= 16");
  if (band_rows < 1 || band_rows > 4096)
    return fail("band_rows = " + std::to_string(band_rows) + ": expected in [1, 4096]");
  if (reduce != 0 && reduce != 1 && reduce != 2 && reduce != 4 && reduce != 8)
    return fail("reduce = " + std::to_string(reduce) + ": expected 0 (auto), 1, 2, 4 or 8");
  if (compression != "auto") {
    core::MaterialWriterOptions w;
    w.compression = compression;
    std::string sub;
    if (!w.IsValid(&sub)) return fail(sub + " or auto");
  }
  if (zip_max_mib < 0) return fail("zip_max_mib must be >= 0");
  if (preview_width < 16) return fail("preview_width = " + std::to_string(preview_width) + ": expected >= 16");
  if (fit_metric_pixels < 0 || held_out_metric_pixels < 0) return fail("metric pixel limits must be >= 0 (0 = all)");
  if (tile_pixels < 1) return fail("tile_pixels must be >= 1");
  return true;
}

StreamDecision DecideStreaming(const core::Dataset& d, const FitOptions& o, const StreamFitOptions& s) {
  StreamDecision out;
  const int64_t w = d.info.width, h = d.info.height, pixels = w * h, k = d.size();
  const core::StackStorage storage = StorageOf(d);
  const int64_t sb = SampleBytes(storage);
  const int nch = ModelChannels(o);
  const bool normals = (UsesNormals(o.model) || o.auto_model) && o.normals.mode != NormalsOptions::Mode::kFlat;
  const bool camera = d.camera.has_value();
  const bool point = camera && d.lights.model == core::LightModel::kPoint;
  // In memory: the stack, the mask (and LoadMask's float image), normals (+ PS scratch),
  // views and points (calibrated camera), the material (twice with --loo).
  const int64_t stack = k * pixels * 3 * sb;
  const int64_t per_pixel = 1 + (d.mask ? 4 : 0) + 12 + (normals ? 12 : 0) + (camera ? 12 : 0) + (point ? 12 : 0) +
                            int64_t(4) * nch * (o.loo ? 2 : 1);
  out.in_memory_bytes = stack + pixels * per_pixel;
  // Streaming: reduced stack, band stack, band material and maps, full mask, preview, decoders.
  const int r = ChooseReduce(s.reduce, int(w), int(h));
  const int64_t rw = (w + r - 1) / r, rh = (h + r - 1) / r;
  const int64_t band = std::min<int64_t>(s.band_rows, h);
  const int64_t step = std::max<int64_t>(1, (w + s.preview_width - 1) / s.preview_width);
  const int64_t preview = ((w + step - 1) / step) * ((h + step - 1) / step) * (k * 3 * sb + 4 * nch + 1);
  out.streaming_bytes = k * rw * rh * 3 * sb + k * band * w * 3 * sb + band * w * (int64_t(4) * nch + 48) +
                        pixels * (1 + (d.mask ? 4 : 0)) + preview + k * w * 3 * 32 +
                        (o.normals.mode == NormalsOptions::Mode::kFile ? pixels * 24 : 0);
  std::ostringstream why;
  why << "in-memory fit needs about " << Mib(out.in_memory_bytes) << " (decoded stack " << Mib(stack)
      << " + per-pixel maps " << Mib(pixels * per_pixel) << "), streaming about " << Mib(out.streaming_bytes);
  switch (s.mode) {
    case StreamFitOptions::Mode::kAlways:
      out.stream = true;
      why << ": streaming (forced)";
      break;
    case StreamFitOptions::Mode::kNever:
      out.stream = false;
      why << ": in memory (forced)";
      break;
    case StreamFitOptions::Mode::kAuto:
      out.stream = out.in_memory_bytes > s.max_memory_mib * kMiB;
      why << (out.stream ? " > " : " <= ") << "budget " << s.max_memory_mib
          << " MiB: " << (out.stream ? "streaming" : "in memory");
      break;
  }
  out.reason = why.str();
  return out;
}

std::string StreamFitSummary::BriefReport() const {
  if (!run) return "streaming fit: not run";
  std::ostringstream s;
  s << fit.BriefReport() << " [streamed: " << bands << " bands, pass 1 at 1/" << reduce;
  if (lobe_mean_max_rel_diff >= 0) s << ", image means within " << 100.0 * lobe_mean_max_rel_diff << "% of exact";
  s << ", EXR " << compression << "]";
  return s.str();
}

namespace {

const char* LobeModeName(LobeFitOptions::Mode m) {
  switch (m) {
    case LobeFitOptions::Mode::kPaper:
      return "paper";
    case LobeFitOptions::Mode::kPooled:
      return "pooled";
    case LobeFitOptions::Mode::kAuto:
      break;
  }
  return "auto";
}

void CheckStreamable(const FitOptions& options, const StreamFitOptions& stream) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "fit options"}, why);
  if (!stream.IsValid(&why)) throw core::InputError({"", 0, 0, "streaming options"}, why);
  if (options.loo)
    throw core::InputError({"", 0, 0, "--loo"},
                           "leave-one-out is not supported by the streaming fit; drop --loo, or raise --max-memory so "
                           "that the set is fitted in memory");
  if (!options.auto_model && !Streamable(options.model))
    throw core::InputError({"", 0, 0, "--model"},
                           std::string("model ") + ModelName(options.model) +
                               (core::IsBlend(options.model) ? " needs every part's out-of-fold predictions"
                                                             : " fits global terms of its own") +
                               " and is not supported by the streaming fit; raise --max-memory to fit it in memory");
  for (ModelKind k : options.select.candidates)
    if (!Streamable(k))
      throw core::InputError({"", 0, 0, "--candidates"},
                             std::string("model ") + ModelName(k) + " is not supported by the streaming fit");
}

nlohmann::json StatsToJson(const std::vector<ErrorStats>& stats) {
  nlohmann::json a = nlohmann::json::array();
  for (const ErrorStats& e : stats)
    a.push_back({e.light, e.samples, e.sse, e.ssr, e.sse8, e.sse_code});  // raw sums: exact round trip
  return a;
}

std::vector<ErrorStats> StatsFromJson(const nlohmann::json& a) {
  std::vector<ErrorStats> out;
  for (const auto& e : a) {
    ErrorStats s;
    s.light = e.at(0).get<int>(), s.samples = e.at(1).get<int64_t>();
    s.sse = e.at(2).get<double>(), s.ssr = e.at(3).get<double>();
    s.sse8 = e.at(4).get<double>(), s.sse_code = e.at(5).get<double>();
    out.push_back(s);
  }
  return out;
}

// A reduced pixel is in the mask when its whole block is (block means mix nothing from
// outside), or, if no block is whole, when any of it is.
std::vector<uint8_t> ReducedMask(const std::vector<uint8_t>& mask, int width, int height, int reduce) {
  const int rw = (width + reduce - 1) / reduce, rh = (height + reduce - 1) / reduce;
  std::vector<uint8_t> reduced(std::size_t(rw) * rh, 0);
  for (int pass = 0; pass < 2; ++pass) {
    bool any = false;
    for (int ry = 0; ry < rh; ++ry)
      for (int rx = 0; rx < rw; ++rx) {
        int in = 0, all = 0;
        for (int y = ry * reduce; y < std::min(height, (ry + 1) * reduce); ++y)
          for (int x = rx * reduce; x < std::min(width, (rx + 1) * reduce); ++x, ++all)
            in += mask[std::size_t(y) * width + x];
        const bool m = pass == 0 ? in == all : in > 0;
        reduced[std::size_t(ry) * rw + rx] = m;
        any |= m;
      }
    if (any) break;
  }
  return reduced;
}

// The normals verdict on the reduced images (and the normals the lobe sees there): from the
// file (its centre samples), estimated (auto, ps), or flat for models without normals.
NormalsSummary ReducedNormals(const FitOptions& options, int width, int height, int reduce, const std::vector<int>& fit,
                              FitInputs* reduced_in) {
  const int rw = reduced_in->width, rh = reduced_in->height;
  NormalsOptions nopt = options.normals;
  if (nopt.threads == 0) nopt.threads = options.threads;
  const bool needs_normals = UsesNormals(options.model) || options.auto_model;
  NormalsSummary ns;
  if (nopt.mode == NormalsOptions::Mode::kFile) {
    const std::vector<float> file_normals = ReadNormalMap(nopt.file, width, height);
    for (int ry = 0; ry < rh; ++ry)
      for (int rx = 0; rx < rw; ++rx) {
        const int x = std::min(width - 1, rx * reduce + reduce / 2), y = std::min(height - 1, ry * reduce + reduce / 2);
        std::copy_n(&file_normals[3 * (std::size_t(y) * width + x)], 3,
                    &reduced_in->normals[3 * (std::size_t(ry) * rw + rx)]);
      }
    reduced_in->flat_normals = false;
    ns.run = true;
    ns.mode = "file";
    ns.reason = "given: " + nopt.file.filename().string();
  } else if (needs_normals) {
    ns = EstimateNormals(nopt, fit, reduced_in);
    if (nopt.mode == NormalsOptions::Mode::kAuto)
      ns.reason += " (judged on the pass-1 images reduced " + std::to_string(reduce) + "x)";
  } else {
    ns.run = true;
    ns.mode = "flat";
    ns.reason = std::string("model ") + ModelName(options.model) + " does not use normals";
  }
  return ns;
}

}  // namespace

// --- pass 1 --------------------------------------------------------------------------------------

nlohmann::json StreamGlobals::ToJson() const {
  nlohmann::json j;
  j["fit_lights"] = fit_lights;
  j["held_out_lights"] = held_out_lights;
  j["reduce"] = reduce;
  j["dct_images"] = dct_images;
  j["model"] = ModelName(model);
  j["lobe_mode"] = LobeModeName(lobe_mode);
  j["lobe"] = lobe.ToJson();
  j["lobe"]["run"] = lobe.run;
  j["lobe"]["seconds"] = lobe.seconds;
  j["normals"] = {{"run", normals.run},
                  {"mode", normals.mode},
                  {"reason", normals.reason},
                  {"mean_spread_deg", normals.mean_spread_deg},
                  {"flat_residual", normals.flat_residual},
                  {"ps_residual", normals.ps_residual},
                  {"failed_pixels", normals.failed_pixels}};
  j["uniform_paper"] = uniform_paper;
  j["reduced_sums"] = reduced_sums;
  j["report"] = report.ToJson();
  return j;
}

StreamGlobals StreamGlobals::FromJson(const nlohmann::json& j, const std::filesystem::path& source) {
  StreamGlobals g;
  try {
    g.fit_lights = j.at("fit_lights").get<std::vector<int>>();
    g.held_out_lights = j.at("held_out_lights").get<std::vector<int>>();
    g.reduce = j.at("reduce").get<int>();
    g.dct_images = j.at("dct_images").get<int>();
    const auto model = ParseModelName(j.at("model").get<std::string>());
    if (!model) core::ThrowInput(source, 0, "global terms: unknown model '" + j.at("model").get<std::string>() + "'");
    g.model = *model;
    const std::string lm = j.at("lobe_mode").get<std::string>();
    g.lobe_mode = lm == "paper"    ? LobeFitOptions::Mode::kPaper
                  : lm == "pooled" ? LobeFitOptions::Mode::kPooled
                                   : LobeFitOptions::Mode::kAuto;
    const nlohmann::json& l = j.at("lobe");
    g.lobe = LobeFitSummary::FromJson(l, source.string());
    g.lobe.run = l.at("run").get<bool>();
    g.lobe.seconds = l.at("seconds").get<double>();
    const nlohmann::json& n = j.at("normals");
    g.normals.run = n.at("run").get<bool>();
    g.normals.mode = n.at("mode").get<std::string>();
    g.normals.reason = n.at("reason").get<std::string>();
    g.normals.mean_spread_deg = n.at("mean_spread_deg").get<double>();
    g.normals.flat_residual = n.at("flat_residual").get<double>();
    g.normals.ps_residual = n.at("ps_residual").get<double>();
    g.normals.failed_pixels = n.at("failed_pixels").get<int64_t>();
    g.uniform_paper = j.at("uniform_paper").get<bool>();
    g.reduced_sums = j.at("reduced_sums").get<std::vector<std::array<double, 4>>>();
    g.report = FitSummary::FromJson(j.at("report"), source);
  } catch (const nlohmann::json::exception& e) {
    core::ThrowInput(source, 0, std::string("global terms: ") + e.what());
  }
  return g;
}

StreamGlobals FitStreamGlobals(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                               const std::vector<uint8_t>& mask) {
  CheckStreamable(options, stream);
  StreamGlobals g;
  FitSummary& report = g.report;
  const int width = dataset.info.width, height = dataset.info.height, k_count = dataset.size();
  const int threads = options.threads;
  report.dataset = {dataset.root.filename().string(),
                    core::ToString(dataset.format),
                    core::ToString(dataset.info.transfer),
                    k_count,
                    width,
                    height};
  report.model = ModelName(options.model);
  report.quality = options.quality;

  // Lights, as FitLoaded chooses them.
  std::vector<int>& fit = g.fit_lights;
  ChooseLights(k_count, options.holdout, options.light_stride, &fit, &g.held_out_lights);
  report.lights = {fit, g.held_out_lights, options.holdout, options.light_stride};
  if (fit.size() < 3) {
    PHOTORIG_LOG(kWarning) << "fit: only " << fit.size() << " lights to fit";
  }

  const core::StackStorage storage = StorageOf(dataset);
  PrepareInputsOptions prep;
  prep.validity = options.validity;

  // Reduced images of the fitted lights.
  auto t = Clock::now();
  PHOTORIG_CHECK_EQ(mask.size(), std::size_t(width) * height);
  const int reduce = ChooseReduce(stream.reduce, width, height);
  g.reduce = reduce;
  const int rw = (width + reduce - 1) / reduce, rh = (height + reduce - 1) / reduce;
  core::ImageStack reduced_stack(k_count, rw, rh, 3, storage);
  std::atomic<int> dct_count{0};
  {
    core::ProgressOptions popts;
    popts.quiet = !options.progress;
    core::Progress progress("pass 1 (1/" + std::to_string(reduce) + ")", int64_t(fit.size()), popts);
    ParallelFor(static_cast<int>(fit.size()), threads, [&](int i, int) {
      const int k = fit[i];
      const float scale = dataset.exposure_scale.empty() ? 1.0f : static_cast<float>(dataset.exposure_scale[k]);
      const bool dct = core::ReadImageReduced(
          dataset.images[k], dataset.read, width, height, reduce, storage, scale,
          storage == core::StackStorage::kUInt16 ? reduced_stack.U16(k).data() : nullptr,
          storage == core::StackStorage::kFloat ? reduced_stack.F32(k).data() : nullptr, stream.reduce_dct);
      if (dct) ++dct_count;
      progress.Advance();
    });
  }
  g.dct_images = dct_count.load();
  // The flat field (vignetting), as LoadStack applies it: block means for the reduced images.
  const std::optional<core::Image> flat = core::LoadFlatField(dataset, {});
  if (flat) core::ApplyFlatField(*flat, 0, reduce, options.validity.saturation, &reduced_stack);
  const std::vector<uint8_t> reduced_mask = ReducedMask(mask, width, height, reduce);
  const double b0 = 0.5 * reduce - 0.5;
  const core::Dataset reduced_dataset = Resampled(dataset, reduce, b0, b0, rw, rh);
  FitInputs reduced_in = PrepareInputs(reduced_dataset, reduced_stack, reduced_mask, prep);
  report.warnings = CheckFittable(reduced_in, fit);
  report.timings_s["pass1_decode"] = Since(t);
  report.geometry = {core::ToString(reduced_in.light_model), reduced_in.light_model_note, reduced_in.per_pixel_view,
                     std::count(mask.begin(), mask.end(), uint8_t(1))};

  // Normals: decided (auto) and used for the lobe on the reduced images; per band in pass 2.
  t = Clock::now();
  g.normals = ReducedNormals(options, width, height, reduce, fit, &reduced_in);
  const NormalsSummary& ns = g.normals;
  report.timings_s["normals"] = Since(t);

  // Model selection (--model auto), on the reduced images.
  g.model = options.model;
  g.lobe_mode = options.lobe.mode;
  if (options.auto_model) {
    t = Clock::now();
    SelectOptions sel = options.select;
    if (sel.candidates.empty()) sel.candidates = StreamableModels();
    sel.blend = false;  // a blend's parts are not streamed (core::Streamable)
    sel = SelectOptionsFor(sel, reduced_in, dataset, threads);
    const SelectSummary ss = SelectModel(reduced_in, fit, sel, options.lobe, options.linear);
    g.model = ss.chosen;
    // The selection may choose the lobe fit too (SelectOptions::try_both_lobe_fits).
    if (ss.chosen_lobe_fit == "paper") g.lobe_mode = LobeFitOptions::Mode::kPaper;
    if (ss.chosen_lobe_fit == "pooled") g.lobe_mode = LobeFitOptions::Mode::kPooled;
    report.selection = FitSummary::Selection{
        ss.ToJson(), ss.BriefReport(), "cross-validated on the pass-1 images reduced " + std::to_string(reduce) + "x"};
    report.model = ModelName(ss.chosen);
    report.timings_s["selection"] = Since(t);
  }

  // Lobe, on the reduced images.
  t = Clock::now();
  if (UsesLobe(g.model)) {
    LobeFitOptions lo = options.lobe;
    lo.mode = g.lobe_mode;
    lo.threads = std::max(1, lo.threads);
    g.lobe = FitLobe(reduced_in, fit, lo);
    report.lobe = g.lobe;
    report.lobe_reduce = reduce;
  }
  report.timings_s["lobe"] = Since(t);
  g.uniform_paper = UsesLobe(g.model) &&
                    ResolveLobeMode(g.lobe_mode, reduced_in.flat_normals) == LobeFitOptions::Mode::kPaper &&
                    reduced_in.flat_normals && ns.mode != "ps" &&
                    reduced_in.light_model == core::LightModel::kDirectional && !reduced_in.per_pixel_view;
  if (g.uniform_paper) g.reduced_sums = MaskSums(reduced_in, fit, threads);
  return g;
}

// --- pass 2 --------------------------------------------------------------------------------------

void StreamBandTotals::Add(const StreamBandTotals& o) {
  bands += o.bands;
  if (fit_stats.empty())
    fit_stats = o.fit_stats, held_stats = o.held_stats, exact_sums = o.exact_sums;
  else {
    PHOTORIG_CHECK_EQ(fit_stats.size(), o.fit_stats.size());
    PHOTORIG_CHECK_EQ(held_stats.size(), o.held_stats.size());
    PHOTORIG_CHECK_EQ(exact_sums.size(), o.exact_sums.size());
    for (std::size_t i = 0; i < fit_stats.size(); ++i) fit_stats[i].Add(o.fit_stats[i]);
    for (std::size_t i = 0; i < held_stats.size(); ++i) held_stats[i].Add(o.held_stats[i]);
    for (std::size_t i = 0; i < exact_sums.size(); ++i)
      for (int c = 0; c < 4; ++c) exact_sums[i][c] += o.exact_sums[i][c];
  }
  linear.run |= o.linear.run;
  linear.pixels += o.linear.pixels, linear.samples += o.linear.samples;
  linear.weighted_samples += o.linear.weighted_samples, linear.no_data_pixels += o.linear.no_data_pixels;
  linear.ill_conditioned_pixels += o.linear.ill_conditioned_pixels;
  linear.cond_log10_max = std::max(linear.cond_log10_max, o.linear.cond_log10_max);
  linear.seconds += o.linear.seconds;
  cond_sum += o.cond_sum;
  ps_failed += o.ps_failed;
  for (const auto& [k, v] : o.seconds.items()) seconds[k] = seconds.value(k, 0.0) + v.get<double>();
}

nlohmann::json StreamBandTotals::ToJson() const {
  return {{"bands", bands},
          {"fit", StatsToJson(fit_stats)},
          {"held_out", StatsToJson(held_stats)},
          {"linear",
           {linear.run, linear.pixels, linear.samples, linear.weighted_samples, linear.no_data_pixels,
            linear.ill_conditioned_pixels, linear.cond_log10_max, linear.seconds}},
          {"cond_sum", cond_sum},
          {"ps_failed", ps_failed},
          {"exact_sums", exact_sums},
          {"seconds", seconds}};
}

StreamBandTotals StreamBandTotals::FromJson(const nlohmann::json& j, const std::filesystem::path& source) {
  StreamBandTotals t;
  try {
    t.bands = j.at("bands").get<int>();
    t.fit_stats = StatsFromJson(j.at("fit"));
    t.held_stats = StatsFromJson(j.at("held_out"));
    const nlohmann::json& l = j.at("linear");
    t.linear.run = l.at(0).get<bool>();
    t.linear.pixels = l.at(1).get<int64_t>(), t.linear.samples = l.at(2).get<int64_t>();
    t.linear.weighted_samples = l.at(3).get<int64_t>(), t.linear.no_data_pixels = l.at(4).get<int64_t>();
    t.linear.ill_conditioned_pixels = l.at(5).get<int64_t>();
    t.linear.cond_log10_max = l.at(6).get<double>(), t.linear.seconds = l.at(7).get<double>();
    t.cond_sum = j.at("cond_sum").get<double>();
    t.ps_failed = j.at("ps_failed").get<int64_t>();
    t.exact_sums = j.at("exact_sums").get<std::vector<std::array<double, 4>>>();
    t.seconds = j.at("seconds");
  } catch (const nlohmann::json::exception& e) {
    core::ThrowInput(source, 0, std::string("band totals: ") + e.what());
  }
  return t;
}

StreamBands::StreamBands(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                         const StreamGlobals& globals, std::vector<uint8_t> mask)
    : dataset_(dataset), options_(options), stream_(stream), globals_(globals), mask_(std::move(mask)) {
  CheckStreamable(options, stream);
  width_ = dataset.info.width, height_ = dataset.info.height;
  const int k_count = dataset.size();
  storage_ = StorageOf(dataset);
  prep_.validity = options.validity;
  for (int k : globals.fit_lights)
    if (k < 0 || k >= k_count) throw core::InputError({"", 0, 0, "global terms"}, "light index out of range");
  used_ = globals.fit_lights;
  used_.insert(used_.end(), globals.held_out_lights.begin(), globals.held_out_lights.end());
  std::sort(used_.begin(), used_.end());

  chosen_ = options;
  chosen_.model = globals.model;
  chosen_.auto_model = false;
  chosen_.lobe.mode = globals.lobe_mode;
  chosen_.given_lobe = &globals_.lobe;
  // Residual tiles small enough for the cache at this width.
  chosen_.linear.band_rows = std::max(1, std::min(chosen_.linear.band_rows, stream.tile_pixels / width_));
  nopt_ = options.normals;
  if (nopt_.threads == 0) nopt_.threads = options.threads;
  band_ps_ = globals.normals.mode == "ps";
  if (nopt_.mode == NormalsOptions::Mode::kFile) file_normals_ = ReadNormalMap(nopt_.file, width_, height_);

  PHOTORIG_CHECK_EQ(mask_.size(), std::size_t(width_) * height_);
  flat_ = core::LoadFlatField(dataset, {});
  mask_pixels_ = std::count(mask_.begin(), mask_.end(), uint8_t(1));
  row_begin_ = height_, row_end_ = 0;
  for (int y = 0; y < height_; ++y)
    for (int x = 0; x < width_; ++x)
      if (mask_[std::size_t(y) * width_ + x]) {
        row_begin_ = std::min(row_begin_, y), row_end_ = y + 1;
        break;
      }
  auto stride_for = [&](int64_t limit, int64_t at_least) {
    return limit > 0 ? std::max<int64_t>(at_least, (mask_pixels_ + limit - 1) / limit) : at_least;
  };
  fit_stride_ = static_cast<int>(stride_for(stream.fit_metric_pixels, options.fit_metrics_stride));
  held_stride_ = static_cast<int>(stride_for(stream.held_out_metric_pixels, 1));
  bands_ = (height_ + stream.band_rows - 1) / stream.band_rows;

  // The material's header (params, channels) and its empty rows, from a one-row, unmasked
  // stand-in of the first row.
  core::ImageStack proto_stack(k_count, width_, 1, 3, storage_);
  FitInputs proto_in = PrepareInputs(Resampled(dataset, 1, 0, 0, width_, 1), proto_stack,
                                     std::vector<uint8_t>(std::size_t(width_), 0), prep_);
  header_ = FitModel(proto_in, globals.fit_lights, chosen_).material;
  names_ = header_.channel_names();
  nch_ = static_cast<int>(names_.size());
  provenance_ = {{"tool", "photorig fit"},     {"dataset", dataset.root.filename().string()},
                 {"quality", options.quality}, {"normals", globals.normals.mode},
                 {"holdout", options.holdout}, {"streamed", true}};
  {  // The data set's lights (fit/export/ judges an export over them).
    nlohmann::json lights = nlohmann::json::array();
    for (int k = 0; k < dataset.size(); ++k) {
      const Eigen::Vector3d d = dataset.lights.lights[k].direction_in_sample;
      lights.push_back({std::round(d.x() * 1e4) / 1e4, std::round(d.y() * 1e4) / 1e4, std::round(d.z() * 1e4) / 1e4});
    }
    provenance_["lights"] = lights;
  }
  params_ = header_.params;
  RecordEncoding(dataset, &params_, &provenance_);
  const int64_t material_bytes = int64_t(width_) * height_ * nch_ * 4;
  compression_ = stream.compression != "auto" ? stream.compression
                                              : (material_bytes <= stream.zip_max_mib * kMiB ? "zip" : "none");

  shown_ = globals.held_out_lights;
  if (shown_.empty() && !globals.fit_lights.empty()) shown_ = {globals.fit_lights.front()};
  step_ = std::max(1, (width_ + stream.preview_width - 1) / stream.preview_width);
  off_x_ = std::min(step_ / 2, width_ - 1), off_y_ = std::min(step_ / 2, height_ - 1);
  pw_ = (width_ - off_x_ + step_ - 1) / step_, ph_ = (height_ - off_y_ + step_ - 1) / step_;
}

core::MaterialWriterOptions StreamBands::WriterOptions() const {
  core::MaterialWriterOptions w;
  w.compression = compression_;
  w.preview = exporter::PreviewFunction(header_.model, params_, names_, width_, height_);
  return w;
}

void StreamBands::StartPreview(int shown_lights_max, StreamFitResult* result) const {
  result->shown_lights = shown_;
  if (int(result->shown_lights.size()) > shown_lights_max) result->shown_lights.resize(std::max(0, shown_lights_max));
  result->fit_lights = globals_.fit_lights;
  result->held_out_lights = globals_.held_out_lights;
  result->preview_stack = std::make_unique<core::ImageStack>(dataset_.size(), pw_, ph_, 3, storage_);
  result->preview = core::Material(pw_, ph_, names_);
  result->preview.model = header_.model;
  result->preview.params = header_.params;
  result->preview.provenance = provenance_;
  result->preview_mask.assign(std::size_t(pw_) * ph_, 0);
}

void StreamBands::KeepPreview(int y0, int h, const float* rows, const core::ImageStack* stack,
                              StreamFitResult* result) const {
  for (int y = y0; y < y0 + h; ++y) {
    if (y < off_y_ || (y - off_y_) % step_ != 0) continue;
    const int py = (y - off_y_) / step_;
    for (int px = 0; px < pw_; ++px) {
      const int x = off_x_ + px * step_;
      const std::size_t p = std::size_t(y - y0) * width_ + x;
      std::copy_n(rows + p * nch_, nch_, result->preview.data() + (std::size_t(py) * pw_ + px) * nch_);
      result->preview_mask[std::size_t(py) * pw_ + px] = mask_[std::size_t(y) * width_ + x];
      if (!stack) continue;
      for (int k : result->shown_lights)
        for (int c = 0; c < 3; ++c) {
          if (storage_ == core::StackStorage::kUInt16)
            result->preview_stack->U16(k).at(px, py, c) = stack->U16(k).at(x, y - y0, c);
          else
            result->preview_stack->F32(k).at(px, py, c) = stack->F32(k).at(x, y - y0, c);
        }
    }
  }
}

std::pair<int, int> StreamBands::PreviewRows(int band_begin, int band_end) const {
  const int y0 = band_begin * stream_.band_rows, y1 = std::min(height_, band_end * stream_.band_rows);
  auto first_at_or_after = [&](int y) { return y <= off_y_ ? 0 : (y - off_y_ + step_ - 1) / step_; };
  return {std::min(ph_, first_at_or_after(y0)), std::min(ph_, first_at_or_after(y1))};
}

StreamBandTotals StreamBands::FitBands(int band_begin, int band_end, const RowSink& sink,
                                       StreamFitResult* result) const {
  PHOTORIG_CHECK(0 <= band_begin && band_begin <= band_end && band_end <= bands_);
  const int threads = options_.threads;
  const int k_count = dataset_.size();
  const std::vector<int>& fit = globals_.fit_lights;
  const std::vector<int>& held = globals_.held_out_lights;
  StreamBandTotals totals;
  totals.fit_stats.resize(fit.size());
  totals.held_stats.resize(held.size());
  for (std::size_t i = 0; i < fit.size(); ++i) totals.fit_stats[i].light = fit[i];
  for (std::size_t i = 0; i < held.size(); ++i) totals.held_stats[i].light = held[i];
  if (globals_.uniform_paper) totals.exact_sums.assign(fit.size(), {0, 0, 0, 0});
  double t_decode = 0, t_prepare = 0, t_normals = 0, t_model = 0, t_metrics = 0, t_open = 0;
  std::atomic<double> t_write{0};
  double t_write_wait = 0;

  auto t = Clock::now();
  std::vector<std::unique_ptr<core::ImageRowReader>> readers(k_count);
  for (int k : used_) {
    const float scale = dataset_.exposure_scale.empty() ? 1.0f : static_cast<float>(dataset_.exposure_scale[k]);
    readers[k] = core::ImageRowReader::Open(dataset_.images[k], dataset_.read, width_, height_, storage_, scale);
  }
  t_open = Since(t);
  std::unique_ptr<core::ImageStack> band_stack;
  std::vector<float> empty_rows;
  core::ProgressOptions popts;
  popts.quiet = !options_.progress;
  core::Progress progress("pass 2 (bands)", band_end - band_begin, popts);

  // Each band's rows are written by a background thread while the next band is decoded and
  // fitted (the uncompressed write of a 12-MP material was ~10 % of the wall time, serial).
  // One write in flight at a time, so the rows still reach the sink in order; the future
  // (std::async's) is waited for by its destructor when an error unwinds, before the rows it
  // writes are freed.
  core::Material pending_material;
  std::vector<float> pending_rows;
  std::future<void> pending_write;
  const auto wait_write = [&] {
    if (!pending_write.valid()) return;
    const auto tw = Clock::now();
    pending_write.get();  // rethrows the sink's error
    t_write_wait += Since(tw);
  };
  const auto write_async = [&](int h, const float* rows) {
    pending_write = std::async(std::launch::async, [&sink, &t_write, h, rows] {
      const auto tw = Clock::now();
      sink(h, rows);
      t_write = t_write + Since(tw);
    });
  };

  for (int band = band_begin; band < band_end; ++band) {
    const int y0 = band * stream_.band_rows, y1 = std::min(height_, y0 + stream_.band_rows), h = y1 - y0;
    if (y1 <= row_begin_ || y0 >= row_end_) {
      // No masked pixel: the stand-in's row, repeated (normals from the file when given).
      wait_write();
      empty_rows.resize(std::size_t(h) * width_ * nch_);
      for (int y = 0; y < h; ++y) {
        std::copy_n(header_.data(), std::size_t(width_) * nch_, empty_rows.data() + std::size_t(y) * width_ * nch_);
        if (!file_normals_.empty())
          for (int x = 0; x < width_; ++x)
            std::copy_n(&file_normals_[3 * (std::size_t(y0 + y) * width_ + x)], 3,
                        &empty_rows[(std::size_t(y) * width_ + x) * nch_ + 1]);
      }
      if (result) KeepPreview(y0, h, empty_rows.data(), nullptr, result);
      pending_rows.swap(empty_rows);
      write_async(h, pending_rows.data());
      progress.Advance();
      continue;
    }
    ++totals.bands;
    // Decode the band of every used image.
    auto tb = Clock::now();
    if (!band_stack || band_stack->height() != h)
      band_stack = std::make_unique<core::ImageStack>(k_count, width_, h, 3, storage_);
    ParallelFor(static_cast<int>(used_.size()), threads, [&](int i, int) {
      const int k = used_[i];
      core::ImageRowReader& r = *readers[k];
      if (r.next_row() < y0) r.Skip(y0 - r.next_row());
      if (storage_ == core::StackStorage::kUInt16)
        r.Read(h, band_stack->U16(k).data());
      else
        r.Read(h, band_stack->F32(k).data());
    });
    if (flat_) core::ApplyFlatField(*flat_, y0, 1, options_.validity.saturation, band_stack.get());
    t_decode += Since(tb);
    tb = Clock::now();
    std::vector<uint8_t> band_mask(mask_.begin() + std::ptrdiff_t(y0) * width_,
                                   mask_.begin() + std::ptrdiff_t(y1) * width_);
    FitInputs band_in =
        PrepareInputs(Resampled(dataset_, 1, 0, y0, width_, h), *band_stack, std::move(band_mask), prep_);
    t_prepare += Since(tb);
    tb = Clock::now();
    if (!file_normals_.empty()) {
      std::copy_n(&file_normals_[3 * std::size_t(y0) * width_], 3 * std::size_t(h) * width_, band_in.normals.data());
      band_in.flat_normals = false;
    } else if (band_ps_) {
      NormalsOptions bo = nopt_;
      bo.mode = NormalsOptions::Mode::kPs;
      totals.ps_failed += EstimateNormals(bo, fit, &band_in).failed_pixels;
    }
    t_normals += Since(tb);
    tb = Clock::now();
    ModelFit mf = FitModel(band_in, fit, chosen_);
    t_model += Since(tb);
    if (mf.linear.run) {
      LinearFitSummary& linear = totals.linear;
      linear.run = true;
      linear.pixels += mf.linear.pixels, linear.samples += mf.linear.samples;
      linear.weighted_samples += mf.linear.weighted_samples, linear.no_data_pixels += mf.linear.no_data_pixels;
      linear.ill_conditioned_pixels += mf.linear.ill_conditioned_pixels;
      totals.cond_sum += mf.linear.cond_log10_mean * double(mf.linear.pixels - mf.linear.no_data_pixels);
      linear.cond_log10_max = std::max(linear.cond_log10_max, mf.linear.cond_log10_max);
      linear.seconds += mf.linear.seconds;
    }
    tb = Clock::now();
    const Reconstructor recon(mf.material);
    const auto fs = ScoreLights(recon, band_in, fit, threads, fit_stride_);
    for (std::size_t i = 0; i < fit.size(); ++i) totals.fit_stats[i].Add(fs[i]);
    if (!held.empty()) {
      const auto hs = ScoreLights(recon, band_in, held, threads, held_stride_);
      for (std::size_t i = 0; i < held.size(); ++i) totals.held_stats[i].Add(hs[i]);
    }
    if (globals_.uniform_paper) {
      const auto sums = MaskSums(band_in, fit, threads);
      for (std::size_t i = 0; i < fit.size(); ++i)
        for (int c = 0; c < 4; ++c) totals.exact_sums[i][c] += sums[i][c];
    }
    if (result) KeepPreview(y0, h, mf.material.data(), band_stack.get(), result);
    t_metrics += Since(tb);
    wait_write();
    pending_material = std::move(mf.material);
    write_async(h, pending_material.data());
    progress.Advance();
  }
  wait_write();
  progress.Finish();
  totals.seconds = {
      {"open_readers", t_open},          {"decode", t_decode}, {"prepare", t_prepare}, {"normals_bands", t_normals},
      {"linear", totals.linear.seconds}, {"model", t_model},   {"metrics", t_metrics}, {"write", t_write.load()},
      {"write_wait", t_write_wait}};
  return totals;
}

void StreamBands::Finish(const StreamBandTotals& totals, double seconds, StreamFitResult* result) const {
  StreamFitSummary& summary = result->summary;
  FitSummary& report = summary.fit;
  report = globals_.report;
  summary.reduce = globals_.reduce;
  summary.bands = totals.bands;
  summary.compression = compression_;
  for (const auto& [k, v] : totals.seconds.items()) report.timings_s[k] = v.get<double>();
  NormalsSummary ns = globals_.normals;
  if (band_ps_) ns.failed_pixels = totals.ps_failed;
  report.normals = FitSummary::Normals{NormalsModeName(options_.normals.mode), ns};
  if (totals.linear.run) {
    LinearFitSummary linear = totals.linear;
    const int64_t solved = linear.pixels - linear.no_data_pixels;
    linear.cond_log10_mean = solved > 0 ? totals.cond_sum / double(solved) : 0.0;
    report.linear = FitSummary::Linear{linear, options_.linear.lambda};
  }
  report.bytes_per_pixel = BytesPerPixel(chosen_.model);
  FitSummary::Metrics& metrics = report.metrics.emplace();
  metrics.fit = totals.fit_stats;
  metrics.held_out = totals.held_stats;
  metrics.fit_pixel_stride = fit_stride_;
  metrics.held_out_pixel_stride = held_stride_;
  if (globals_.uniform_paper) {
    double worst = 0;
    for (std::size_t i = 0; i < globals_.fit_lights.size(); ++i)
      for (int c = 0; c < 3; ++c) {
        const auto& r = globals_.reduced_sums[i];
        const auto& e = totals.exact_sums[i];
        const double a = r[3] > 0 ? r[c] / r[3] : 0.0;
        const double b = e[3] > 0 ? e[c] / e[3] : 0.0;
        if (b > 1e-6) worst = std::max(worst, std::fabs(a - b) / b);
      }
    summary.lobe_mean_max_rel_diff = worst;
  }
  const StreamDecision decision = DecideStreaming(dataset_, options_, stream_);
  report.streaming = FitSummary::Streaming{"",
                                           stream_.band_rows,
                                           summary.bands,
                                           globals_.reduce,
                                           globals_.dct_images,
                                           chosen_.linear.band_rows,
                                           summary.compression,
                                           step_,
                                           decision.in_memory_bytes,
                                           decision.streaming_bytes,
                                           summary.lobe_mean_max_rel_diff};
  // As the in-memory fit's report: the material holds display values (RecordEncoding).
  if (params_.value("encoding", std::string()) == "srgb") report.material_encoding = "srgb";

  // Preview inputs for the HTML report (point samples of the material and the shown lights).
  result->preview_inputs = PrepareInputs(Resampled(dataset_, step_, off_x_, off_y_, pw_, ph_), *result->preview_stack,
                                         result->preview_mask, prep_);
  FitInputs& pin = result->preview_inputs;
  for (std::size_t p = 0; p < std::size_t(pw_) * ph_; ++p)
    for (int a = 0; a < 3; ++a) pin.normals[3 * p + a] = result->preview.data()[p * nch_ + 1 + a];
  pin.flat_normals = !band_ps_ && file_normals_.empty();
  metrics.file_codes = ScoresInFileCodes(pin, dataset_.info.bits_per_sample);

  summary.run = true;
  report.run = true;
  report.model = ModelName(chosen_.model);
  report.fit = Combine(totals.fit_stats);
  report.held_out = Combine(totals.held_stats);
  report.seconds = seconds;
  report.timings_s["fit_total"] = seconds;
}

StreamFitResult FitStreaming(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                             const std::filesystem::path& material_path, int shown_lights_max) {
  const auto start = Clock::now();
  std::vector<uint8_t> mask = core::LoadMask(dataset);
  const StreamGlobals globals = FitStreamGlobals(dataset, options, stream, mask);
  const StreamBands bands(dataset, options, stream, globals, std::move(mask));
  StreamFitResult result;
  bands.StartPreview(shown_lights_max, &result);
  core::MaterialWriter writer(material_path, bands.width(), bands.height(), bands.channel_names(), bands.header().model,
                              bands.material_params(), bands.provenance(), bands.WriterOptions());
  StreamBandTotals totals = bands.FitBands(
      0, bands.bands(), [&writer](int h, const float* rows) { writer.WriteRows(h, rows); }, &result);
  auto t = Clock::now();
  writer.Commit();
  const double commit = Since(t);
  totals.seconds["write"] = totals.seconds.value("write", 0.0) + commit;
  totals.seconds["write_wait"] = totals.seconds.value("write_wait", 0.0) + commit;
  bands.Finish(totals, Since(start), &result);
  return result;
}

}  // namespace photorig::fit
