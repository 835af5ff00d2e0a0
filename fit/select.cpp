#include "fit/select.h"

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <sstream>

#include "core/capture_set.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/log.h"
#include "core/progress.h"
#include "fit/extended_models.h"
#include "fit/residual_fit.h"

namespace photorig::fit {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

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
      if (std::max(s[0], std::max(s[1], s[2])) >= in.validity.saturation) continue;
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

double Error(const ErrorStats& e, SelectOptions::Metric m) {
  return m == SelectOptions::Metric::kRmse8 ? e.Rmse8() : e.RelMse();
}

}  // namespace

DarkNoise EstimateDarkNoise(const core::Dataset& dataset, const std::vector<uint8_t>& mask) {
  DarkNoise out;
  if (dataset.format != core::DatasetFormat::kCaptureSet) return out;
  const core::CaptureSet set = core::ReadCaptureSet(dataset.descriptor);
  std::vector<std::string> names;
  std::vector<core::Image> frames;
  core::ReadOptions ro = dataset.read;
  ro.channels = 3;
  for (const core::CaptureFrame& f : set.frames) {
    if (set.states[f.state].kind != "dark") continue;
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
  return true;
}

std::string CandidateName(const CandidateScore& c) {
  return ModelName(c.kind) + (c.lobe_fit.empty() ? std::string() : " (" + c.lobe_fit + " lobe)");
}

std::string SelectSummary::BriefReport() const {
  if (!run) return "model selection: not run";
  std::ostringstream s;
  const bool rmse = metric == "rmse_srgb8";
  s << "model selection: " << folds << "-fold cross-validation over " << fit_lights << " fitted lights, " << pixels
    << " pixels, " << std::setprecision(3) << seconds << " s; criterion " << metric << "; noise floor "
    << (rmse ? noise_floor : 100.0 * noise_floor) << (rmse ? " sRGB8" : "%") << " (" << noise_floor_source << ")\n";
  s << "  model                             CV rel MSE   CV RMSE8  B/px\n";
  for (const auto& c : scores) {
    if (!c.eligible) {
      s << "  " << std::left << std::setw(32) << CandidateName(c) << std::right
        << " (not scored: too many terms for the lights)\n";
      continue;
    }
    const bool is_chosen = c.kind == chosen && c.lobe_fit == chosen_lobe_fit;
    s << (is_chosen ? "* " : (c.acceptable ? "~ " : "  ")) << std::left << std::setw(32) << CandidateName(c)
      << std::right << std::setw(10) << std::setprecision(4) << 100.0 * c.cv.RelMse() << "%" << std::setw(11)
      << std::setprecision(4) << c.cv.Rmse8() << std::setw(6) << c.bytes_per_pixel;
    if (c.rejected) s << "  (dropped after " << c.folds_scored << " of " << folds << " folds)";
    s << "\n";
  }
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
  j["best_cv"] = best_cv;
  j["threshold"] = threshold;
  j["noise_floor"] = noise_floor;
  j["noise_floor_source"] = noise_floor_source;
  j["seconds"] = seconds;
  j["rejected"] = rejected;
  if (multi_lobes > 0) j["multi_lobes"] = {{"lobes", multi_lobes}, {"why", multi_why}};
  nlohmann::json c = nlohmann::json::array();
  for (const auto& e : scores)
    c.push_back({{"model", ModelName(e.kind)},
                 {"lobe_fit", e.lobe_fit.empty() ? "given" : e.lobe_fit},
                 {"cv", e.cv.ToJson()},
                 {"bytes_per_pixel", e.bytes_per_pixel},
                 {"acceptable", e.acceptable},
                 {"eligible", e.eligible},
                 {"seconds", e.seconds},
                 {"folds_scored", e.folds_scored},
                 {"rejected", e.rejected}});
  j["candidates"] = c;
  return j;
}

SelectSummary SelectModel(const FitInputs& inputs, const std::vector<int>& fit_lights, const SelectOptions& options,
                          const LobeFitOptions& lobe_options, const LinearFitOptions& linear_options) {
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError({"", 0, 0, "model selection options"}, why);
  const auto start = Clock::now();
  SelectSummary out;
  const int n = int(fit_lights.size());
  if (n < 2) throw core::InputError({"", 0, 0, "--model auto"}, "model selection needs at least 2 fitted lights");
  int folds = options.folds == 0 ? (n <= 16 ? n : 6) : options.folds;
  folds = std::clamp(folds, 2, n);
  out.folds = folds;
  out.fit_lights = n;

  // Pixel subsample: every stride-th masked pixel.
  FitInputs sub = inputs;
  const int64_t stride = std::max<int64_t>(1, (inputs.mask_pixels + options.max_pixels - 1) / options.max_pixels);
  int64_t seen = 0, kept = 0;
  for (int64_t p = 0; p < sub.pixels(); ++p) {
    if (!sub.mask[p]) continue;
    if (seen++ % stride == 0)
      ++kept;
    else
      sub.mask[p] = 0;
  }
  sub.mask_pixels = kept;
  out.pixels = kept;

  std::vector<ModelKind> candidates = options.candidates.empty() ? AllModels() : options.candidates;
  const bool both_lobe_fits = options.try_both_lobe_fits && lobe_options.mode == LobeFitOptions::Mode::kAuto;
  std::vector<CandidateScore> scores;
  for (ModelKind k : candidates) {
    if (both_lobe_fits && UsesLobe(k) && !IsExtendedModel(k)) {
      for (const char* fit : {"paper", "pooled"}) {
        scores.push_back({});
        scores.back().kind = k;
        scores.back().lobe_fit = fit;
      }
    } else {
      scores.push_back({});
      scores.back().kind = k;
    }
  }
  const std::vector<int> fold_of = AssignFolds(inputs, fit_lights, folds, options.fold_mode);
  int largest_fold = 0;
  for (int f = 0; f < folds; ++f)
    largest_fold = std::max<int>(largest_fold, int(std::count(fold_of.begin(), fold_of.end(), f)));
  const int min_train = n - largest_fold;  // lights in the smallest training set
  for (CandidateScore& sc : scores) {
    sc.bytes_per_pixel = BytesPerPixel(sc.kind);
    sc.eligible = LinearTerms(sc.kind) + options.min_extra_lights <= min_train;
  }
  if (std::none_of(scores.begin(), scores.end(), [](const CandidateScore& c) { return c.eligible; }))
    throw core::InputError({"", 0, 0, "--model auto"}, "too few fitted lights (" + std::to_string(n) +
                                                           ") for any candidate model; fit a model by name");
  const bool any_lobe = std::any_of(candidates.begin(), candidates.end(),
                                    [](ModelKind k) { return UsesLobe(k) || k == ModelKind::kWardSrf; });
  LobeFitOptions lobe = lobe_options;
  lobe.threads = std::max(1, lobe.threads);
  LinearFitOptions linear = linear_options;
  if (linear.threads == 0) linear.threads = options.threads;

  // multi-phong+srf: its number of lobes is chosen once, by its own cross-validation over the
  // fitted lights (as the final fit will), and kept fixed in the folds below (cost: k lobe fits
  // per fold instead of the whole choice).
  MultiLobeOptions multi = options.multi;
  if (multi.lobes == 0 &&
      std::find(candidates.begin(), candidates.end(), ModelKind::kMultiPhongSrf) != candidates.end()) {
    ExtendedFitOptions eo;
    eo.lobe = lobe, eo.linear = linear, eo.ward = options.ward, eo.multi = options.multi;
    eo.threads = options.threads;
    core::Material mat = NewMaterial(ModelKind::kMultiPhongSrf, sub);
    const ExtendedFitSummary es = FitExtendedModel(sub, fit_lights, eo, &mat);
    multi.lobes = std::max(1, es.lobes);
    out.multi_lobes = multi.lobes;
    out.multi_why = es.why;
  }

  // The folds' lights and the global lobe of each fold (shared by the lobe models).
  std::vector<std::vector<int>> train(folds), val(folds);
  for (int f = 0; f < folds; ++f)
    for (int i = 0; i < n; ++i) (fold_of[i] == f ? val[f] : train[f]).push_back(fit_lights[i]);
  // Lobe fits per fold: the given one (resolved for these normals) and, with both_lobe_fits, the
  // other explicit one; fold_lobe[m][f] for m = paper, pooled.
  const LobeFitOptions::Mode given = ResolveLobeMode(lobe.mode, sub.flat_normals);
  const LobeFitOptions::Mode modes[2] = {LobeFitOptions::Mode::kPaper, LobeFitOptions::Mode::kPooled};
  std::vector<BlinnPhongParams> fold_lobe[2] = {std::vector<BlinnPhongParams>(folds),
                                                std::vector<BlinnPhongParams>(folds)};
  std::vector<double> fold_lobe_seconds[2] = {std::vector<double>(folds, 0.0), std::vector<double>(folds, 0.0)};
  const int given_index = given == LobeFitOptions::Mode::kPooled ? 1 : 0;
  if (any_lobe)
    for (int m = 0; m < 2; ++m) {
      if (!both_lobe_fits && m != given_index) continue;
      LobeFitOptions lo = lobe;
      lo.mode = modes[m];
      for (int f = 0; f < folds; ++f) {
        if (train[f].empty() || val[f].empty()) continue;
        const auto t = Clock::now();
        fold_lobe[m][f] = FitLobe(sub, train[f], lo).params;
        fold_lobe_seconds[m][f] = Since(t);
      }
    }
  auto lobe_index = [&](const CandidateScore& c) {
    return c.lobe_fit == "paper" ? 0 : (c.lobe_fit == "pooled" ? 1 : given_index);
  };

  // Candidates one after another (those with a Ceres lobe per fold last, so that early rejection
  // compares them with complete candidates), fold by fold.
  std::stable_partition(scores.begin(), scores.end(), [](const CandidateScore& c) { return !IsExtendedModel(c.kind); });
  const int reject_after = options.reject_after_folds > 0 ? options.reject_after_folds : std::max(2, (folds + 2) / 3);
  const SelectOptions::Metric metric = options.metric;
  std::vector<std::vector<ErrorStats>> per_fold(scores.size(), std::vector<ErrorStats>(folds));
  auto partial = [&](std::size_t c, int upto) {
    ErrorStats e;
    for (int f = 0; f <= upto; ++f) e.Add(per_fold[c][f]);
    return Error(e, metric);
  };
  core::ProgressOptions progress_options;
  progress_options.quiet = !options.progress;
  core::Progress progress("model selection (" + std::to_string(scores.size()) + " candidates)",
                          static_cast<int64_t>(scores.size()), progress_options);
  for (std::size_t ci = 0; ci < scores.size(); ++ci) {
    if (ci > 0) progress.Advance();
    CandidateScore& sc = scores[ci];
    if (!sc.eligible) continue;
    ExtendedFitOptions eo;
    eo.lobe = lobe, eo.linear = linear, eo.ward = options.ward, eo.multi = multi;
    eo.threads = options.threads;
    WardParams ward_start;
    if (sc.kind == ModelKind::kWardSrf && options.warm_start) {
      // One full Ward fit on all the fitted lights; each fold refines it (fewer, shorter solves).
      const auto t = Clock::now();
      const BlinnPhongParams all = FitLobe(sub, fit_lights, lobe).params;
      ward_start = FitWard(sub, fit_lights, options.ward, all).params;
      eo.ward_start = &ward_start;
      eo.ward.max_iterations = std::min(options.ward.max_iterations, options.fold_ward_iterations);
      sc.seconds += Since(t);
    }
    for (int f = 0; f < folds; ++f) {
      if (train[f].empty() || val[f].empty()) continue;
      const auto t = Clock::now();
      const BlinnPhongParams& fl = fold_lobe[lobe_index(sc)][f];
      core::Material mat = NewMaterial(sc.kind, sub);
      if (UsesLobe(sc.kind)) mat.params.update(fl.ToJson());
      if (IsExtendedModel(sc.kind)) {
        eo.phong_start = &fold_lobe[given_index][f];
        FitExtendedModel(sub, train[f], eo, &mat);
      } else if (IsResidualModel(sc.kind)) {
        FitResidual(sub, train[f], &fl, linear, &mat);
      } else if (LinearTerms(sc.kind) > 0) {
        FitLinear(sub, train[f], &fl, linear, &mat);
      }
      const Reconstructor recon(mat);
      per_fold[ci][f] = Combine(ScoreLights(recon, sub, val[f], options.threads, 1));
      sc.cv.Add(per_fold[ci][f]);
      ++sc.folds_scored;
      sc.seconds +=
          Since(t) + (UsesLobe(sc.kind) || sc.kind == ModelKind::kWardSrf ? fold_lobe_seconds[lobe_index(sc)][f] : 0.0);
      // Early rejection of the costly candidates (a Ceres lobe per fold) against the best candidate
      // scored on every fold, over the same folds.
      if (IsExtendedModel(sc.kind) && options.reject_factor > 0 && sc.folds_scored >= reject_after && f + 1 < folds) {
        double best_partial = std::numeric_limits<double>::infinity();
        for (std::size_t cj = 0; cj < ci; ++cj)
          if (scores[cj].eligible && !scores[cj].rejected) best_partial = std::min(best_partial, partial(cj, f));
        if (std::isfinite(best_partial) && partial(ci, f) > options.reject_factor * best_partial) {
          sc.rejected = true;
          ++out.rejected;
          break;
        }
      }
    }
  }
  progress.Advance();
  progress.Finish();

  // Noise floor.
  const bool dark = options.dark_variance[0] >= 0;
  if (dark) {
    double rel = 0, rmse8 = 0;
    DarkFloor(sub, fit_lights, options, &rel, &rmse8);
    out.noise_floor = metric == SelectOptions::Metric::kRmse8 ? rmse8 : rel;
    out.noise_floor_source =
        options.dark_source + " plus quantisation of " + std::to_string(options.bits_per_sample) + "-bit samples";
  } else {
    out.noise_floor = QuantisationFloor(sub, fit_lights, options);
    std::ostringstream src;
    src << "no repeated or dark frames in this dataset: quantisation of " << options.bits_per_sample << "-bit"
        << (options.bits_per_sample <= 8 && options.srgb ? " sRGB" : "") << " samples (a lower bound)";
    out.noise_floor_source = src.str();
    // In sRGB8 codes the quantisation floor is 1/√12 code for 8-bit files (≈ 0 for deeper ones).
    if (metric == SelectOptions::Metric::kRmse8)
      out.noise_floor = options.bits_per_sample <= 8 ? 1.0 / std::sqrt(12.0) : 0.0;
  }
  out.metric = metric == SelectOptions::Metric::kRmse8 ? "rmse_srgb8" : "rel_mse";
  // Scored on every fold first (by error), then the dropped ones, then those not scored.
  std::stable_sort(scores.begin(), scores.end(), [metric](const CandidateScore& a, const CandidateScore& b) {
    if (a.eligible != b.eligible) return a.eligible;
    if (a.rejected != b.rejected) return !a.rejected;
    return Error(a.cv, metric) < Error(b.cv, metric);
  });
  auto err = [metric](const CandidateScore& c) { return Error(c.cv, metric); };
  out.best_cv = err(scores.front());
  out.threshold = out.best_cv * (1.0 + options.tolerance);
  const bool floor_decides = options.use_noise_floor && out.noise_floor > out.threshold;
  if (floor_decides) out.threshold = out.noise_floor;
  const CandidateScore* pick = nullptr;
  for (auto& sc : scores) {
    sc.acceptable = sc.eligible && !sc.rejected && err(sc) <= out.threshold;
    if (sc.acceptable && (!pick || sc.bytes_per_pixel < pick->bytes_per_pixel)) pick = &sc;
  }
  PHOTORIG_CHECK(pick != nullptr);
  out.chosen = pick->kind;
  out.chosen_lobe_fit = pick->lobe_fit;
  const CandidateScore& best = scores.front();
  std::ostringstream w;
  w << std::setprecision(4);
  const bool rmse = metric == SelectOptions::Metric::kRmse8;
  auto Pct = [rmse](double e) {
    std::ostringstream q;
    q << std::setprecision(4) << (rmse ? e : 100.0 * e) << (rmse ? " sRGB8" : "%");
    return q.str();
  };
  if (pick == &best) {
    w << "lowest cross-validated error (" << Pct(err(best)) << ") and no cheaper model within "
      << 100.0 * options.tolerance << "%";
    if (scores.size() > 1 && scores[1].eligible && !scores[1].rejected)
      w << " (next: " << CandidateName(scores[1]) << " " << Pct(err(scores[1])) << " at " << scores[1].bytes_per_pixel
        << " B/px)";
  } else if (floor_decides) {
    w << "at the noise floor (" << Pct(err(*pick)) << " <= " << Pct(out.noise_floor)
      << ") and the cheapest there: " << pick->bytes_per_pixel << " B/px vs " << best.bytes_per_pixel << " for "
      << CandidateName(best);
  } else {
    w << "the cheapest model within " << 100.0 * options.tolerance
      << "% of the best cross-validated error: " << Pct(err(*pick)) << " at " << pick->bytes_per_pixel << " B/px vs "
      << CandidateName(best) << " " << Pct(err(best)) << " at " << best.bytes_per_pixel << " B/px";
  }
  out.why = w.str();
  out.scores = std::move(scores);
  out.run = true;
  out.seconds = Since(start);
  return out;
}

}  // namespace photorig::fit
