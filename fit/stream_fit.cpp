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

StreamFitResult FitStreaming(const core::Dataset& dataset, const FitOptions& options, const StreamFitOptions& stream,
                             const std::filesystem::path& material_path, int shown_lights_max) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "fit options"}, why);
  if (!stream.IsValid(&why)) throw core::InputError({"", 0, 0, "streaming options"}, why);
  if (options.loo)
    throw core::InputError({"", 0, 0, "--loo"},
                           "leave-one-out is not supported by the streaming fit; drop --loo, or raise --max-memory so "
                           "that the set is fitted in memory");
  if (!options.auto_model && !Streamable(options.model))
    throw core::InputError({"", 0, 0, "--model"}, std::string("model ") + ModelName(options.model) +
                                                      " fits global terms of its own and is not supported by the "
                                                      "streaming fit; raise --max-memory to fit it in memory");
  for (ModelKind k : options.select.candidates)
    if (!Streamable(k))
      throw core::InputError({"", 0, 0, "--candidates"},
                             std::string("model ") + ModelName(k) + " is not supported by the streaming fit");

  const auto start = Clock::now();
  StreamFitResult result;
  StreamFitSummary& summary = result.summary;
  nlohmann::json& report = summary.fit.report;
  const int width = dataset.info.width, height = dataset.info.height, k_count = dataset.size();
  const int threads = options.threads;
  report["format"] = "photorig.fit-report/1";
  report["dataset"] = {{"path", dataset.root.filename().string()},
                       {"format", core::ToString(dataset.format)},
                       {"lights", k_count},
                       {"width", width},
                       {"height", height},
                       {"transfer", core::ToString(dataset.info.transfer)}};
  report["model"] = ModelName(options.model);
  report["quality"] = options.quality;

  // Lights, as FitLoaded chooses them.
  std::vector<int> held;
  std::vector<int>& fit = result.fit_lights;
  ChooseLights(k_count, options.holdout, options.light_stride, &fit, &held);
  result.held_out_lights = held;
  report["lights"] = {
      {"fit", fit}, {"held_out", held}, {"holdout", options.holdout}, {"light_stride", options.light_stride}};
  if (fit.size() < 3) {
    PHOTORIG_LOG(kWarning) << "fit: only " << fit.size() << " lights to fit";
  }
  std::vector<int> used = fit;
  used.insert(used.end(), held.begin(), held.end());
  std::sort(used.begin(), used.end());

  const core::StackStorage storage = StorageOf(dataset);
  PrepareInputsOptions prep;
  prep.validity = options.validity;

  // --- pass 1: reduced images ------------------------------------------------------------------
  auto t = Clock::now();
  const std::vector<uint8_t> mask = core::LoadMask(dataset);
  const int reduce = ChooseReduce(stream.reduce, width, height);
  summary.reduce = reduce;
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
  // The flat field (vignetting), as LoadStack applies it: block means for the reduced images.
  const std::optional<core::Image> flat = core::LoadFlatField(dataset, {});
  if (flat) core::ApplyFlatField(*flat, 0, reduce, options.validity.saturation, &reduced_stack);
  // A reduced pixel is in the mask when its whole block is (block means mix nothing from
  // outside), or, if no block is whole, when any of it is.
  std::vector<uint8_t> reduced_mask(std::size_t(rw) * rh, 0);
  for (int pass = 0; pass < 2; ++pass) {
    bool any = false;
    for (int ry = 0; ry < rh; ++ry)
      for (int rx = 0; rx < rw; ++rx) {
        int in = 0, all = 0;
        for (int y = ry * reduce; y < std::min(height, (ry + 1) * reduce); ++y)
          for (int x = rx * reduce; x < std::min(width, (rx + 1) * reduce); ++x, ++all)
            in += mask[std::size_t(y) * width + x];
        const bool m = pass == 0 ? in == all : in > 0;
        reduced_mask[std::size_t(ry) * rw + rx] = m;
        any |= m;
      }
    if (any) break;
  }
  const double b0 = 0.5 * reduce - 0.5;
  const core::Dataset reduced_dataset = Resampled(dataset, reduce, b0, b0, rw, rh);
  FitInputs reduced_in = PrepareInputs(reduced_dataset, reduced_stack, reduced_mask, prep);
  report["warnings"] = CheckFittable(reduced_in, fit);
  report["timings_s"]["pass1_decode"] = Since(t);
  report["geometry"] = {{"light_model", core::ToString(reduced_in.light_model)},
                        {"light_model_note", reduced_in.light_model_note},
                        {"per_pixel_view", reduced_in.per_pixel_view},
                        {"mask_pixels", std::count(mask.begin(), mask.end(), uint8_t(1))}};

  // Normals: decided (auto) and used for the lobe on the reduced images; per band in pass 2.
  t = Clock::now();
  NormalsOptions nopt = options.normals;
  if (nopt.threads == 0) nopt.threads = threads;
  const bool needs_normals = UsesNormals(options.model) || options.auto_model;
  NormalsSummary ns;
  std::vector<float> file_normals;  // full resolution, --normals FILE only
  if (nopt.mode == NormalsOptions::Mode::kFile) {
    file_normals = ReadNormalMap(nopt.file, width, height);
    for (int ry = 0; ry < rh; ++ry)
      for (int rx = 0; rx < rw; ++rx) {
        const int x = std::min(width - 1, rx * reduce + reduce / 2), y = std::min(height - 1, ry * reduce + reduce / 2);
        std::copy_n(&file_normals[3 * (std::size_t(y) * width + x)], 3,
                    &reduced_in.normals[3 * (std::size_t(ry) * rw + rx)]);
      }
    reduced_in.flat_normals = false;
    ns.run = true;
    ns.mode = "file";
    ns.reason = "given: " + nopt.file.filename().string();
  } else if (needs_normals) {
    ns = EstimateNormals(nopt, fit, &reduced_in);
    if (nopt.mode == NormalsOptions::Mode::kAuto)
      ns.reason += " (judged on the pass-1 images reduced " + std::to_string(reduce) + "x)";
  } else {
    ns.run = true;
    ns.mode = "flat";
    ns.reason = std::string("model ") + ModelName(options.model) + " does not use normals";
  }
  const bool band_ps = ns.mode == "ps";
  report["timings_s"]["normals"] = Since(t);

  // Model selection (--model auto), on the reduced images.
  FitOptions chosen = options;
  if (options.auto_model) {
    t = Clock::now();
    SelectOptions sel = options.select;
    if (sel.candidates.empty()) sel.candidates = StreamableModels();
    if (sel.threads == 0) sel.threads = threads;
    sel.bits_per_sample = dataset.info.bits_per_sample;
    sel.srgb = dataset.read.decode != core::ReadOptions::Decode::kLinear;
    const SelectSummary ss = SelectModel(reduced_in, fit, sel, options.lobe, options.linear);
    chosen.model = ss.chosen;
    chosen.auto_model = false;
    // The selection may choose the lobe fit too (SelectOptions::try_both_lobe_fits).
    if (ss.chosen_lobe_fit == "paper") chosen.lobe.mode = LobeFitOptions::Mode::kPaper;
    if (ss.chosen_lobe_fit == "pooled") chosen.lobe.mode = LobeFitOptions::Mode::kPooled;
    report["selection"] = ss.ToJson();
    report["selection"]["brief"] = ss.BriefReport();
    report["selection"]["note"] = "cross-validated on the pass-1 images reduced " + std::to_string(reduce) + "x";
    report["model"] = ModelName(ss.chosen);
    report["timings_s"]["selection"] = Since(t);
  }

  // Lobe, on the reduced images.
  t = Clock::now();
  LobeFitSummary lobe;
  if (UsesLobe(chosen.model)) {
    LobeFitOptions lo = chosen.lobe;
    lo.threads = std::max(1, lo.threads);
    lobe = FitLobe(reduced_in, fit, lo);
    report["lobe"] = {{"mode", lobe.mode},
                      {"params", lobe.params.ToJson()},
                      {"observations", lobe.observations},
                      {"iterations", lobe.iterations},
                      {"initial_cost", lobe.initial_cost},
                      {"final_cost", lobe.final_cost},
                      {"termination", lobe.termination},
                      {"converged", lobe.converged},
                      {"note", lobe.lobe_note},
                      {"reduce", reduce}};
  }
  report["timings_s"]["lobe"] = Since(t);
  chosen.given_lobe = &lobe;
  // Residual tiles small enough for the cache at this width.
  chosen.linear.band_rows = std::max(1, std::min(chosen.linear.band_rows, stream.tile_pixels / width));
  const bool uniform_paper =
      UsesLobe(chosen.model) &&
      ResolveLobeMode(chosen.lobe.mode, reduced_in.flat_normals) == LobeFitOptions::Mode::kPaper &&
      reduced_in.flat_normals && !band_ps && reduced_in.light_model == core::LightModel::kDirectional &&
      !reduced_in.per_pixel_view;
  std::vector<std::array<double, 4>> reduced_sums, exact_sums;
  if (uniform_paper) {
    reduced_sums = MaskSums(reduced_in, fit, threads);
    exact_sums.assign(fit.size(), {0, 0, 0, 0});
  }
  // Pass-1 data are no longer needed.
  reduced_in = FitInputs();
  reduced_stack = core::ImageStack();

  // --- header, writer, preview -----------------------------------------------------------------
  // The material's header (params, channels) and its empty rows, from a one-row, unmasked
  // stand-in of the first row.
  core::ImageStack proto_stack(k_count, width, 1, 3, storage);
  FitInputs proto_in = PrepareInputs(Resampled(dataset, 1, 0, 0, width, 1), proto_stack,
                                     std::vector<uint8_t>(std::size_t(width), 0), prep);
  ModelFit header = FitModel(proto_in, fit, chosen);
  const std::vector<std::string> names = header.material.channel_names();
  const int nch = static_cast<int>(names.size());
  nlohmann::json provenance = {{"tool", "photorig fit"},     {"dataset", dataset.root.filename().string()},
                               {"quality", options.quality}, {"normals", ns.mode},
                               {"holdout", options.holdout}, {"streamed", true}};
  {  // The data set's lights (fit/export/ judges an export over them).
    nlohmann::json lights = nlohmann::json::array();
    for (int k = 0; k < dataset.size(); ++k) {
      const Eigen::Vector3d d = dataset.lights.lights[k].direction_in_sample;
      lights.push_back({std::round(d.x() * 1e4) / 1e4, std::round(d.y() * 1e4) / 1e4, std::round(d.z() * 1e4) / 1e4});
    }
    provenance["lights"] = lights;
  }
  const int64_t material_bytes = int64_t(width) * height * nch * 4;
  summary.compression = stream.compression != "auto" ? stream.compression
                                                     : (material_bytes <= stream.zip_max_mib * kMiB ? "zip" : "none");
  core::MaterialWriterOptions wopt;
  wopt.compression = summary.compression;
  wopt.preview = exporter::PreviewFunction(header.material.model, header.material.params, names, width, height);
  core::MaterialWriter writer(material_path, width, height, names, header.material.model, header.material.params,
                              provenance, wopt);

  std::vector<int>& shown = result.shown_lights;
  shown = held;
  if (shown.empty() && !fit.empty()) shown = {fit.front()};
  if (int(shown.size()) > shown_lights_max) shown.resize(std::max(0, shown_lights_max));
  const int step = std::max(1, (width + stream.preview_width - 1) / stream.preview_width);
  const int off_x = std::min(step / 2, width - 1), off_y = std::min(step / 2, height - 1);
  const int pw = (width - off_x + step - 1) / step, ph = (height - off_y + step - 1) / step;
  result.preview_stack = std::make_unique<core::ImageStack>(k_count, pw, ph, 3, storage);
  result.preview = core::Material(pw, ph, names);
  result.preview.model = header.material.model;
  result.preview.params = header.material.params;
  result.preview.provenance = provenance;
  std::vector<uint8_t> preview_mask(std::size_t(pw) * ph, 0);

  // --- pass 2: bands of rows -------------------------------------------------------------------
  int row_begin = height, row_end = 0;
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      if (mask[std::size_t(y) * width + x]) {
        row_begin = std::min(row_begin, y), row_end = y + 1;
        break;
      }
  std::vector<std::unique_ptr<core::ImageRowReader>> readers(k_count);
  for (int k : used) {
    const float scale = dataset.exposure_scale.empty() ? 1.0f : static_cast<float>(dataset.exposure_scale[k]);
    readers[k] = core::ImageRowReader::Open(dataset.images[k], dataset.read, width, height, storage, scale);
  }
  const int64_t mask_pixels = std::count(mask.begin(), mask.end(), uint8_t(1));
  auto stride_for = [&](int64_t limit, int64_t at_least) {
    return limit > 0 ? std::max<int64_t>(at_least, (mask_pixels + limit - 1) / limit) : at_least;
  };
  const int fit_stride = static_cast<int>(stride_for(stream.fit_metric_pixels, options.fit_metrics_stride));
  const int held_stride = static_cast<int>(stride_for(stream.held_out_metric_pixels, 1));
  std::vector<ErrorStats> fit_stats(fit.size()), held_stats(held.size());
  for (std::size_t i = 0; i < fit.size(); ++i) fit_stats[i].light = fit[i];
  for (std::size_t i = 0; i < held.size(); ++i) held_stats[i].light = held[i];
  LinearFitSummary linear;
  double cond_sum = 0;
  int64_t ps_failed = 0;
  double t_decode = 0, t_prepare = 0, t_normals = 0, t_model = 0, t_metrics = 0, t_write = 0;
  std::unique_ptr<core::ImageStack> band_stack;
  std::vector<float> empty_rows;
  const int n_bands = (height + stream.band_rows - 1) / stream.band_rows;
  core::ProgressOptions popts;
  popts.quiet = !options.progress;
  core::Progress progress("pass 2 (bands)", n_bands, popts);

  // Each band's rows are written by a background thread while the next band is decoded and
  // fitted (the uncompressed write of a 12-MP material was ~10 % of the wall time, serial).
  // One write in flight at a time, so the rows still reach the writer in order; the future
  // is declared after the writer, so it is waited for before the writer is destroyed.
  core::Material pending_material;
  std::vector<float> pending_rows;
  double t_write_wait = 0;
  std::future<void> pending_write;
  const auto wait_write = [&] {
    if (!pending_write.valid()) return;
    const auto tw = Clock::now();
    pending_write.get();  // rethrows the writer's error
    t_write_wait += Since(tw);
  };
  const auto write_async = [&](int h, const float* rows) {
    pending_write = std::async(std::launch::async, [&writer, &t_write, h, rows] {
      const auto tw = Clock::now();
      writer.WriteRows(h, rows);
      t_write += Since(tw);
    });
  };

  auto keep_preview = [&](int y0, int h, const float* rows, const core::ImageStack* stack) {
    for (int y = y0; y < y0 + h; ++y) {
      if (y < off_y || (y - off_y) % step != 0) continue;
      const int py = (y - off_y) / step;
      for (int px = 0; px < pw; ++px) {
        const int x = off_x + px * step;
        const std::size_t p = std::size_t(y - y0) * width + x;
        std::copy_n(rows + p * nch, nch, result.preview.data() + (std::size_t(py) * pw + px) * nch);
        preview_mask[std::size_t(py) * pw + px] = mask[std::size_t(y) * width + x];
        if (!stack) continue;
        for (int k : shown)
          for (int c = 0; c < 3; ++c) {
            if (storage == core::StackStorage::kUInt16)
              result.preview_stack->U16(k).at(px, py, c) = stack->U16(k).at(x, y - y0, c);
            else
              result.preview_stack->F32(k).at(px, py, c) = stack->F32(k).at(x, y - y0, c);
          }
      }
    }
  };

  for (int band = 0; band < n_bands; ++band) {
    const int y0 = band * stream.band_rows, y1 = std::min(height, y0 + stream.band_rows), h = y1 - y0;
    if (y1 <= row_begin || y0 >= row_end) {
      // No masked pixel: the stand-in's row, repeated (normals from the file when given).
      wait_write();
      empty_rows.resize(std::size_t(h) * width * nch);
      for (int y = 0; y < h; ++y) {
        std::copy_n(header.material.data(), std::size_t(width) * nch, empty_rows.data() + std::size_t(y) * width * nch);
        if (!file_normals.empty())
          for (int x = 0; x < width; ++x)
            std::copy_n(&file_normals[3 * (std::size_t(y0 + y) * width + x)], 3,
                        &empty_rows[(std::size_t(y) * width + x) * nch + 1]);
      }
      keep_preview(y0, h, empty_rows.data(), nullptr);
      pending_rows.swap(empty_rows);
      write_async(h, pending_rows.data());
      progress.Advance();
      continue;
    }
    ++summary.bands;
    // Decode the band of every used image.
    auto tb = Clock::now();
    if (!band_stack || band_stack->height() != h)
      band_stack = std::make_unique<core::ImageStack>(k_count, width, h, 3, storage);
    ParallelFor(static_cast<int>(used.size()), threads, [&](int i, int) {
      const int k = used[i];
      core::ImageRowReader& r = *readers[k];
      if (r.next_row() < y0) r.Skip(y0 - r.next_row());
      if (storage == core::StackStorage::kUInt16)
        r.Read(h, band_stack->U16(k).data());
      else
        r.Read(h, band_stack->F32(k).data());
    });
    if (flat) core::ApplyFlatField(*flat, y0, 1, options.validity.saturation, band_stack.get());
    t_decode += Since(tb);
    tb = Clock::now();
    std::vector<uint8_t> band_mask(mask.begin() + std::ptrdiff_t(y0) * width,
                                   mask.begin() + std::ptrdiff_t(y1) * width);
    FitInputs band_in = PrepareInputs(Resampled(dataset, 1, 0, y0, width, h), *band_stack, std::move(band_mask), prep);
    t_prepare += Since(tb);
    tb = Clock::now();
    if (!file_normals.empty()) {
      std::copy_n(&file_normals[3 * std::size_t(y0) * width], 3 * std::size_t(h) * width, band_in.normals.data());
      band_in.flat_normals = false;
    } else if (band_ps) {
      NormalsOptions bo = nopt;
      bo.mode = NormalsOptions::Mode::kPs;
      ps_failed += EstimateNormals(bo, fit, &band_in).failed_pixels;
    }
    t_normals += Since(tb);
    tb = Clock::now();
    ModelFit mf = FitModel(band_in, fit, chosen);
    t_model += Since(tb);
    if (mf.linear.run) {
      linear.run = true;
      linear.pixels += mf.linear.pixels, linear.samples += mf.linear.samples;
      linear.weighted_samples += mf.linear.weighted_samples, linear.no_data_pixels += mf.linear.no_data_pixels;
      linear.ill_conditioned_pixels += mf.linear.ill_conditioned_pixels;
      cond_sum += mf.linear.cond_log10_mean * double(mf.linear.pixels - mf.linear.no_data_pixels);
      linear.cond_log10_max = std::max(linear.cond_log10_max, mf.linear.cond_log10_max);
      linear.seconds += mf.linear.seconds;
    }
    tb = Clock::now();
    const Reconstructor recon(mf.material);
    const auto fs = ScoreLights(recon, band_in, fit, threads, fit_stride);
    for (std::size_t i = 0; i < fit.size(); ++i) fit_stats[i].Add(fs[i]);
    if (!held.empty()) {
      const auto hs = ScoreLights(recon, band_in, held, threads, held_stride);
      for (std::size_t i = 0; i < held.size(); ++i) held_stats[i].Add(hs[i]);
    }
    if (uniform_paper) {
      const auto sums = MaskSums(band_in, fit, threads);
      for (std::size_t i = 0; i < fit.size(); ++i)
        for (int c = 0; c < 4; ++c) exact_sums[i][c] += sums[i][c];
    }
    keep_preview(y0, h, mf.material.data(), band_stack.get());
    t_metrics += Since(tb);
    wait_write();
    pending_material = std::move(mf.material);
    write_async(h, pending_material.data());
    progress.Advance();
  }
  readers.clear();
  band_stack.reset();
  wait_write();
  t = Clock::now();
  writer.Commit();
  t_write += Since(t);
  t_write_wait += Since(t);
  progress.Finish();

  report["timings_s"]["decode"] = t_decode;
  report["timings_s"]["prepare"] = t_prepare;
  report["timings_s"]["normals_bands"] = t_normals;
  report["timings_s"]["linear"] = linear.seconds;
  report["timings_s"]["model"] = t_model;
  report["timings_s"]["metrics"] = t_metrics;
  report["timings_s"]["write"] = t_write;            // in the writer thread, overlapped with the next band
  report["timings_s"]["write_wait"] = t_write_wait;  // of which the bands waited for
  report["normals"] = {{"requested", NormalsModeName(options.normals.mode)},
                       {"used", ns.mode},
                       {"reason", ns.reason},
                       {"ps_mean_spread_deg", ns.mean_spread_deg},
                       {"flat_residual", ns.flat_residual},
                       {"ps_residual", ns.ps_residual},
                       {"failed_pixels", band_ps ? ps_failed : ns.failed_pixels}};
  if (linear.run) {
    const int64_t solved = linear.pixels - linear.no_data_pixels;
    linear.cond_log10_mean = solved > 0 ? cond_sum / double(solved) : 0.0;
    report["linear"] = {{"pixels", linear.pixels},
                        {"samples", linear.samples},
                        {"weighted_samples", linear.weighted_samples},
                        {"no_data_pixels", linear.no_data_pixels},
                        {"ill_conditioned_pixels", linear.ill_conditioned_pixels},
                        {"cond_log10_mean", linear.cond_log10_mean},
                        {"cond_log10_max", linear.cond_log10_max},
                        {"lambda", options.linear.lambda}};
  }
  report["bytes_per_pixel"] = BytesPerPixel(chosen.model);
  report["metrics"] = MetricsJson(fit_stats, held_stats);
  report["metrics"]["fit_pixel_stride"] = fit_stride;
  report["metrics"]["held_out_pixel_stride"] = held_stride;
  if (uniform_paper) {
    double worst = 0;
    for (std::size_t i = 0; i < fit.size(); ++i)
      for (int c = 0; c < 3; ++c) {
        const double a = reduced_sums[i][3] > 0 ? reduced_sums[i][c] / reduced_sums[i][3] : 0.0;
        const double b = exact_sums[i][3] > 0 ? exact_sums[i][c] / exact_sums[i][3] : 0.0;
        if (b > 1e-6) worst = std::max(worst, std::fabs(a - b) / b);
      }
    summary.lobe_mean_max_rel_diff = worst;
  }
  const StreamDecision decision = DecideStreaming(dataset, options, stream);
  report["streaming"] = {{"band_rows", stream.band_rows},
                         {"bands_fitted", summary.bands},
                         {"reduce", reduce},
                         {"reduce_jpeg_dct_images", dct_count.load()},
                         {"residual_tile_rows", chosen.linear.band_rows},
                         {"compression", summary.compression},
                         {"preview_step", step},
                         {"in_memory_bytes_estimate", decision.in_memory_bytes},
                         {"streaming_bytes_estimate", decision.streaming_bytes},
                         {"lobe_means_max_rel_diff", summary.lobe_mean_max_rel_diff}};

  // Preview inputs for the HTML report (point samples of the material and the shown lights).
  result.preview_inputs =
      PrepareInputs(Resampled(dataset, step, off_x, off_y, pw, ph), *result.preview_stack, preview_mask, prep);
  FitInputs& pin = result.preview_inputs;
  for (std::size_t p = 0; p < std::size_t(pw) * ph; ++p)
    for (int a = 0; a < 3; ++a) pin.normals[3 * p + a] = result.preview.data()[p * nch + 1 + a];
  pin.flat_normals = !band_ps && file_normals.empty();

  summary.run = true;
  summary.fit.run = true;
  summary.fit.model = ModelName(chosen.model);
  summary.fit.fit = Combine(fit_stats);
  summary.fit.held_out = Combine(held_stats);
  summary.fit.seconds = Since(start);
  report["timings_s"]["fit_total"] = summary.fit.seconds;
  return result;
}

}  // namespace photorig::fit
