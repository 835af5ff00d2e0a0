#include "fit/select.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <iomanip>
#include <limits>
#include <memory>
#include <optional>
#include <sstream>
#include <tuple>
#include <utility>

#include "core/capture_set.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/progress.h"
#include "core/timer.h"
#include "fit/extended_models.h"
#include "fit/parallel.h"
#include "fit/residual_fit.h"

namespace photorig::fit {
namespace {

using Clock = std::chrono::steady_clock;
using core::Since;  // core/timer.h

// multi-phong+srf's lobes while it is screened, before its own choice of k (SelectModel): the
// smallest k that differs from phong+srf.
constexpr int kProvisionalMultiLobes = 2;

// d(linear)/d(code) of the sRGB decode at code value e in [0, 1].
double SrgbDecodeSlope(double e) {
  return e <= 0.04045 ? 1.0 / 12.92 : 2.4 / 1.055 * std::pow((e + 0.055) / 1.055, 1.4);
}
double SrgbEncode(double v) {
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
}

// Noise floor from the dark-frame variance (stored units) plus quantisation, over the unsaturated
// samples of `lights`: relative MSE Σσ²/ΣI² and the RMSE in 8-bit sRGB codes it causes (σ mapped
// through the slope of the sRGB encode at each sample's value).
void DarkFloor(const FitInputs& in, const std::vector<int>& lights, const SelectOptions& o, double* rel_mse,
               double* rmse8) {
  const double step = o.bits_per_sample >= 32 ? 0.0 : (o.bits_per_sample <= 8 ? 1.0 / 255.0 : 1.0 / 65535.0);
  const bool srgb = o.bits_per_sample <= 8 && o.srgb;
  double noise = 0, signal = 0, noise8 = 0;
  int64_t count = 0;
  for (int k : lights)
    for (int64_t p = int64_t(in.row_begin) * in.width; p < int64_t(in.row_end) * in.width; ++p) {
      if (!in.mask[p]) continue;
      float s[3];
      for (int c = 0; c < 3; ++c) s[c] = in.Stored(k, p, c);
      if (in.validity.Saturated(s)) continue;
      for (int c = 0; c < 3; ++c) {
        const double slope = srgb ? SrgbDecodeSlope(SrgbEncode(s[c])) : 1.0;
        const double var = std::max(0.0, o.dark_variance[c]) + (slope * step) * (slope * step) / 12.0;
        const double g = in.gain[k][c];
        const double value = std::clamp(g * s[c], 0.0, 1.0);
        const double enc = value <= 0.0031308 ? 12.92 : 1.055 / 2.4 * std::pow(value, 1.0 / 2.4 - 1.0);
        noise += g * g * var;
        signal += g * s[c] * g * s[c];
        noise8 += 255.0 * 255.0 * enc * enc * g * g * var;
        ++count;
      }
    }
  *rel_mse = signal > 0 ? noise / signal : 0.0;
  *rmse8 = count > 0 ? std::sqrt(noise8 / double(count)) : 0.0;
}

// Relative MSE of quantisation noise alone over the unsaturated samples of `lights` (DarkFloor
// without dark frames).
double QuantisationFloor(const FitInputs& in, const std::vector<int>& lights, const SelectOptions& o) {
  SelectOptions quant = o;
  quant.dark_variance = {0, 0, 0};
  double rel = 0, rmse8 = 0;
  DarkFloor(in, lights, quant, &rel, &rmse8);
  return rel;
}

// Fold of each fitted light: k-means (deterministic farthest-point start, 20 rounds) on the
// lights' (x, y) direction at the mask's centre row, or interleaved.
std::vector<int> AssignFolds(const FitInputs& in, const std::vector<int>& lights, int folds,
                             SelectOptions::FoldMode mode) {
  const int n = int(lights.size());
  std::vector<int> fold(n);
  if (mode == SelectOptions::FoldMode::kInterleaved || folds >= n) {
    for (int i = 0; i < n; ++i) fold[i] = i % folds;
    return fold;
  }
  const int64_t p = int64_t((in.row_begin + in.row_end) / 2) * in.width + in.width / 2;
  std::vector<Eigen::Vector2d> xy(n);
  for (int i = 0; i < n; ++i) {
    float l[3];
    in.LightAt(lights[i], p, l);
    xy[i] = Eigen::Vector2d(l[0], l[1]);
  }
  std::vector<Eigen::Vector2d> centre;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& q : xy) mean += q / n;
  std::vector<double> dist(n);
  for (int i = 0; i < n; ++i) dist[i] = (xy[i] - mean).squaredNorm();
  for (int c = 0; c < folds; ++c) {
    const int far = int(std::max_element(dist.begin(), dist.end()) - dist.begin());
    centre.push_back(xy[far]);
    for (int i = 0; i < n; ++i) dist[i] = std::min(c == 0 ? 1e300 : dist[i], (xy[i] - xy[far]).squaredNorm());
  }
  for (int round = 0; round < 20; ++round) {
    for (int i = 0; i < n; ++i) {
      int best = 0;
      for (int c = 1; c < folds; ++c)
        if ((xy[i] - centre[c]).squaredNorm() < (xy[i] - centre[best]).squaredNorm()) best = c;
      fold[i] = best;
    }
    for (int c = 0; c < folds; ++c) {
      Eigen::Vector2d sum = Eigen::Vector2d::Zero();
      int count = 0;
      for (int i = 0; i < n; ++i)
        if (fold[i] == c) sum += xy[i], ++count;
      if (count > 0) centre[c] = sum / count;
    }
  }
  return fold;
}

double Error(const ErrorStats& e, SelectOptions::Metric m) { return MetricOf(e, m); }

}  // namespace

const char* MetricName(SelectOptions::Metric metric) {
  switch (metric) {
    case SelectOptions::Metric::kRelMse:
      return "rel_mse";
    case SelectOptions::Metric::kRmse8:
      return "rmse_srgb8";
    case SelectOptions::Metric::kRmseCode:
      return "rmse_code8";
  }
  return "?";
}

double MetricOf(const ErrorStats& e, SelectOptions::Metric metric) {
  switch (metric) {
    case SelectOptions::Metric::kRelMse:
      return e.RelMse();
    case SelectOptions::Metric::kRmse8:
      return e.Rmse8();
    case SelectOptions::Metric::kRmseCode:
      return e.RmseCode();
  }
  return e.RelMse();
}

DarkNoise EstimateDarkNoise(const core::Dataset& dataset, const std::vector<uint8_t>& mask) {
  DarkNoise out;
  if (dataset.format != core::DatasetFormat::kCaptureSet) return out;
  const core::CaptureSet set = core::ReadCaptureSet(dataset.descriptor);
  std::vector<std::string> names;
  std::vector<core::Image> frames;
  core::ReadOptions ro = dataset.read;
  ro.channels = 3;
  for (const core::CaptureFrame& f : set.frames) {
    if (set.states[f.state].kind != core::StateKind::kDark) continue;
    const auto path = dataset.root / f.file;
    if (!std::filesystem::is_regular_file(path)) continue;
    core::Image img = core::ReadImage(path, ro);
    if (img.width() != dataset.info.width || img.height() != dataset.info.height) continue;
    frames.push_back(std::move(img));
    names.push_back(set.states[f.state].name);
  }
  if (frames.empty()) return out;
  const int w = frames[0].width(), h = frames[0].height();
  const bool use_mask = mask.size() == std::size_t(w) * h;
  std::array<double, 3> sum = {0, 0, 0}, sum2 = {0, 0, 0};
  int64_t n = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      if (use_mask && !mask[std::size_t(y) * w + x]) continue;
      for (int c = 0; c < 3; ++c) {
        if (frames.size() >= 2) {
          for (std::size_t i = 0; i + 1 < frames.size(); ++i) {
            const double d = frames[i + 1].at(x, y, c) - frames[i].at(x, y, c);
            sum2[c] += d * d / 2.0;
          }
        } else {
          sum[c] += frames[0].at(x, y, c);
          sum2[c] += double(frames[0].at(x, y, c)) * frames[0].at(x, y, c);
        }
      }
      ++n;
    }
  if (n == 0) return out;
  const double pairs = frames.size() >= 2 ? double(frames.size() - 1) : 1.0;
  for (int c = 0; c < 3; ++c) {
    out.variance[c] =
        frames.size() >= 2 ? sum2[c] / (double(n) * pairs) : std::max(0.0, sum2[c] / n - (sum[c] / n) * (sum[c] / n));
  }
  out.found = true;
  out.frames = int(frames.size());
  std::ostringstream s;
  s << frames.size() << " dark frame" << (frames.size() > 1 ? "s" : "") << " (";
  for (std::size_t i = 0; i < names.size(); ++i) s << (i ? ", " : "") << names[i];
  s << "): " << (frames.size() >= 2 ? "temporal variance of consecutive differences" : "spatial variance (upper bound)")
    << ", sigma " << std::sqrt(out.variance[1]) * 255.0 << "/255 (green)";
  out.source = s.str();
  return out;
}

bool SelectOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (folds < 0 || folds == 1) return fail("folds = " + std::to_string(folds) + ": expected 0 (automatic) or >= 2");
  if (max_pixels < 100) return fail("max_pixels = " + std::to_string(max_pixels) + ": expected >= 100");
  if (!(tolerance >= 0 && tolerance <= 1)) return fail("tolerance must be in [0, 1]");
  if (threads < 0) return fail("threads must be >= 0");
  if (min_extra_lights < 0) return fail("min_extra_lights must be >= 0");
  if (!(reject_factor == 0 || reject_factor >= 1))
    return fail("reject_factor = " + std::to_string(reject_factor) + ": expected 0 (never) or >= 1");
  if (reject_after_folds < 0) return fail("reject_after_folds must be >= 0");
  if (fold_ward_iterations < 1) return fail("fold_ward_iterations must be >= 1");
  if (fold_lobe_sample_pixels < 0) return fail("fold_lobe_sample_pixels must be >= 0 (0 = as given)");
  if (fold_lobe_iterations < 0) return fail("fold_lobe_iterations must be >= 0 (0 = as given)");
  if (max_samples < 0) return fail("max_samples must be >= 0 (0 = max_pixels alone)");
  if (!(blend_min_gain >= 0 && blend_min_gain < 1)) return fail("blend_min_gain must be in [0, 1)");
  if (blend_pool < 2 || blend_pool > 6) return fail("blend_pool = " + std::to_string(blend_pool) + ": expected 2 to 6");
  if (blend_shortlist < 1) return fail("blend_shortlist = " + std::to_string(blend_shortlist) + ": expected >= 1");
  if (correction_stride < 1)
    return fail("correction_stride = " + std::to_string(correction_stride) + ": expected >= 1");
  return true;
}

std::string CandidateName(const CandidateScore& c) {
  if (core::IsBlend(c.kind) && !c.parts.empty()) {
    std::ostringstream s;
    s << "blend (";
    for (std::size_t k = 0; k < c.parts.size(); ++k)
      s << (k ? " + " : "") << std::fixed << std::setprecision(2) << c.parts[k].weight << " "
        << ModelName(c.parts[k].model) << (c.parts[k].lobe_fit.empty() ? "" : " " + c.parts[k].lobe_fit);
    s << ")";
    return s.str();
  }
  return ModelName(c.kind) + (c.lobe_fit.empty() ? std::string() : " (" + c.lobe_fit + " lobe)");
}

std::string SelectSummary::BriefReport() const {
  if (!run) return "model selection: not run";
  std::ostringstream s;
  const bool rmse = metric != "rel_mse";
  s << "model selection: " << folds << "-fold cross-validation over " << fit_lights << " fitted lights, " << pixels
    << " pixels, " << std::setprecision(3) << seconds << " s; criterion " << metric << ", rule " << rule
    << "; noise floor " << (rmse ? noise_floor : 100.0 * noise_floor) << (rmse ? " codes" : "%") << " ("
    << noise_floor_source << ")\n";
  s << "  model                             CV rel MSE    CV RMSE  ±SE   ±SE(diff)  B/px   (RMSE: " << metric
    << (aggregate == "geometric" ? ", the geometric mean of the folds'" : ", pooled over the folds")
    << (cv_correction == "burman" ? "; folds Burman-corrected" : "") << ")\n";
  const double scale = rmse ? 1.0 : 100.0;
  for (const auto& c : scores) {
    if (!c.eligible) {
      s << "  " << std::left << std::setw(32) << CandidateName(c) << std::right << " (not scored: " << c.dropped_reason
        << ")\n";
      continue;
    }
    const bool is_chosen = c.kind == chosen && c.lobe_fit == chosen_lobe_fit;
    s << (is_chosen ? "* " : (c.acceptable ? "~ " : "  ")) << std::left << std::setw(32) << CandidateName(c)
      << std::right << std::setw(10) << std::setprecision(4) << 100.0 * c.cv.RelMse() << "%" << std::setw(11)
      << std::setprecision(4) << (rmse ? c.cv_error : c.cv.Rmse8()) << std::setw(7) << std::setprecision(2)
      << scale * c.cv_se << std::setw(10) << std::setprecision(2) << scale * c.diff_se << std::setw(7)
      << c.bytes_per_pixel;
    if (c.rejected) s << "  (" << c.dropped_reason << ")";
    s << "\n";
  }
  s << "  (±SE: standard error over folds of the " << (rmse ? metric : std::string("rel MSE, in %"))
    << "; ±SE(diff): of the fold-by-fold difference to the best)\n";
  if (!lobe_fit_why.empty()) s << "  (lobe fit: " << lobe_fit_why << ")\n";
  s << "chosen: " << ModelName(chosen)
    << (chosen_lobe_fit.empty() ? std::string() : " with the " + chosen_lobe_fit + " lobe fit") << " — " << why;
  return s.str();
}

nlohmann::json SelectSummary::ToJson() const {
  nlohmann::json j;
  j["chosen"] = ModelName(chosen);
  j["chosen_lobe_fit"] = chosen_lobe_fit.empty() ? "given" : chosen_lobe_fit;
  j["why"] = why;
  j["folds"] = folds;
  j["pixels"] = pixels;
  j["fit_lights"] = fit_lights;
  j["metric"] = metric;
  j["rule"] = rule;
  j["aggregate"] = aggregate;
  j["cv_correction"] = cv_correction;
  j["best_cv"] = best_cv;
  j["best_se"] = best_se;
  j["threshold"] = threshold;
  j["noise_floor"] = noise_floor;
  j["noise_floor_source"] = noise_floor_source;
  j["seconds"] = seconds;
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [stage, s] : stage_seconds) stages[stage] = s;
  j["stage_seconds"] = stages;
  j["rejected"] = rejected;
  if (multi_lobes > 0) j["multi_lobes"] = {{"lobes", multi_lobes}, {"why", multi_why}};
  if (!lobe_fit_why.empty()) j["lobe_fit_choice"] = lobe_fit_why;
  if (!blend_parts.empty()) j["blend"] = {{"parts", core::BlendPartsJson(blend_parts)}, {"why", blend_why}};
  nlohmann::json c = nlohmann::json::array();
  for (const auto& e : scores) {
    nlohmann::json fold_errors = nlohmann::json::array();
    for (double f : e.fold_errors)
      fold_errors.push_back(std::isfinite(f) ? nlohmann::json(f) : nlohmann::json(nullptr));
    c.push_back({{"model", ModelName(e.kind)},
                 {"lobe_fit", e.lobe_fit.empty() ? "given" : e.lobe_fit},
                 {"name", CandidateName(e)},
                 {"chosen", e.kind == chosen && e.lobe_fit == chosen_lobe_fit},
                 {"cv_error", e.cv_error},
                 {"cv_se", e.cv_se},
                 {"diff_se", e.diff_se},
                 {"fold_errors", fold_errors},
                 {"dropped_reason", e.dropped_reason},
                 {"cv", e.cv.ToJson()},
                 {"bytes_per_pixel", e.bytes_per_pixel},
                 {"acceptable", e.acceptable},
                 {"eligible", e.eligible},
                 {"seconds", e.seconds},
                 {"folds_scored", e.folds_scored},
                 {"rejected", e.rejected}});
    if (!e.parts.empty()) c.back()["parts"] = core::BlendPartsJson(e.parts);
    if (!e.fold_corrections.empty()) {
      nlohmann::json corrections = nlohmann::json::array();
      for (double d : e.fold_corrections)
        corrections.push_back(std::isfinite(d) ? nlohmann::json(d) : nlohmann::json(nullptr));
      c.back()["fold_corrections"] = corrections;
    }
  }
  j["candidates"] = c;
  return j;
}

namespace {

// --- the stages of SelectModel -----------------------------------------------------------------

// Every stride-th masked pixel of `inputs`, at most max_pixels of them, gathered into a
// compact frame of kSubsampleWidth columns (in the masked pixels' row-major order; the last
// row's tail unmasked) with its own stack: every fold fit, material and scoring pass of the
// selection then touches the subsample only, not the whole frame (on diligent_ball, 3948 of
// 313344 pixels). Per-pixel models see the same pixels in the same order, so every score is
// the one the subsample would give in place.
constexpr int kSubsampleWidth = 32;
struct Subsample {
  core::ImageStack stack;
  FitInputs in;
};
std::unique_ptr<Subsample> SubsamplePixels(const FitInputs& inputs, int max_pixels) {
  const int64_t stride = std::max<int64_t>(1, (inputs.mask_pixels + max_pixels - 1) / max_pixels);
  std::vector<int64_t> kept;
  int64_t seen = 0;
  for (int64_t p = int64_t(inputs.row_begin) * inputs.width; p < int64_t(inputs.row_end) * inputs.width; ++p)
    if (inputs.mask[p] && seen++ % stride == 0) kept.push_back(p);
  const int n = int(kept.size());
  const int w = std::max(1, std::min(kSubsampleWidth, n)), h = std::max(1, (n + w - 1) / w);
  auto out = std::make_unique<Subsample>();
  out->stack = core::ImageStack(inputs.count(), w, h, 3, inputs.stack->storage());
  const bool u16 = inputs.stack->storage() == core::StackStorage::kUInt16;
  const std::size_t ppi = inputs.stack->pixels_per_image(), sub_ppi = out->stack.pixels_per_image();
  const int64_t row_off = int64_t(inputs.stack_row0) * inputs.width;
  for (int k = 0; k < inputs.count(); ++k)
    for (int i = 0; i < n; ++i) {
      const std::size_t from = (std::size_t(k) * ppi + std::size_t(kept[i] - row_off)) * 3;
      const std::size_t to = (std::size_t(k) * sub_ppi + std::size_t(i)) * 3;
      for (int c = 0; c < 3; ++c)
        if (u16)
          out->stack.U16(0).data()[to + c] = inputs.stack->U16(0).data()[from + c];
        else
          out->stack.F32(0).data()[to + c] = inputs.stack->F32(0).data()[from + c];
    }
  FitInputs& sub = out->in;
  sub = inputs;
  sub.stack = &out->stack;
  sub.stack_row0 = 0;
  sub.width = w, sub.height = h;
  sub.row_begin = 0, sub.row_end = h;
  sub.mask_pixels = n;
  sub.mask.assign(std::size_t(w) * h, 0);
  auto gather3 = [&](const std::vector<float>& from) {
    if (from.empty()) return from;
    std::vector<float> to(std::size_t(w) * h * 3, 0.0f);
    for (int i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) to[3 * std::size_t(i) + a] = from[3 * std::size_t(kept[i]) + a];
    return to;
  };
  sub.views = gather3(inputs.views);
  sub.points_mm = gather3(inputs.points_mm);
  sub.normals = gather3(inputs.normals);
  sub.camera.reset();  // the compact frame's pixels are not the camera's (the views are gathered)
  for (int i = 0; i < n; ++i) sub.mask[i] = 1;
  return out;
}

// The candidates: a model, and for the one-lobe models under the automatic lobe fit, one per lobe
// fit. Eligible when every training fold holds M + min_extra_lights lights.
std::vector<CandidateScore> MakeCandidates(const std::vector<ModelKind>& models, bool both_lobe_fits, int min_train,
                                           int folds, const SelectOptions& options) {
  std::vector<CandidateScore> scores;
  for (ModelKind k : models) {
    const bool two = both_lobe_fits && UsesLobe(k) && !IsExtendedModel(k);
    for (const char* fit : {"paper", "pooled"}) {
      scores.push_back({});
      CandidateScore& sc = scores.back();
      sc.kind = k;
      sc.lobe_fit = two ? fit : "";
      sc.bytes_per_pixel = BytesPerPixel(k);
      sc.per_fold.assign(folds, ErrorStats());
      sc.eligible = LinearTerms(k) + options.min_extra_lights <= min_train;
      if (!sc.eligible)
        sc.dropped_reason = std::to_string(LinearTerms(k)) + " terms per pixel need " +
                            std::to_string(LinearTerms(k) + options.min_extra_lights) +
                            " lights in every training fold, the smallest has " + std::to_string(min_train);
      if (!two) break;
    }
  }
  return scores;
}

// Training and validation lights of each fold.
struct Folds {
  int count = 0;
  std::vector<std::vector<int>> train, val;
  int min_train = 0;  // lights in the smallest training set
};
Folds MakeFolds(const FitInputs& in, const std::vector<int>& lights, int count, SelectOptions::FoldMode mode) {
  Folds out;
  out.count = count;
  const std::vector<int> fold_of = AssignFolds(in, lights, count, mode);
  out.train.resize(count), out.val.resize(count);
  for (int f = 0; f < count; ++f)
    for (std::size_t i = 0; i < lights.size(); ++i) (fold_of[i] == f ? out.val[f] : out.train[f]).push_back(lights[i]);
  out.min_train = int(lights.size());
  for (int f = 0; f < count; ++f) out.min_train = std::min<int>(out.min_train, int(out.train[f].size()));
  return out;
}

// The global lobe of each fold for each lobe fit (m = 0 paper, 1 pooled), shared by the lobe models.
struct FoldLobes {
  std::vector<BlinnPhongParams> params[2];
  std::vector<double> seconds[2];
  int given = 0;  // the index of the given (resolved) lobe fit
  int Index(const CandidateScore& c) const { return c.lobe_fit == "paper" ? 0 : (c.lobe_fit == "pooled" ? 1 : given); }
};
// The folds' lobe fits are independent: they run in parallel, one fit per thread.
FoldLobes FitFoldLobes(const FitInputs& sub, const Folds& folds, const LobeFitOptions& lobe, bool both, bool any_lobe,
                       int threads) {
  FoldLobes out;
  out.given = ResolveLobeMode(lobe.mode, sub.flat_normals) == LobeFitOptions::Mode::kPooled ? 1 : 0;
  const LobeFitOptions::Mode modes[2] = {LobeFitOptions::Mode::kPaper, LobeFitOptions::Mode::kPooled};
  std::vector<std::pair<int, int>> jobs;  // (lobe fit, fold)
  for (int m = 0; m < 2; ++m) {
    out.params[m].assign(folds.count, BlinnPhongParams());
    out.seconds[m].assign(folds.count, 0.0);
    if (!any_lobe || (!both && m != out.given)) continue;
    for (int f = 0; f < folds.count; ++f)
      if (!folds.train[f].empty() && !folds.val[f].empty()) jobs.emplace_back(m, f);
  }
  const int workers = std::min<int>(ResolveThreads(threads), std::max<int>(1, int(jobs.size())));
  ParallelFor(int(jobs.size()), workers, [&](int j, int) {
    const auto [m, f] = jobs[j];
    LobeFitOptions lo = lobe;
    lo.mode = modes[m];
    lo.threads = std::max(1, lobe.threads / workers);
    const auto t = Clock::now();
    out.params[m][f] = FitLobe(sub, folds.train[f], lo).params;
    out.seconds[m][f] = Since(t);
  });
  return out;
}

// Out-of-fold predictions of the candidates on the subsample, for the blend: for candidate c,
// pred[c][(slot(light) * pixels.size() + j) * 3 + colour], slot = the light's index in the
// fitted lights.
struct OutOfFold {
  // The subsample's ScoredPixels with their measured samples: every score of the selection is
  // made through it.
  std::unique_ptr<const MeasuredSamples> measured;
  const std::vector<int64_t>& pixels() const { return measured->pixels(); }
  std::vector<int> slot;                 // dataset light -> index among the fitted lights, or -1
  std::vector<int> lights;               // the fitted lights
  std::vector<std::vector<float>> pred;  // per candidate (empty: not stored)
  const float* At(int c, int light, std::size_t j) const {
    return &pred[c][(std::size_t(slot[light]) * pixels().size() + j) * 3];
  }
};

// Candidate `sc` fitted on `train`, with the global lobe `fl` (its lobe fit's) and `given` (the
// given lobe fit's: the extended models' start).
core::Material FitCandidate(const FitInputs& sub, const std::vector<int>& train, const BlinnPhongParams& fl,
                            const BlinnPhongParams& given, const CandidateScore& sc, ExtendedFitOptions eo,
                            const LinearFitOptions& linear) {
  core::Material mat = NewMaterial(sc.kind, sub);
  if (UsesLobe(sc.kind)) mat.params.update(fl.ToJson());
  if (IsExtendedModel(sc.kind)) {
    eo.phong_start = &given;
    FitExtendedModel(sub, train, eo, &mat);
  } else if (IsResidualModel(sc.kind)) {
    FitResidual(sub, train, &fl, linear, &mat);
  } else if (LinearTerms(sc.kind) > 0) {
    FitLinear(sub, train, &fl, linear, &mat);
  }
  return mat;
}

// SelectOptions::cv_correction: each fold fit is also scored on every fitted light, on these
// samples, into out[f].
struct FoldOnAll {
  const MeasuredSamples* measured = nullptr;
  const std::vector<int>* lights = nullptr;
  std::vector<ErrorStats>* out = nullptr;
  std::vector<double>* seconds = nullptr;  // of that scoring, per fold
};

// Fits candidate `sc` on fold f's training lights and scores it on its validation lights (as
// ScoreLights would); with `store`, keeps its predictions there; with `all`, scores it on all
// the fitted lights too.
ErrorStats ScoreFold(const FitInputs& sub, const Folds& folds, int f, const FoldLobes& lobes, const CandidateScore& sc,
                     const ExtendedFitOptions& eo, const LinearFitOptions& linear, int threads, const OutOfFold& oof,
                     float* store, const FoldOnAll* all = nullptr) {
  const core::Material mat =
      FitCandidate(sub, folds.train[f], lobes.params[lobes.Index(sc)][f], lobes.params[lobes.given][f], sc, eo, linear);
  const Reconstructor recon(mat);
  if (all) {
    const auto t = Clock::now();
    (*all->out)[f] = Combine(ScoreLights(recon, sub, *all->measured, *all->lights, threads));
    (*all->seconds)[f] = Since(t);
  }
  return Combine(ScoreLights(recon, sub, *oof.measured, folds.val[f], threads, store, &oof.slot));
}

// The metric of `e` in its squared scale (SelectOptions::cv_correction): the MSE of the codes
// for the RMSE metrics, the relative MSE itself; and back.
double SquaredMetric(const ErrorStats& e, SelectOptions::Metric metric) {
  switch (metric) {
    case SelectOptions::Metric::kRelMse:
      return e.RelMse();
    case SelectOptions::Metric::kRmse8:
      return e.samples > 0 ? e.sse8 / double(e.samples) : 0.0;
    case SelectOptions::Metric::kRmseCode:
      return e.samples > 0 ? e.sse_code / double(e.samples) : 0.0;
  }
  return e.RelMse();
}
double FromSquared(double squared, SelectOptions::Metric metric) {
  const double x = std::max(0.0, squared);
  return metric == SelectOptions::Metric::kRelMse ? x : std::sqrt(x);
}

// Fold f's error, with its correction where the candidate has one.
double FoldError(const CandidateScore& c, std::size_t f, SelectOptions::Metric metric) {
  if (c.fold_corrections.empty() || !std::isfinite(c.fold_corrections[f])) return Error(c.per_fold[f], metric);
  return FromSquared(SquaredMetric(c.per_fold[f], metric) + c.fold_corrections[f], metric);
}

// The error pooled over the folds, corrected by the folds' corrections weighted by their share
// of the pooled sum's denominator (samples; Σ I² for the relative MSE).
double PooledError(const CandidateScore& c, SelectOptions::Metric metric) {
  if (c.fold_corrections.empty()) return Error(c.cv, metric);
  const bool rel = metric == SelectOptions::Metric::kRelMse;
  const double total = rel ? c.cv.ssr : double(c.cv.samples);
  double d = 0;
  for (std::size_t f = 0; f < c.per_fold.size() && total > 0; ++f)
    if (c.per_fold[f].samples > 0 && std::isfinite(c.fold_corrections[f]))
      d += (rel ? c.per_fold[f].ssr : double(c.per_fold[f].samples)) / total * c.fold_corrections[f];
  return FromSquared(SquaredMetric(c.cv, metric) + d, metric);
}

// d(metric)/d(radiance) of one sample, squared: the weight of the linearised metric the blend's
// weights minimise (the metric itself, an RMSE of 8-bit codes, is not quadratic in them).
double SampleWeight(const FitInputs& in, int k, int c, float stored, SelectOptions::Metric metric) {
  if (metric == SelectOptions::Metric::kRelMse) return 1.0;
  auto encode_slope = [](double x) {  // d(255 · sRGB encode)/dx on [0, 1]; 0 where clamped
    if (!(x < 1.0)) return 0.0;
    return x <= 0.0031308 ? 255.0 * 12.92 : 255.0 * 1.055 / 2.4 * std::pow(x, 1.0 / 2.4 - 1.0);
  };
  const double g = in.gain[k][c];
  if (!(g > 0)) return 0.0;
  double slope = 0;
  if (metric == SelectOptions::Metric::kRmse8)
    slope = encode_slope(stored * g);
  else
    slope = in.stored_srgb ? encode_slope(stored) / g : (stored < 1.0 ? 255.0 / g : 0.0);
  return slope * slope;
}

// The blend's pool: the candidates scored on every fold, best first, one per model (its best
// lobe fit: two lobe fits of one model differ little, and a blend gains from parts whose errors
// differ), at most blend_pool of them.
std::vector<int> BlendPool(const Folds& folds, const std::vector<CandidateScore>& scores, const OutOfFold& oof,
                           const SelectOptions& options) {
  int usable = 0;
  for (int f = 0; f < folds.count; ++f) usable += !folds.train[f].empty() && !folds.val[f].empty();
  std::vector<int> pool;
  for (std::size_t c = 0; c < scores.size(); ++c)
    if (scores[c].eligible && !scores[c].rejected && scores[c].folds_scored == usable && !oof.pred[c].empty())
      pool.push_back(int(c));
  std::stable_sort(pool.begin(), pool.end(), [&](int a, int b) { return scores[a].cv_error < scores[b].cv_error; });
  std::vector<int> distinct;
  for (int c : pool)
    if (std::none_of(distinct.begin(), distinct.end(), [&](int d) { return scores[d].kind == scores[c].kind; }))
      distinct.push_back(c);
  if (int(distinct.size()) > options.blend_pool) distinct.resize(options.blend_pool);
  return distinct;
}

// Per fold, the Gram matrix of the pool's out-of-fold residuals, each sample weighted by the
// linearised metric (SampleWeight); saturated samples are left out.
std::vector<Eigen::MatrixXd> FoldGrams(const FitInputs& sub, const Folds& folds, const OutOfFold& oof,
                                       const std::vector<int>& pool, const SelectOptions& options) {
  const int P = int(pool.size());
  const std::size_t n = oof.pixels().size();
  std::vector<Eigen::MatrixXd> gram(folds.count, Eigen::MatrixXd::Zero(P, P));
  ParallelFor(folds.count, options.threads, [&](int f, int) {
    Eigen::VectorXd e(P);
    for (int k : folds.val[f])
      for (std::size_t j = 0; j < n; ++j) {
        const int64_t p = oof.pixels()[j];
        float s[3];
        sub.StoredRgb(k, p, s);
        if (sub.validity.Saturated(s)) continue;
        for (int c = 0; c < 3; ++c) {
          const double w = SampleWeight(sub, k, c, s[c], options.metric);
          if (!(w > 0)) continue;
          const double meas = double(s[c]) * sub.gain[k][c];
          for (int q = 0; q < P; ++q) e[q] = oof.At(pool[q], k, j)[c] - meas;
          gram[f].noalias() += w * e * e.transpose();
        }
      }
  });
  return gram;
}

// Weights w >= 0, Σ w = 1 of subset `members` (indices into the pool) minimising wᵀ g w; false
// when the unconstrained minimiser has a negative weight.
bool SolveBlendWeights(const Eigen::MatrixXd& g, const std::vector<int>& members, std::vector<double>* w) {
  const int m = int(members.size());
  Eigen::MatrixXd a(m, m);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) a(i, j) = g(members[i], members[j]);
  a.diagonal().array() += 1e-9 * a.trace() / m + 1e-300;
  const Eigen::VectorXd x = a.ldlt().solve(Eigen::VectorXd::Ones(m));
  const double sum = x.sum();
  if (!(std::abs(sum) > 0) || !x.allFinite()) return false;
  w->assign(m, 0.0);
  for (int i = 0; i < m; ++i) {
    (*w)[i] = x[i] / sum;
    if ((*w)[i] < 0) return false;
  }
  return true;
}

// The blend candidate (SelectOptions::blend): from the best `blend_pool` candidates scored on
// every fold, every subset of 2 or 3 (and of 1 with force_blend) gets weights w >= 0, Σ w = 1
// minimising the linearised metric Σ ω (Σ_k w_k e_k)² of their out-of-fold residuals e_k; the
// weights applied to fold f are fitted on the other folds only, so the blend's score is
// cross-validated like every other candidate's. Subsets are ranked by that linearised metric
// (from per-fold Gram matrices, no pass over the samples); the best subset is the candidate, its
// weights refitted on every fold, and its CV error is the metric itself on the samples.
// nullopt when no subset has valid weights.
std::optional<CandidateScore> BuildBlend(const FitInputs& sub, const Folds& folds,
                                         const std::vector<CandidateScore>& scores, const OutOfFold& oof,
                                         const SelectOptions& options, std::string* why) {
  const auto start = Clock::now();
  const std::vector<int> pool = BlendPool(folds, scores, oof, options);
  const int P = int(pool.size());
  if (P < (options.force_blend ? 1 : 2)) {
    *why = "fewer than two candidates scored on every fold: no blend";
    return std::nullopt;
  }
  const std::size_t n = oof.pixels().size();
  const std::vector<Eigen::MatrixXd> gram = FoldGrams(sub, folds, oof, pool, options);
  Eigen::MatrixXd total = Eigen::MatrixXd::Zero(P, P);
  for (const auto& g : gram) total += g;
  std::vector<std::vector<int>> subsets;
  for (int a = 0; a < P; ++a) {
    if (options.force_blend) subsets.push_back({a});
    for (int b = a + 1; b < P; ++b) {
      subsets.push_back({a, b});
      for (int c = b + 1; c < P && core::kMaxBlendParts >= 3; ++c) subsets.push_back({a, b, c});
    }
  }
  // Every subset with valid weights and its linearised error wᵀ G w per fold, which the Gram
  // matrices give without a pass over the samples.
  struct Subset {
    std::vector<int> members;
    std::vector<double> w_all;                // fitted on every fold
    std::vector<std::vector<double>> w_fold;  // fold f: fitted without fold f
    std::vector<double> lin;                  // fold f's linearised error with w_fold[f]
  };
  std::vector<Subset> tried;
  for (const auto& members : subsets) {
    Subset t{members, {}, std::vector<std::vector<double>>(folds.count), std::vector<double>(folds.count, 0.0)};
    if (!SolveBlendWeights(total, members, &t.w_all)) continue;
    for (int f = 0; f < folds.count; ++f) {
      if (folds.train[f].empty() || folds.val[f].empty()) continue;
      if (!SolveBlendWeights(total - gram[f], members, &t.w_fold[f]))
        t.w_fold[f] = t.w_all;  // (rare) the other folds alone give no valid weights
      for (std::size_t i = 0; i < members.size(); ++i)
        for (std::size_t j = 0; j < members.size(); ++j)
          t.lin[f] += t.w_fold[f][i] * t.w_fold[f][j] * gram[f](members[i], members[j]);
    }
    tried.push_back(std::move(t));
  }
  if (tried.empty()) {
    *why = "no sum of the best " + std::to_string(P) + " candidates has non-negative weights: no blend";
    return std::nullopt;
  }
  const std::size_t valid_subsets = tried.size();
  // The linearised metric only shortlists: it weighs a dark pixel's error by the slope of the
  // sRGB encoding there, which overstates large errors in the shadows, and its ranking is not the
  // metric's (on diligent_ball it preferred a blend 2 % worse in CV). The shortlist is scored on
  // the samples, fold by fold.
  auto lin_without = [&](const Subset& t, int f) {
    double e = 0;
    for (int g = 0; g < folds.count; ++g)
      if (g != f) e += t.lin[g];
    return e;
  };
  std::stable_sort(tried.begin(), tried.end(),
                   [&](const Subset& x, const Subset& y) { return lin_without(x, -1) < lin_without(y, -1); });
  if (int(tried.size()) > options.blend_shortlist) tried.resize(options.blend_shortlist);
  // One task per (subset, fold): its lights are scored in order and combined as Combine would.
  std::vector<std::vector<ErrorStats>> exact(tried.size(), std::vector<ErrorStats>(folds.count));
  ParallelFor(int(tried.size()) * folds.count, options.threads, [&](int task, int) {
    const std::size_t t = std::size_t(task / folds.count);
    const int f = task % folds.count;
    if (folds.train[f].empty() || folds.val[f].empty()) return;
    std::vector<ErrorStats> per(folds.val[f].size());
    for (std::size_t i = 0; i < per.size(); ++i) {
      const int k = folds.val[f][i];
      for (std::size_t j = 0; j < n; ++j) {
        float rgb[3] = {0, 0, 0};
        for (std::size_t q = 0; q < tried[t].members.size(); ++q) {
          const float* pr = oof.At(pool[tried[t].members[q]], k, j);
          for (int c = 0; c < 3; ++c) rgb[c] += float(tried[t].w_fold[f][q]) * pr[c];
        }
        oof.measured->Add(k, j, rgb, &per[i]);
      }
    }
    exact[t][f] = Combine(per);
  });
  std::vector<ErrorStats> pooled(tried.size());
  for (std::size_t t = 0; t < tried.size(); ++t)
    for (int f = 0; f < folds.count; ++f) pooled[t].Add(exact[t][f]);
  // The blend's parts: the subset with the lowest CV error over every fold. Its score must not
  // profit from that choice among many subsets: for each fold f the subset is chosen again on
  // the other folds' errors, and fold f scores that subset (nested selection of the parts).
  auto error_without = [&](std::size_t t, int f) {
    ErrorStats e;
    for (int g = 0; g < folds.count; ++g)
      if (g != f) e.Add(exact[t][g]);
    return MetricOf(e, options.metric);
  };
  std::size_t chosen = 0;
  for (std::size_t t = 1; t < tried.size(); ++t)
    if (MetricOf(pooled[t], options.metric) < MetricOf(pooled[chosen], options.metric)) chosen = t;
  std::optional<CandidateScore> best = CandidateScore();
  best->kind = ModelKind::kBlend;
  best->per_fold.assign(folds.count, ErrorStats());
  int agree = 0;
  for (int f = 0; f < folds.count; ++f) {
    if (folds.train[f].empty() || folds.val[f].empty()) continue;
    std::size_t pick = 0;
    for (std::size_t t = 1; t < tried.size(); ++t)
      if (error_without(t, f) < error_without(pick, f)) pick = t;
    agree += pick == chosen;
    best->per_fold[f] = exact[pick][f];
    best->cv.Add(best->per_fold[f]);
    ++best->folds_scored;
  }
  for (std::size_t q = 0; q < tried[chosen].members.size(); ++q) {
    const CandidateScore& part = scores[pool[tried[chosen].members[q]]];
    best->parts.push_back({part.kind, tried[chosen].w_all[q], part.lobe_fit});
    best->seconds += part.seconds;
  }
  best->bytes_per_pixel = core::BlendBytesPerPixel(best->parts);
  const int valid = int(valid_subsets);
  best->seconds += Since(start);
  std::ostringstream w;
  w << std::setprecision(4) << "stacking of the best " << P << " candidates' out-of-fold predictions: " << valid
    << " of " << subsets.size() << " sums had non-negative weights, the best " << tried.size()
    << " in the linearised metric scored; the best cross-validated one is " << CandidateName(*best)
    << " (chosen again without each fold, to score it: the same parts on " << agree << " of " << best->folds_scored
    << " folds)";
  *why = w.str();
  return best;
}

// Standard error over folds of the per-fold errors (and, with `ref`, of the fold-by-fold
// difference to ref's), over the folds both have scored.
double FoldSe(const CandidateScore& c, const CandidateScore* ref, SelectOptions::Metric metric) {
  std::vector<double> d;
  for (std::size_t f = 0; f < c.per_fold.size(); ++f) {
    if (c.per_fold[f].samples == 0 || (ref && ref->per_fold[f].samples == 0)) continue;
    d.push_back(FoldError(c, f, metric) - (ref ? FoldError(*ref, f, metric) : 0.0));
  }
  if (d.size() < 2) return 0.0;
  double mean = 0, var = 0;
  for (double x : d) mean += x / double(d.size());
  for (double x : d) var += (x - mean) * (x - mean) / double(d.size() - 1);
  return std::sqrt(var / double(d.size()));
}

// The CV error the rule compares (SelectOptions::aggregate): the geometric mean of the folds'
// errors, or the metric pooled over every fold's samples (also where a fold's error is 0).
double CvError(const CandidateScore& c, const SelectOptions& options) {
  const double pooled = PooledError(c, options.metric);
  if (options.aggregate == SelectOptions::Aggregate::kPooled) return pooled;
  double log_sum = 0;
  int n = 0;
  for (std::size_t f = 0; f < c.per_fold.size(); ++f) {
    if (c.per_fold[f].samples == 0) continue;
    const double e = FoldError(c, f, options.metric);
    if (!(e > 0) || !std::isfinite(e)) return pooled;
    log_sum += std::log(e);
    ++n;
  }
  return n > 0 ? std::exp(log_sum / n) : pooled;
}

// Noise floor in the selection's metric and where it came from.
void NoiseFloor(const FitInputs& sub, const std::vector<int>& fit_lights, const SelectOptions& options,
                SelectSummary* out) {
  const bool rmse8 = options.metric != SelectOptions::Metric::kRelMse;
  if (options.dark_variance[0] >= 0) {
    double rel = 0, r8 = 0;
    DarkFloor(sub, fit_lights, options, &rel, &r8);
    out->noise_floor = rmse8 ? r8 : rel;
    out->noise_floor_source =
        options.dark_source + " plus quantisation of " + std::to_string(options.bits_per_sample) + "-bit samples";
    return;
  }
  std::ostringstream src;
  src << "no repeated or dark frames in this dataset: quantisation of " << options.bits_per_sample << "-bit"
      << (options.bits_per_sample <= 8 && options.srgb ? " sRGB" : "") << " samples (a lower bound)";
  out->noise_floor_source = src.str();
  // In sRGB8 codes the quantisation floor is 1/√12 code for 8-bit files (≈ 0 for deeper ones);
  // in relative MSE it is measured over the samples.
  out->noise_floor = rmse8 ? (options.bits_per_sample <= 8 ? 1.0 / std::sqrt(12.0) : 0.0)
                           : QuantisationFloor(sub, fit_lights, options);
}

// The rule: sorts `scores` (scored on every fold by error, then the dropped, then the not scored),
// sets every candidate's cv_error, cv_se, diff_se and `acceptable`, the threshold and the choice.
void Decide(const SelectOptions& options, std::vector<CandidateScore>* scores_io, SelectSummary* out) {
  std::vector<CandidateScore>& scores = *scores_io;
  const SelectOptions::Metric metric = options.metric;
  for (auto& sc : scores) {
    sc.cv_error = CvError(sc, options);
    sc.cv_se = FoldSe(sc, nullptr, metric);
    sc.fold_errors.clear();
    for (std::size_t f = 0; f < sc.per_fold.size(); ++f)
      sc.fold_errors.push_back(sc.per_fold[f].samples > 0 ? FoldError(sc, f, metric)
                                                          : std::numeric_limits<double>::quiet_NaN());
  }
  std::stable_sort(scores.begin(), scores.end(), [](const CandidateScore& a, const CandidateScore& b) {
    if (a.eligible != b.eligible) return a.eligible;
    if (a.rejected != b.rejected) return !a.rejected;
    return a.cv_error < b.cv_error;
  });
  const CandidateScore& best = scores.front();
  for (auto& sc : scores) sc.diff_se = &sc == &best ? 0.0 : FoldSe(sc, &best, metric);
  out->best_cv = best.cv_error;
  out->best_se = best.cv_se;
  out->rule = options.rule == SelectOptions::Rule::kOneSe ? "one_se" : "tolerance";
  out->aggregate = options.aggregate == SelectOptions::Aggregate::kGeometric ? "geometric" : "pooled";
  out->threshold = out->best_cv * (1.0 + options.tolerance);
  const bool floor_decides = options.use_noise_floor && out->noise_floor > out->threshold;
  if (floor_decides) out->threshold = out->noise_floor;
  const CandidateScore* pick = nullptr;
  for (auto& sc : scores) {
    double t = out->threshold;
    if (options.rule == SelectOptions::Rule::kOneSe) t = std::max(t, out->best_cv + sc.diff_se);
    sc.acceptable = sc.eligible && !sc.rejected && sc.cv_error <= t;
    if (sc.eligible && !sc.rejected && !sc.acceptable) sc.dropped_reason = "cross-validated error above the threshold";
    if (sc.acceptable && (!pick || sc.bytes_per_pixel < pick->bytes_per_pixel)) pick = &sc;
  }
  PHOTORIG_CHECK(pick != nullptr);
  for (auto& sc : scores)
    if (sc.acceptable && &sc != pick) sc.dropped_reason = "acceptable, but not the cheapest acceptable";
  out->chosen = pick->kind;
  out->chosen_lobe_fit = pick->lobe_fit;
  std::ostringstream w;
  w << std::setprecision(4);
  const bool rmse = metric != SelectOptions::Metric::kRelMse;
  const std::string unit = metric == SelectOptions::Metric::kRmse8 ? " sRGB8" : " codes";
  auto Pct = [rmse, unit](double e, int digits = 4) {
    std::ostringstream q;
    q << std::setprecision(digits) << (rmse ? e : 100.0 * e) << (rmse ? unit : "%");
    return q.str();
  };
  auto Se = [&](double e) { return Pct(e, 2); };  // standard errors: two significant digits
  const std::string within = options.rule == SelectOptions::Rule::kOneSe
                                 ? "within one standard error (fold by fold) or " +
                                       std::to_string(int(std::lround(100.0 * options.tolerance))) + "%"
                                 : "within " + std::to_string(int(std::lround(100.0 * options.tolerance))) + "%";
  if (pick == &best) {
    w << "lowest cross-validated error (" << Pct(best.cv_error) << " ± " << Se(best.cv_se) << ") and no cheaper model "
      << within << " of it";
    if (scores.size() > 1 && scores[1].eligible && !scores[1].rejected)
      w << " (next: " << CandidateName(scores[1]) << " " << Pct(scores[1].cv_error) << ", "
        << Pct(scores[1].cv_error - best.cv_error, 2) << " ± " << Se(scores[1].diff_se) << " above it, at "
        << scores[1].bytes_per_pixel << " B/px)";
  } else if (floor_decides && pick->cv_error <= out->noise_floor) {
    w << "at the noise floor (" << Pct(pick->cv_error) << " <= " << Pct(out->noise_floor)
      << ") and the cheapest there: " << pick->bytes_per_pixel << " B/px vs " << best.bytes_per_pixel << " for "
      << CandidateName(best);
  } else {
    w << "the cheapest model " << within << " of the best cross-validated error: " << Pct(pick->cv_error) << " at "
      << pick->bytes_per_pixel << " B/px vs " << CandidateName(best) << " " << Pct(best.cv_error) << " at "
      << best.bytes_per_pixel << " B/px (" << Pct(pick->cv_error - best.cv_error, 2) << " ± " << Se(pick->diff_se)
      << " above it)";
  }
  out->why = w.str();
  for (auto& sc : scores)
    if (&sc == pick) sc.dropped_reason.clear();
}

// The lobe and linear options of the fits inside the selection (SelectOptions::fold_lobe_*).
ExtendedFitOptions FoldFitOptions(const SelectOptions& options, const LobeFitOptions& lobe_options,
                                  const LinearFitOptions& linear_options) {
  ExtendedFitOptions eo;
  eo.lobe = lobe_options;
  eo.lobe.threads = std::max(1, eo.lobe.threads);
  if (options.fold_lobe_sample_pixels > 0)
    eo.lobe.sample_pixels = std::min(eo.lobe.sample_pixels, options.fold_lobe_sample_pixels);
  if (options.fold_lobe_iterations > 0)
    eo.lobe.max_iterations = std::min(eo.lobe.max_iterations, options.fold_lobe_iterations);
  eo.linear = linear_options;
  if (eo.linear.threads == 0) eo.linear.threads = options.threads;
  eo.ward = options.ward;
  if (eo.ward.threads == 0) eo.ward.threads = options.threads;
  eo.multi = options.multi;
  eo.threads = options.threads;
  return eo;
}

// SelectModel's scoring of the single candidates: one after another (the paper's model first,
// those with a Ceres lobe per fold last, so that early rejection compares them with complete
// candidates), fold by fold.
class CandidateRun {
 public:
  CandidateRun(const FitInputs& sub, const std::vector<int>& fit_lights, const Folds& folds, const FoldLobes& lobes,
               const SelectOptions& options, const ExtendedFitOptions& eo, std::vector<CandidateScore>* scores,
               OutOfFold* oof, SelectSummary* out)
      : sub_(sub),
        fit_lights_(fit_lights),
        folds_(folds),
        lobes_(lobes),
        options_(options),
        eo_(eo),
        scores_(*scores),
        oof_(*oof),
        out_(*out),
        skipped_(scores->size(), 0) {
    reject_after_ = options.reject_after_folds > 0 ? options.reject_after_folds : std::max(2, (folds.count + 2) / 3);
    lobe_fit_once_ = options.lobe_fit_on_paper_model && scores_.size() >= 2 &&
                     scores_[0].kind == ModelKind::kPhongSrf && scores_[1].kind == ModelKind::kPhongSrf &&
                     scores_[0].eligible && scores_[1].eligible;
    // multi-phong+srf: its number of lobes is chosen once, by its own cross-validation over the
    // fitted lights (as the final fit will), and kept fixed in the folds (k lobe fits per fold
    // instead of the whole choice). That choice costs as much as the rest of its score, so it is
    // made only when the candidate survives its early-rejection check with a provisional k.
    choose_multi_lobes_ = options.multi.lobes == 0;
    if (choose_multi_lobes_) eo_.multi.lobes = kProvisionalMultiLobes;
    if (options.cv_correction == SelectOptions::CvCorrection::kBurman)
      on_all_ = std::make_unique<const MeasuredSamples>(sub_, ScoredPixels(sub_, options.correction_stride));
  }

  // Seconds spent on SelectOptions::cv_correction: the full fits' wall time plus the fold fits'
  // scoring on every light, summed over the threads that ran the folds.
  double correction_seconds() const { return correction_seconds_; }

  // Scores every candidate; the ones skipped (the other lobe fit of the other lobe models) are
  // erased from the scores and the out-of-fold predictions. Returns the seconds spent on
  // multi-phong+srf's choice of k (0 when not made).
  double Run() {
    core::ProgressOptions progress_options;
    progress_options.quiet = !options_.progress;
    core::Progress progress("model selection (" + std::to_string(scores_.size()) + " candidates)",
                            static_cast<int64_t>(scores_.size()), progress_options);
    StartWardWarmStart();
    for (std::size_t ci = 0; ci < scores_.size(); ++ci) {
      if (ci > 0) progress.Advance();
      if (lobe_fit_once_ && ci == 2) DecideLobeFit();
      Score(ci);
    }
    progress.Advance();
    progress.Finish();
    for (std::size_t ci = scores_.size(); ci-- > 0;)
      if (skipped_[ci]) {
        scores_.erase(scores_.begin() + std::ptrdiff_t(ci));
        oof_.pred.erase(oof_.pred.begin() + std::ptrdiff_t(ci));
      }
    return multi_lobes_seconds_;
  }

 private:
  void Score(std::size_t ci) {
    CandidateScore& sc = scores_[ci];
    if (!shared_lobe_fit_.empty() && sc.kind != ModelKind::kPhongSrf && !sc.lobe_fit.empty() &&
        sc.lobe_fit != shared_lobe_fit_) {
      skipped_[ci] = 1;
      return;
    }
    if (!sc.eligible) return;
    float* store = oof_.pred[ci].empty() ? nullptr : oof_.pred[ci].data();
    if (sc.kind == ModelKind::kMultiPhongSrf && choose_multi_lobes_) {
      // Screened with the provisional k on the folds before the first rejection check; a
      // survivor gets its k chosen and is scored again from the first fold.
      RunFolds(ci, eo_, nullptr, reject_after_,
               " (with a provisional " + std::to_string(kProvisionalMultiLobes) + " lobes)");
      if (sc.rejected) return;
      multi_lobes_seconds_ = ChooseMultiLobes();
      sc.seconds += multi_lobes_seconds_;
      sc.per_fold.assign(folds_.count, ErrorStats());
      sc.cv = ErrorStats();
      sc.folds_scored = 0;
    }
    ExtendedFitOptions ceo = eo_;
    WardParams ward_start;
    if (sc.kind == ModelKind::kWardSrf && ward_warm_start_.valid()) {
      double seconds = 0;
      std::tie(ward_start, seconds) = ward_warm_start_.get();
      ceo.ward_start = &ward_start;
      ceo.ward.max_iterations = std::min(options_.ward.max_iterations, options_.fold_ward_iterations);
      sc.seconds += seconds;
    }
    RunFolds(ci, ceo, store, 0, "");
    if (on_all_ && !sc.rejected) Correct(ci, ceo);
  }

  // SelectOptions::cv_correction kBurman: candidate ci fitted on every fitted light as its folds
  // were (options `ceo`), and each fold's correction mse_all(that fit) − mse_all(fold fit), both
  // on every fitted light at on_all_'s pixels (RunFolds scored the fold fits there).
  void Correct(std::size_t ci, const ExtendedFitOptions& ceo) {
    const auto t = Clock::now();
    CandidateScore& sc = scores_[ci];
    const bool lobe = UsesLobe(sc.kind) || IsExtendedModel(sc.kind);
    const BlinnPhongParams none;
    const core::Material mat = FitCandidate(sub_, fit_lights_, lobe ? FullLobe(lobes_.Index(sc)) : none,
                                            lobe ? FullLobe(lobes_.given) : none, sc, ceo, ceo.linear);
    const ErrorStats full = Combine(ScoreLights(Reconstructor(mat), sub_, *on_all_, fit_lights_, options_.threads));
    const double full_mse = SquaredMetric(full, options_.metric);
    sc.fold_corrections.assign(folds_.count, std::numeric_limits<double>::quiet_NaN());
    double seconds = Since(t);
    for (int f = 0; f < folds_.count; ++f) {
      if (sc.per_fold[f].samples == 0 || fold_on_all_[f].samples == 0) continue;
      sc.fold_corrections[f] = full_mse - SquaredMetric(fold_on_all_[f], options_.metric);
      seconds += fold_on_all_seconds_[f];
    }
    sc.seconds += Since(t);
    correction_seconds_ += seconds;
  }

  // The global lobe fitted on every fitted light with lobe fit m (0 paper, 1 pooled), as the folds' (FitFoldLobes).
  const BlinnPhongParams& FullLobe(int m) {
    if (!full_lobe_[m]) {
      LobeFitOptions lo = eo_.lobe;
      lo.mode = m == 0 ? LobeFitOptions::Mode::kPaper : LobeFitOptions::Mode::kPooled;
      full_lobe_[m] = FitLobe(sub_, fit_lights_, lo).params;
    }
    return *full_lobe_[m];
  }

  // ward+srf's warm start (SelectOptions::warm_start): one full Ward fit on all the fitted
  // lights, which each fold refines (fewer, shorter solves). It depends on no other candidate and
  // its solves are serial, so it runs on a thread of its own while the candidates before it are
  // scored (on diligent_ball it was 0.25 s of the selection's wall time, one core idle); the
  // result is the same whenever it runs.
  void StartWardWarmStart() {
    if (!options_.warm_start) return;
    const bool wanted = std::any_of(scores_.begin(), scores_.end(), [](const CandidateScore& c) {
      return c.kind == ModelKind::kWardSrf && c.eligible;
    });
    if (!wanted) return;
    // One thread (--threads 1): deferred, run where ward+srf is scored.
    const auto policy = ResolveThreads(options_.threads) > 1 ? std::launch::async : std::launch::deferred;
    ward_warm_start_ = std::async(policy, [this] {
      const auto t = Clock::now();
      WardFitOptions ward = eo_.ward;
      ward.threads = 1;
      if (ward.mode == LobeFitOptions::Mode::kAuto) ward.mode = eo_.lobe.mode;  // as FitExtendedModel
      const BlinnPhongParams all = FitLobe(sub_, fit_lights_, eo_.lobe).params;
      const WardParams start = FitWard(sub_, fit_lights_, ward, all).params;
      return std::make_pair(start, Since(t));
    });
  }

  // Scores candidate ci fold by fold with `ceo` until `stop_after` folds are scored (0 = every
  // fold), rejecting a costly candidate early against the complete ones before it. The folds are
  // independent: they run in parallel, one fold per thread (the Ceres solves of the lobe models
  // are serial, so this keeps both cores busy where a parallel loop inside a fold did not), in
  // batches that end where a rejection check falls. The checks are then made fold by fold in
  // order, so the scores and decisions are the serial loop's; a fold computed past a rejection
  // is dropped.
  void RunFolds(std::size_t ci, const ExtendedFitOptions& ceo, float* store, int stop_after, const std::string& note) {
    CandidateScore& sc = scores_[ci];
    std::vector<int> todo;
    for (int f = 0; f < folds_.count; ++f)
      if (!folds_.train[f].empty() && !folds_.val[f].empty()) todo.push_back(f);
    const bool checks = IsExtendedModel(sc.kind) && options_.reject_factor > 0;
    const int workers = std::max(1, ResolveThreads(options_.threads));
    ExtendedFitOptions one = ceo;
    one.threads = 1, one.linear.threads = 1, one.lobe.threads = 1, one.ward.threads = 1;
    const ExtendedFitOptions& fold_options = workers > 1 ? one : ceo;
    // SelectOptions::cv_correction: the fold fits scored on every light too (not while screening).
    const bool on_all = on_all_ && stop_after == 0;
    if (on_all) {
      fold_on_all_.assign(folds_.count, ErrorStats());
      fold_on_all_seconds_.assign(folds_.count, 0.0);
    }
    const FoldOnAll on_all_folds{on_all_.get(), &fit_lights_, &fold_on_all_, &fold_on_all_seconds_};
    std::size_t next = 0;
    while (next < todo.size()) {
      const int first_stop = stop_after > 0 ? stop_after : (checks ? reject_after_ : int(todo.size()));
      const std::size_t size = sc.folds_scored < first_stop ? std::size_t(first_stop - sc.folds_scored)
                                                            : std::size_t(checks ? workers : int(todo.size()));
      const std::size_t end = std::min(todo.size(), next + size);
      std::vector<ErrorStats> part(end - next);
      std::vector<double> seconds(end - next, 0.0);
      ParallelFor(int(end - next), workers, [&](int i, int) {
        const auto t = Clock::now();
        part[i] = ScoreFold(sub_, folds_, todo[next + i], lobes_, sc, fold_options, fold_options.linear,
                            workers > 1 ? 1 : options_.threads, oof_, store, on_all ? &on_all_folds : nullptr);
        seconds[i] = Since(t);
      });
      for (std::size_t i = 0; i < part.size(); ++i) {
        const int f = todo[next + i];
        sc.per_fold[f] = part[i];
        sc.cv.Add(sc.per_fold[f]);
        ++sc.folds_scored;
        sc.seconds += seconds[i] +
                      (UsesLobe(sc.kind) || sc.kind == ModelKind::kWardSrf ? lobes_.seconds[lobes_.Index(sc)][f] : 0.0);
        if (checks && sc.folds_scored >= reject_after_ && f + 1 < folds_.count && Reject(ci, f, note)) return;
        if (stop_after > 0 && sc.folds_scored >= stop_after) return;
      }
      next = end;
    }
  }

  // Early rejection of a costly candidate (a Ceres lobe per fold) against the best candidate
  // scored on every fold, over folds [0, f] (pooled errors).
  bool Reject(std::size_t ci, int f, const std::string& note) {
    CandidateScore& sc = scores_[ci];
    double best_partial = std::numeric_limits<double>::infinity();
    for (std::size_t cj = 0; cj < ci; ++cj)
      if (!skipped_[cj] && scores_[cj].eligible && !scores_[cj].rejected)
        best_partial = std::min(best_partial, Partial(scores_[cj], f));
    if (!std::isfinite(best_partial) || Partial(sc, f) <= options_.reject_factor * best_partial) return false;
    sc.rejected = true;
    std::ostringstream r;
    r << "dropped after " << sc.folds_scored << " of " << folds_.count << " folds" << note << ": "
      << std::setprecision(4) << Partial(sc, f) << " > " << options_.reject_factor
      << " x the best complete candidate's " << best_partial << " on them";
    sc.dropped_reason = r.str();
    ++out_.rejected;
    return true;
  }

  double Partial(const CandidateScore& c, int upto) const {
    ErrorStats e;
    for (int f = 0; f <= upto; ++f) e.Add(c.per_fold[f]);
    return Error(e, options_.metric);
  }

  // SelectOptions::lobe_fit_on_paper_model: phong+srf's two candidates (scores_[0, 2)) decide
  // the other lobe models' lobe fit.
  void DecideLobeFit() {
    const double paper = CvError(scores_[0], options_), pooled = CvError(scores_[1], options_);
    shared_lobe_fit_ = pooled < paper ? scores_[1].lobe_fit : scores_[0].lobe_fit;
    std::ostringstream w;
    w << std::setprecision(4) << shared_lobe_fit_ << ", chosen on phong+srf (CV " << scores_[0].lobe_fit << " " << paper
      << ", " << scores_[1].lobe_fit << " " << pooled << "); the other lobe models scored with it only";
    out_.lobe_fit_why = w.str();
  }

  double ChooseMultiLobes() {
    const auto t = Clock::now();
    core::Material mat = NewMaterial(ModelKind::kMultiPhongSrf, sub_);
    ExtendedFitOptions co = eo_;
    co.multi.lobes = 0;
    const ExtendedFitSummary es = FitExtendedModel(sub_, fit_lights_, co, &mat);
    eo_.multi.lobes = std::max(1, es.lobes);
    out_.multi_lobes = eo_.multi.lobes;
    out_.multi_why = es.why;
    return Since(t);
  }

  const FitInputs& sub_;
  const std::vector<int>& fit_lights_;
  const Folds& folds_;
  const FoldLobes& lobes_;
  const SelectOptions& options_;
  ExtendedFitOptions eo_;
  std::vector<CandidateScore>& scores_;
  OutOfFold& oof_;
  SelectSummary& out_;
  std::vector<char> skipped_;
  int reject_after_ = 2;
  bool lobe_fit_once_ = false;
  bool choose_multi_lobes_ = false;
  std::string shared_lobe_fit_;  // decided after phong+srf's two candidates
  double multi_lobes_seconds_ = 0;
  std::future<std::pair<WardParams, double>> ward_warm_start_;  // StartWardWarmStart
  // SelectOptions::cv_correction (null: off): the samples every fit is scored on over all the
  // fitted lights, the current candidate's fold fits' scores there, the full lobes.
  std::unique_ptr<const MeasuredSamples> on_all_;
  std::vector<ErrorStats> fold_on_all_;
  std::vector<double> fold_on_all_seconds_;
  std::optional<BlinnPhongParams> full_lobe_[2];
  double correction_seconds_ = 0;
};

// The blend candidate, appended to `scores` when one can be built: rejected (for auto) unless
// it is clearly below the best single model.
void AddBlend(const FitInputs& sub, const Folds& folds, const OutOfFold& oof, const SelectOptions& options,
              std::vector<CandidateScore>* scores, SelectSummary* out) {
  for (auto& sc : *scores) sc.cv_error = CvError(sc, options);
  auto b = BuildBlend(sub, folds, *scores, oof, options, &out->blend_why);
  if (!b) return;
  out->blend_parts = b->parts;
  // The blend's weights are fitted on the same out-of-fold predictions that score the single
  // models, and a CV gain of a few percent on a few lights did not carry over to held-out
  // lights (docs/model-selection.md, "The blend"): --model auto may choose it only when it is
  // below the best single model by more than twice the fold-by-fold standard error of the
  // difference and by more than blend_min_gain.
  const CandidateScore* single = nullptr;
  for (const auto& sc : *scores)
    if (sc.eligible && !sc.rejected && (!single || sc.cv_error < single->cv_error)) single = &sc;
  b->cv_error = CvError(*b, options);
  const double se = single ? FoldSe(*b, single, options.metric) : 0.0;
  const double gain = std::max(options.tolerance, options.blend_min_gain);
  if (!options.force_blend && single &&
      !(b->cv_error < single->cv_error * (1.0 - gain) && single->cv_error - b->cv_error > 2.0 * se)) {
    std::ostringstream r;
    r << std::setprecision(3) << "not clearly below the best single model: " << single->cv_error - b->cv_error << " ± "
      << se << " below " << CandidateName(*single) << " (needs > 2 SE and > " << 100.0 * gain << "%)";
    b->rejected = true;
    b->dropped_reason = r.str();
  }
  scores->push_back(std::move(*b));
}

// --model blend: the blend is the choice whatever the rule says.
void ForceBlend(int fit_lights, std::vector<CandidateScore>* scores, SelectSummary* out) {
  const auto it =
      std::find_if(scores->begin(), scores->end(), [](const CandidateScore& c) { return core::IsBlend(c.kind); });
  if (it == scores->end())
    throw core::InputError({"", 0, 0, "--model blend"},
                           out->blend_why + " (" + std::to_string(fit_lights) + " fitted lights)");
  out->chosen = ModelKind::kBlend;
  out->chosen_lobe_fit.clear();
  out->why = "--model blend: " + out->blend_why;
  for (auto& sc : *scores) {
    sc.acceptable = sc.acceptable || core::IsBlend(sc.kind);
    if (core::IsBlend(sc.kind))
      sc.dropped_reason.clear();
    else if (sc.eligible && !sc.rejected)
      sc.dropped_reason = "--model blend";
  }
}

}  // namespace

SelectOptions SelectOptionsFor(SelectOptions base, const FitInputs& inputs, const core::Dataset& dataset, int threads) {
  if (base.threads == 0) base.threads = threads;
  base.bits_per_sample = dataset.info.bits_per_sample;
  base.srgb = dataset.read.decode != core::ReadOptions::Decode::kLinear;
  if (base.metric == SelectOptions::Metric::kRmse8 && ScoresInFileCodes(inputs, dataset.info.bits_per_sample))
    base.metric = SelectOptions::Metric::kRmseCode;
  return base;
}

SelectSummary SelectModel(const FitInputs& inputs, const std::vector<int>& fit_lights, const SelectOptions& options,
                          const LobeFitOptions& lobe_options, const LinearFitOptions& linear_options) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "model selection options"}, why);
  const auto start = Clock::now();
  SelectSummary out;
  const int n = int(fit_lights.size());
  if (n < 2) throw core::InputError({"", 0, 0, "--model auto"}, "model selection needs at least 2 fitted lights");
  const int fold_count = std::clamp(options.folds == 0 ? (n <= 16 ? n : 6) : options.folds, 2, n);
  out.folds = fold_count;
  out.fit_lights = n;

  int max_pixels = options.max_pixels;
  if (options.max_samples > 0)
    max_pixels = int(std::min<int64_t>(max_pixels, std::max<int64_t>(1000, options.max_samples / n)));
  const std::unique_ptr<Subsample> subsample = SubsamplePixels(inputs, max_pixels);
  const FitInputs& sub = subsample->in;
  out.pixels = sub.mask_pixels;
  const Folds folds = MakeFolds(inputs, fit_lights, fold_count, options.fold_mode);
  // The single models; the blend is built from them afterwards (BuildBlend), never fitted as one.
  std::vector<ModelKind> candidates = options.candidates.empty() ? AllModels() : options.candidates;
  candidates.erase(std::remove(candidates.begin(), candidates.end(), ModelKind::kBlend), candidates.end());
  if (candidates.empty()) throw core::InputError({"", 0, 0, "--model auto"}, "no single model among the candidates");
  const bool both_lobe_fits = options.try_both_lobe_fits && lobe_options.mode == LobeFitOptions::Mode::kAuto;
  std::vector<CandidateScore> scores = MakeCandidates(candidates, both_lobe_fits, folds.min_train, fold_count, options);
  if (std::none_of(scores.begin(), scores.end(), [](const CandidateScore& c) { return c.eligible; }))
    throw core::InputError({"", 0, 0, "--model auto"}, "too few fitted lights (" + std::to_string(n) +
                                                           ") for any candidate model; fit a model by name");
  const ExtendedFitOptions eo = FoldFitOptions(options, lobe_options, linear_options);

  auto stage_start = Clock::now();
  auto end_stage = [&](const char* stage) {
    out.stage_seconds.emplace_back(stage, Since(stage_start));
    stage_start = Clock::now();
  };
  const bool any_lobe = std::any_of(candidates.begin(), candidates.end(),
                                    [](ModelKind k) { return UsesLobe(k) || k == ModelKind::kWardSrf; });
  const FoldLobes lobes = FitFoldLobes(sub, folds, eo.lobe, both_lobe_fits, any_lobe, options.threads);
  end_stage("fold_lobes");

  std::stable_partition(scores.begin(), scores.end(), [](const CandidateScore& c) { return !IsExtendedModel(c.kind); });
  // The paper's model first: with lobe_fit_on_paper_model its two lobe fits decide the others'.
  std::stable_partition(scores.begin(), scores.end(),
                        [](const CandidateScore& c) { return c.kind == ModelKind::kPhongSrf; });
  const bool blend = options.blend || options.force_blend;
  OutOfFold oof;
  oof.measured = std::make_unique<const MeasuredSamples>(sub, ScoredPixels(sub, 1));
  oof.slot.assign(inputs.count(), -1);
  for (int i = 0; i < n; ++i) oof.slot[fit_lights[i]] = i;
  oof.pred.resize(scores.size());
  if (blend)
    for (std::size_t c = 0; c < scores.size(); ++c)
      if (scores[c].eligible) oof.pred[c].assign(std::size_t(n) * oof.pixels().size() * 3, 0.0f);
  CandidateRun run(sub, fit_lights, folds, lobes, options, eo, &scores, &oof, &out);
  const double multi_lobes_seconds = run.Run();
  end_stage("candidates");
  if (multi_lobes_seconds > 0) out.stage_seconds.emplace_back("multi_lobes (in candidates)", multi_lobes_seconds);
  const bool corrected = options.cv_correction == SelectOptions::CvCorrection::kBurman;
  if (corrected) {
    out.cv_correction = "burman";
    out.stage_seconds.emplace_back("cv_correction (in candidates)", run.correction_seconds());
  }
  NoiseFloor(sub, fit_lights, options, &out);
  out.metric = MetricName(options.metric);
  if (blend) {
    // The blend is built and gated on the uncorrected errors (SelectOptions::cv_correction).
    std::vector<std::vector<double>> corrections(scores.size());
    for (std::size_t c = 0; c < scores.size(); ++c) corrections[c].swap(scores[c].fold_corrections);
    AddBlend(sub, folds, oof, options, &scores, &out);
    for (std::size_t c = 0; c < corrections.size(); ++c) scores[c].fold_corrections.swap(corrections[c]);
    oof.pred.clear();
    end_stage("blend");
  }
  Decide(options, &scores, &out);
  if (options.force_blend) ForceBlend(n, &scores, &out);
  out.scores = std::move(scores);
  out.run = true;
  out.seconds = Since(start);
  return out;
}

}  // namespace photorig::fit
