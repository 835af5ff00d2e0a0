// Model selection (fit/select.h) and the residual models it added (lambert,
// phong+srf+albedo, phong+srf2): on synthetic spheres whose true model is known, the
// cross-validation picks a model that is as good as the best and no larger than needed; the
// lights held out by --holdout never influence it; each new model reproduces data it can
// represent.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <random>

#include "core/blend.h"
#include "core/blinn_phong.h"
#include "fit/bench.h"
#include "fit/fit.h"
#include "tests/fit/synthetic.h"

namespace photorig::fit {
namespace {

using testing::MakeSynthetic;
using testing::SyntheticOptions;

constexpr double kExactHeldOutRelMse = 0.002;  // exact-model data (noise 0.002): held-out < 0.2 %

double Albedo(int x, int y, int c) {
  return 0.25 + 0.2 * std::sin(0.7 * x + 0.3 * c) * std::cos(0.5 * y);  // in [0.05, 0.45]
}

// Lambertian sphere with a per-pixel albedo texture.
SyntheticOptions LambertSphere() {
  SyntheticOptions so;
  so.sphere = true;
  so.noise = 0.002;
  so.lights = 30;
  so.min_elevation_deg = 30;
  return so;
}

// A textured sphere under one global lobe: Blinn-Phong + per-pixel albedo.
SyntheticOptions TexturedGlossySphere() {
  SyntheticOptions so = LambertSphere();
  so.lights = 40;
  return so;
}

testing::Synthetic MakeLambert(SyntheticOptions so) {
  const double cx = so.width / 2.0, cy = so.height / 2.0, r = std::min(so.width, so.height) / 2.0 - 1;
  so.shade = [=](int x, int y, int, const Eigen::Vector3d& l) {
    const double u = (x + 0.5 - cx) / r, v = -(y + 0.5 - cy) / r;
    const Eigen::Vector3d n(u, v, std::sqrt(std::max(0.0, 1 - u * u - v * v)));
    const double nl = std::max(0.0, n.dot(l));
    return Eigen::Vector3d(Albedo(x, y, 0) * nl, Albedo(x, y, 1) * nl, Albedo(x, y, 2) * nl);
  };
  return MakeSynthetic(so);
}

testing::Synthetic MakeTexturedGlossy(SyntheticOptions so) {
  const double cx = so.width / 2.0, cy = so.height / 2.0, r = std::min(so.width, so.height) / 2.0 - 1;
  so.shade = [=](int x, int y, int, const Eigen::Vector3d& l) {
    const double u = (x + 0.5 - cx) / r, v = -(y + 0.5 - cy) / r;
    const Eigen::Vector3d n(u, v, std::sqrt(std::max(0.0, 1 - u * u - v * v)));
    const Eigen::Vector3d view = Eigen::Vector3d::UnitZ();
    Eigen::Vector3d rgb;
    for (int c = 0; c < 3; ++c)
      rgb[c] = core::BlinnPhong<double>(n, l, view, 0.0, 0.35, 30.0) + Albedo(x, y, c) * std::max(0.0, n.dot(l));
    return rgb;
  };
  return MakeSynthetic(so);
}

FitOptions AutoOptions() {
  FitOptions o;
  o.auto_model = true;
  o.normals.mode = NormalsOptions::Mode::kAuto;
  o.threads = 2;
  o.holdout = 5;
  o.select.folds = 4;
  o.select.max_pixels = 600;
  return o;
}

// The candidate `model` fitted with lobe fit `lobe_fit` ("given", "paper" or "pooled").
const nlohmann::json& Candidate(const nlohmann::json& selection, const std::string& model,
                                const std::string& lobe_fit = "given") {
  for (const auto& c : selection["candidates"])
    if (c["model"] == model && c["lobe_fit"] == lobe_fit) return c;
  static const nlohmann::json none;
  ADD_FAILURE() << "no candidate " << model;
  return none;
}

TEST(SelectTest, OptionsAreValidated) {
  SelectOptions o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.folds = 1;
  EXPECT_FALSE(o.IsValid(&why));
  o.folds = 0;
  o.tolerance = -0.1;
  EXPECT_FALSE(o.IsValid(&why));
  o.tolerance = 0.01;
  o.max_pixels = 10;
  EXPECT_FALSE(o.IsValid(&why));
  o.max_pixels = 20000;
  o.correction_stride = 0;
  EXPECT_FALSE(o.IsValid(&why));
}

TEST(SelectTest, NewModelsHaveDistinctNamesAndChannelLayouts) {
  for (ModelKind k : {ModelKind::kLambert, ModelKind::kPhongSrfAlbedo, ModelKind::kPhongSrf2}) {
    ASSERT_TRUE(ParseModelName(ModelName(k)).has_value());
    EXPECT_EQ(*ParseModelName(ModelName(k)), k);
    EXPECT_TRUE(IsResidualModel(k));
    EXPECT_EQ(int(MaterialChannels(k).size()), 4 + 3 * LinearTerms(k));
    EXPECT_EQ(BytesPerPixel(k), 4 * (4 + 3 * LinearTerms(k)));
  }
  EXPECT_LT(BytesPerPixel(ModelKind::kLambert), BytesPerPixel(ModelKind::kPhongSrf));
}

// The selection scores through MeasuredSamples; its sums must be AddSample's to the last bit, for
// both storages, both encodings, gains, saturated, black and non-finite samples.
TEST(SelectTest, MeasuredSamplesScoreExactlyAsAddSample) {
  for (bool u16 : {true, false})
    for (bool srgb : {false, true}) {
      SyntheticOptions so = LambertSphere();
      so.lights = 6;
      so.u16 = u16;
      so.noise = 0.05;  // some samples clip to black
      testing::Synthetic syn = MakeLambert(so);
      FitInputs in = PrepareInputs(syn.dataset, syn.stack, syn.mask);
      in.stored_srgb = srgb;
      in.validity.saturation = 0.3f;  // the brightest samples count as saturated
      for (int k = 0; k < in.count(); ++k) in.gain[k] = {0.5f + 0.25f * k, 1.0f, k == 2 ? 0.0f : 1.7f};
      const std::vector<int64_t> pix = ScoredPixels(in, 3);
      const MeasuredSamples measured(in, pix);
      std::mt19937 rng(11);
      std::uniform_real_distribution<float> pred(-0.2f, 1.3f);
      int saturated = 0;
      for (int k = 0; k < in.count(); ++k) {
        ErrorStats a, b;
        for (std::size_t j = 0; j < pix.size(); ++j) {
          float rgb[3] = {pred(rng), pred(rng), j % 17 == 0 ? NAN : pred(rng)};
          const bool added = AddSample(in, k, pix[j], rgb, &a);
          EXPECT_EQ(added, measured.Add(k, j, rgb, &b));
          EXPECT_EQ(!added, measured.Saturated(k, j));
          saturated += !added;
        }
        EXPECT_EQ(a.samples, b.samples);
        EXPECT_EQ(a.sse, b.sse);
        EXPECT_EQ(a.ssr, b.ssr);
        EXPECT_EQ(a.sse8, b.sse8);
        EXPECT_EQ(a.sse_code, b.sse_code);
        EXPECT_GT(a.samples, 0);
      }
      EXPECT_GT(saturated, 0) << "the test must see saturated samples";
    }
}

// The selection's subsample keeps to its budget: pixels = min(max_pixels, max(1000, max_samples /
// fitted lights)), taken as every stride-th masked pixel (docs/model-selection.md, "The sample
// budget"); max_samples = 0 leaves max_pixels alone.
TEST(SelectTest, TheSubsampleKeepsToItsSampleBudget) {
  SyntheticOptions so = LambertSphere();
  so.width = 96, so.height = 80;
  so.lights = 20;
  const testing::Synthetic syn = MakeLambert(so);
  const int64_t mask = std::count(syn.mask.begin(), syn.mask.end(), 1);
  ASSERT_GT(mask, 4000);
  for (int64_t max_samples : {int64_t(0), int64_t(16) * 1500, int64_t(16) * 500}) {
    FitOptions o = AutoOptions();
    o.holdout = 5;  // lights 0, 5, 10, 15 held out: 16 fitted
    o.select.max_pixels = 100000;
    o.select.max_samples = max_samples;
    o.select.candidates = {ModelKind::kLambert, ModelKind::kPtm};
    o.select.blend = false;
    const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
    ASSERT_TRUE(r.summary.selection.has_value());
    const nlohmann::json& sel = r.summary.selection->table;
    ASSERT_EQ(sel.at("fit_lights").get<int>(), 16);
    const int64_t cap = max_samples == 0
                            ? o.select.max_pixels
                            : std::min<int64_t>(o.select.max_pixels, std::max<int64_t>(1000, max_samples / 16));
    const int64_t stride = std::max<int64_t>(1, (mask + cap - 1) / cap);
    EXPECT_EQ(sel.at("pixels").get<int64_t>(), (mask + stride - 1) / stride) << "max_samples " << max_samples;
    EXPECT_LE(sel.at("pixels").get<int64_t>(), cap);
  }
}

TEST(SelectTest, LambertReproducesATexturedLambertianSphere) {
  const testing::Synthetic syn = MakeLambert(LambertSphere());
  FitOptions o = AutoOptions();
  o.auto_model = false;
  o.model = ModelKind::kLambert;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  EXPECT_LT(r.summary.held_out.RelMse(), kExactHeldOutRelMse);
  // A single global lobe cannot represent the texture.
  o.model = ModelKind::kPhong;
  const FitResult phong = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  EXPECT_GT(phong.summary.held_out.RelMse(), 5 * r.summary.held_out.RelMse());
}

TEST(SelectTest, AlbedoAndQuadraticResidualsReproduceATexturedGlossySphere) {
  const testing::Synthetic syn = MakeTexturedGlossy(TexturedGlossySphere());
  FitOptions o = AutoOptions();
  o.auto_model = false;
  o.model = ModelKind::kPhongSrfAlbedo;
  const FitResult albedo = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  // Not exact here: the lobe is fitted to image means and the normals by trimmed PS.
  o.model = ModelKind::kPhongSrf;
  const FitResult paper = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  EXPECT_LT(albedo.summary.held_out.RelMse(), paper.summary.held_out.RelMse());
  o.model = ModelKind::kPhongSrf2;
  const FitResult quad = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  EXPECT_TRUE(std::isfinite(quad.summary.held_out.RelMse()));
  EXPECT_LT(quad.summary.fit.RelMse(), paper.summary.fit.RelMse() * 1.001);  // nests s·H
}

TEST(SelectTest, AutoChoosesTheCheapestModelWithinToleranceOfTheBest) {
  const testing::Synthetic syn = MakeLambert(LambertSphere());
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, AutoOptions());
  ASSERT_TRUE(r.summary.ToJson().contains("selection"));
  const auto sel = r.summary.ToJson()["selection"];
  const std::string chosen = sel["chosen"];
  EXPECT_EQ(r.summary.model, chosen);
  const double best = sel["best_cv"];
  const std::string metric = sel["metric"];
  const double chosen_cv = Candidate(sel, chosen, sel["chosen_lobe_fit"])["cv"][metric];
  EXPECT_LE(chosen_cv, std::max(best * 1.01, sel["noise_floor"].get<double>()) + 1e-15);
  for (const auto& c : sel["candidates"])
    if (c["acceptable"].get<bool>()) {
      EXPECT_GE(c["bytes_per_pixel"].get<int>(), BytesPerPixel(*ParseModelName(chosen)));
    }
  // The data are exactly Lambertian: lambert is within tolerance and the cheapest.
  EXPECT_EQ(chosen, "lambert") << sel["brief"].get<std::string>();
  EXPECT_LT(r.summary.held_out.RelMse(), kExactHeldOutRelMse);
}

TEST(SelectTest, AutoPrefersTheAlbedoTermOnATexturedGlossySphere) {
  const testing::Synthetic syn = MakeTexturedGlossy(TexturedGlossySphere());
  // Linear relative MSE and interleaved folds: with the defaults (sRGB8 criterion, region
  // folds) lambert wins on this sphere, a known limit (docs/model-selection.md).
  FitOptions o = AutoOptions();
  o.select.metric = SelectOptions::Metric::kRelMse;
  o.select.fold_mode = SelectOptions::FoldMode::kInterleaved;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  const auto sel = r.summary.ToJson()["selection"];
  const std::string chosen = sel["chosen"];
  // Neither a global lobe nor a texture without a lobe fits; the paper's s·H cannot carry an
  // albedo texture. The winner must beat the paper's model on held-out lights.
  EXPECT_NE(chosen, "phong");
  EXPECT_NE(chosen, "lambert");
  EXPECT_NE(chosen, "phong+srf") << sel["brief"].get<std::string>();
  const std::string metric = sel["metric"];
  EXPECT_LT(Candidate(sel, chosen, sel["chosen_lobe_fit"])["cv"][metric].get<double>(),
            Candidate(sel, "phong+srf", "paper")["cv"][metric].get<double>());
}

TEST(SelectTest, EarlyRejectionAndWarmStartKeepTheExhaustiveChoice) {
  const testing::Synthetic syn = MakeTexturedGlossy(TexturedGlossySphere());
  FitOptions fast = AutoOptions();
  fast.select.reject_factor = 1.05;  // stricter than the default 1.25: rejects more
  FitOptions full = AutoOptions();
  full.select.reject_factor = 0;   // every candidate on every fold
  full.select.warm_start = false;  // the full Ward procedure in every fold
  const FitResult rf = FitLoaded(syn.dataset, syn.stack, syn.mask, fast);
  const FitResult rx = FitLoaded(syn.dataset, syn.stack, syn.mask, full);
  const auto sf = rf.summary.ToJson()["selection"];
  const auto sx = rx.summary.ToJson()["selection"];
  EXPECT_EQ(sf["chosen"], sx["chosen"]) << sf["brief"].get<std::string>() << "\n" << sx["brief"].get<std::string>();
  EXPECT_EQ(sf["chosen_lobe_fit"], sx["chosen_lobe_fit"]);
  EXPECT_EQ(sx["rejected"].get<int>(), 0);
  EXPECT_GT(sf["rejected"].get<int>(), 0) << sf["brief"].get<std::string>();  // the test exercises it
  for (const auto& c : sf["candidates"]) {
    const auto& x = Candidate(sx, c["model"], c["lobe_fit"]);
    if (c["rejected"].get<bool>()) {
      EXPECT_FALSE(c["acceptable"].get<bool>());
      EXPECT_LT(c["folds_scored"].get<int>(), sx["folds"].get<int>());
      // A dropped candidate was not within the tolerance of the exhaustive run either.
      EXPECT_FALSE(x["acceptable"].get<bool>()) << c["model"];
    } else if (c["model"] != "ward+srf") {
      EXPECT_EQ(c["cv"].dump(), x["cv"].dump()) << c["model"];  // the same fits, fold by fold
    }
  }
}

TEST(SelectTest, HeldOutLightsNeverInfluenceTheSelection) {
  testing::Synthetic a = MakeTexturedGlossy(TexturedGlossySphere());
  testing::Synthetic b = MakeTexturedGlossy(TexturedGlossySphere());
  const FitOptions o = AutoOptions();
  std::vector<int> fit, held;
  SplitHoldout(b.dataset.size(), o.holdout, &fit, &held);
  ASSERT_FALSE(held.empty());
  for (int k : held)  // replace every held-out image by a constant grey
    for (int y = 0; y < b.stack.height(); ++y)
      for (int x = 0; x < b.stack.width(); ++x)
        for (int c = 0; c < 3; ++c) b.stack.U16(k).at(x, y, c) = 30000;
  const FitResult ra = FitLoaded(a.dataset, a.stack, a.mask, o);
  const FitResult rb = FitLoaded(b.dataset, b.stack, b.mask, o);
  // Normals are estimated from the fitted lights only, so the whole selection is identical.
  const auto sa = ra.summary.ToJson()["selection"]["candidates"];
  const auto sb = rb.summary.ToJson()["selection"]["candidates"];
  ASSERT_EQ(sa.size(), sb.size());
  for (std::size_t i = 0; i < sa.size(); ++i) {
    EXPECT_EQ(sa[i]["model"], sb[i]["model"]);
    EXPECT_EQ(sa[i]["cv"].dump(), sb[i]["cv"].dump());
  }
  EXPECT_EQ(ra.summary.model, rb.summary.model);
  EXPECT_NE(ra.summary.held_out.sse, rb.summary.held_out.sse);  // the corruption was real
}

TEST(SelectTest, EveryCandidateReportsItsFoldErrorsAndTheirSpread) {
  const testing::Synthetic syn = MakeLambert(LambertSphere());
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, AutoOptions());
  const auto sel = r.summary.ToJson()["selection"];
  const int folds = sel["folds"];
  int chosen = 0;
  for (const auto& c : sel["candidates"]) {
    chosen += c["chosen"].get<bool>();
    if (!c["eligible"].get<bool>() || c["rejected"].get<bool>()) {  // not scored on every fold
      EXPECT_FALSE(c["dropped_reason"].get<std::string>().empty());
      continue;
    }
    ASSERT_EQ(int(c["fold_errors"].size()), folds) << c["name"];
    // cv_se is the SE over folds of these errors.
    double mean = 0, var = 0;
    for (const auto& e : c["fold_errors"]) mean += e.get<double>() / folds;
    for (const auto& e : c["fold_errors"]) var += (e.get<double>() - mean) * (e.get<double>() - mean) / (folds - 1);
    EXPECT_NEAR(c["cv_se"].get<double>(), std::sqrt(var / folds), 1e-9 + 1e-6 * std::sqrt(var)) << c["name"];
    EXPECT_GE(c["diff_se"].get<double>(), 0.0);
    // cv_error is the geometric mean of the fold errors (the default aggregate).
    ASSERT_EQ(sel["aggregate"], "geometric");
    double log_mean = 0;
    for (const auto& e : c["fold_errors"]) log_mean += std::log(e.get<double>()) / folds;
    EXPECT_NEAR(c["cv_error"].get<double>(), std::exp(log_mean), 1e-9 * std::exp(log_mean)) << c["name"];
    if (c["chosen"].get<bool>()) {
      EXPECT_TRUE(c["dropped_reason"].get<std::string>().empty());
    } else {
      EXPECT_FALSE(c["dropped_reason"].get<std::string>().empty()) << c["name"];
    }
  }
  EXPECT_EQ(chosen, 1);
  // The best candidate has no spread against itself.
  EXPECT_EQ(sel["candidates"][0]["diff_se"].get<double>(), 0.0);
  EXPECT_NE(sel["brief"].get<std::string>().find("±SE"), std::string::npos);
}

TEST(SelectTest, PooledAggregateIsTheMetricOverAllFoldsSamples) {
  const testing::Synthetic syn = MakeTexturedGlossy(TexturedGlossySphere());
  FitOptions options = AutoOptions();
  options.select.aggregate = SelectOptions::Aggregate::kPooled;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, options);
  const auto sel = r.summary.ToJson()["selection"];
  EXPECT_EQ(sel["aggregate"], "pooled");
  int scored = 0;
  for (const auto& c : sel["candidates"]) {
    if (!c["eligible"].get<bool>()) continue;
    EXPECT_EQ(c["cv_error"].get<double>(), c["cv"][sel["metric"].get<std::string>()].get<double>()) << c["name"];
    ++scored;
  }
  EXPECT_GT(scored, 3);
}

TEST(SelectTest, OneStandardErrorRuleChoosesNoLargerModel) {
  const testing::Synthetic syn = MakeTexturedGlossy(TexturedGlossySphere());
  FitOptions tol = AutoOptions();
  FitOptions one_se = AutoOptions();
  one_se.select.rule = SelectOptions::Rule::kOneSe;
  const FitResult a = FitLoaded(syn.dataset, syn.stack, syn.mask, tol);
  const FitResult b = FitLoaded(syn.dataset, syn.stack, syn.mask, one_se);
  const auto sa = a.summary.ToJson()["selection"];
  const auto sb = b.summary.ToJson()["selection"];
  EXPECT_EQ(sb["rule"], "one_se");
  EXPECT_LE(BytesPerPixel(*ParseModelName(sb["chosen"].get<std::string>())),
            BytesPerPixel(*ParseModelName(sa["chosen"].get<std::string>())));
  // Its choice is within one paired SE (or the tolerance) of the best.
  const auto& c = Candidate(sb, sb["chosen"], sb["chosen_lobe_fit"]);
  EXPECT_LE(
      c["cv_error"].get<double>(),
      std::max(sb["best_cv"].get<double>() * 1.01, sb["best_cv"].get<double>() + c["diff_se"].get<double>()) + 1e-12);
}

// --cv-correction burman (SelectOptions::cv_correction) on exactly Lambertian data plus noise:
// each fold's error is the uncorrected one plus its correction, in the metric's squared scale
// (relative MSE here); for a least-squares model the fit on every light has the lower error on
// every light, so the correction is <= 0; the correction (larger for the models with more terms)
// does not make a larger model win over the exact one.
TEST(SelectTest, BurmanCorrectionIsFiniteNonPositiveForLeastSquaresAndKeepsTheExactModel) {
  const testing::Synthetic syn = MakeLambert(LambertSphere());
  FitOptions plain = AutoOptions();
  plain.select.metric = SelectOptions::Metric::kRelMse;
  plain.select.candidates = {ModelKind::kLambert, ModelKind::kPtm, ModelKind::kHsh2, ModelKind::kPhongSrf2};
  FitOptions burman = plain;
  burman.select.cv_correction = SelectOptions::CvCorrection::kBurman;
  const auto sp = FitLoaded(syn.dataset, syn.stack, syn.mask, plain).summary.ToJson()["selection"];
  const auto sb = FitLoaded(syn.dataset, syn.stack, syn.mask, burman).summary.ToJson()["selection"];
  EXPECT_EQ(sp["cv_correction"], "none");
  ASSERT_EQ(sb["cv_correction"], "burman");
  EXPECT_NE(sb["brief"].get<std::string>().find("Burman-corrected"), std::string::npos);
  const int folds = sb["folds"];
  int corrected = 0, least_squares = 0;
  for (const auto& c : sb["candidates"]) {
    if (!c["eligible"].get<bool>() || c["rejected"].get<bool>() || c["model"] == "blend") continue;
    ASSERT_TRUE(c.contains("fold_corrections")) << c["name"];
    ASSERT_EQ(int(c["fold_corrections"].size()), folds);
    const auto& u = Candidate(sp, c["model"], c["lobe_fit"]);
    EXPECT_EQ(u.count("fold_corrections"), 0u);
    EXPECT_TRUE(std::isfinite(c["cv_error"].get<double>())) << c["name"];
    for (int f = 0; f < folds; ++f) {
      const double d = c["fold_corrections"][f].get<double>();
      const double e = u["fold_errors"][f].get<double>();
      ASSERT_TRUE(std::isfinite(d)) << c["name"];
      EXPECT_NEAR(c["fold_errors"][f].get<double>(), std::max(0.0, e + d), 1e-12) << c["name"] << " fold " << f;
      // Linear least squares on every light (no lobe fitted first): a lower error there than any
      // fit on fewer lights.
      if (!UsesLobe(*ParseModelName(c["model"].get<std::string>()))) {
        EXPECT_LE(d, 1e-9 * e) << c["name"] << " fold " << f;
        ++least_squares;
      }
    }
    ++corrected;
  }
  EXPECT_GE(corrected, 3);
  EXPECT_GE(least_squares, 2 * folds);
  EXPECT_EQ(sp["chosen"], "lambert") << sp["brief"].get<std::string>();
  EXPECT_EQ(sb["chosen"], "lambert") << sb["brief"].get<std::string>();
}

TEST(SelectTest, AGlossySphereOfOneMaterialPicksALobeModel) {
  // Uniform albedo under a Blinn-Phong lobe, the selection's defaults: a diffuse-only model
  // (lambert, PTM, HSH) cannot carry the highlight.
  SyntheticOptions so = TexturedGlossySphere();
  const double cx = so.width / 2.0, cy = so.height / 2.0, rad = std::min(so.width, so.height) / 2.0 - 1;
  so.shade = [=](int x, int y, int, const Eigen::Vector3d& l) {
    const double u = (x + 0.5 - cx) / rad, v = -(y + 0.5 - cy) / rad;
    const Eigen::Vector3d n(u, v, std::sqrt(std::max(0.0, 1 - u * u - v * v)));
    Eigen::Vector3d rgb;
    for (int c = 0; c < 3; ++c)
      rgb[c] = core::BlinnPhong<double>(n, l, Eigen::Vector3d::UnitZ(), 0.3 + 0.05 * c, 0.4, 40.0);
    return rgb;
  };
  const testing::Synthetic syn = MakeSynthetic(so);
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, AutoOptions());
  const auto sel = r.summary.ToJson()["selection"];
  const ModelKind chosen = *ParseModelName(r.summary.model);
  auto has_lobe = [](ModelKind k) { return UsesLobe(k) || IsExtendedModel(k); };
  if (core::IsBlend(chosen)) {  // then every part carries the highlight
    ASSERT_TRUE(sel.contains("blend"));
    for (const auto& part : sel["blend"]["parts"])
      EXPECT_TRUE(has_lobe(*ParseModelName(part["model"].get<std::string>()))) << sel["brief"].get<std::string>();
  } else {
    EXPECT_TRUE(has_lobe(chosen)) << sel["brief"].get<std::string>();
  }
}

// --model blend: the material is the weighted sum of its parts (core/blend.h) on every pixel and
// light, its weights are non-negative and sum to 1, and it survives the EXR round trip.
TEST(BlendTest, ABlendIsTheWeightedSumOfItsParts) {
  const testing::Synthetic syn = MakeTexturedGlossy(TexturedGlossySphere());
  FitOptions o = AutoOptions();
  o.auto_model = false;
  o.model = ModelKind::kBlend;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  ASSERT_EQ(r.material.model, "blend");
  const auto sel = r.summary.ToJson()["selection"];
  EXPECT_EQ(sel["chosen"], "blend");
  std::vector<core::BlendPart> spec;
  const std::vector<core::Material> parts = core::SplitBlendMaterial(r.material, &spec);
  ASSERT_GE(parts.size(), 1u);
  ASSERT_LE(int(parts.size()), core::kMaxBlendParts);
  double sum = 0;
  for (const auto& p : spec) {
    EXPECT_GE(p.weight, 0.0);
    EXPECT_FALSE(core::IsBlend(p.model));
    sum += p.weight;
  }
  EXPECT_NEAR(sum, 1.0, 1e-9);
  // The blend scored no worse in CV than each of its parts.
  const auto blend_row = std::find_if(sel["candidates"].begin(), sel["candidates"].end(),
                                      [](const nlohmann::json& c) { return c["model"] == "blend"; });
  ASSERT_NE(blend_row, sel["candidates"].end());
  for (const auto& p : spec) {
    const auto& part_row = Candidate(sel, ModelName(p.model), p.lobe_fit.empty() ? "given" : p.lobe_fit);
    EXPECT_LE((*blend_row)["cv_error"].get<double>(), part_row["cv_error"].get<double>() * 1.02);
  }
  const Reconstructor blend(r.material);
  std::vector<Reconstructor> each;
  for (const auto& m : parts) each.emplace_back(m);
  for (const Eigen::Vector3f& l : {Eigen::Vector3f(0, 0, 1), Eigen::Vector3f(0.6f, -0.3f, 0.74f).normalized()}) {
    const float v[3] = {0, 0, 1};
    for (int y = 0; y < r.material.height(); y += 3)
      for (int x = 0; x < r.material.width(); x += 3) {
        float got[3], want[3] = {0, 0, 0};
        blend.RenderPixel(x, y, l.data(), v, got);
        for (std::size_t k = 0; k < each.size(); ++k) {
          float part[3];
          each[k].RenderPixel(x, y, l.data(), v, part);
          for (int c = 0; c < 3; ++c) want[c] += float(spec[k].weight) * part[c];
        }
        for (int c = 0; c < 3; ++c) ASSERT_FLOAT_EQ(got[c], want[c]) << x << "," << y;
      }
  }
  // On lights it never saw, the blend is about as good as the best single model auto picks.
  const FitResult single = FitLoaded(syn.dataset, syn.stack, syn.mask, AutoOptions());
  EXPECT_LT(r.summary.held_out.Rmse8(), 1.1 * single.summary.held_out.Rmse8()) << r.summary.BriefReport() << "\n"
                                                                               << single.summary.BriefReport();
}

// --model auto on an exactly Lambertian scene: the blend is scored, and not taken, since it is
// not clearly below lambert (SelectOptions::blend_min_gain).
TEST(BlendTest, AutoScoresTheBlendButTakesItOnlyWhenClearlyBetter) {
  const testing::Synthetic syn = MakeLambert(LambertSphere());
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, AutoOptions());
  const auto sel = r.summary.ToJson()["selection"];
  bool scored = false;
  for (const auto& c : sel["candidates"])
    if (c["model"] == "blend") {
      scored = true;
      EXPECT_TRUE(c.contains("parts"));
      EXPECT_FALSE(c["chosen"].get<bool>());
      EXPECT_NE(c["dropped_reason"].get<std::string>().find("not clearly below"), std::string::npos)
          << c["dropped_reason"];
    }
  EXPECT_TRUE(scored) << sel["brief"].get<std::string>();
  EXPECT_NE(sel["chosen"], "blend");
}

TEST(BlendTest, AMalformedBlendIsRefusedNamingTheFile) {
  core::Material m(2, 2, {"mask", "normal.x", "normal.y", "normal.z"});
  m.model = "blend";
  m.source = "bad.exr";
  auto message = [&] {
    try {
      Reconstructor r(m);
    } catch (const core::InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message().find("bad.exr"), std::string::npos) << message();
  EXPECT_NE(message().find("'blend'.'parts'"), std::string::npos) << message();
  m.params["blend"] = {{"parts", {{{"model", "lambert"}, {"weight", 0.5}, {"params", nlohmann::json::object()}}}}};
  EXPECT_NE(message().find("sum to"), std::string::npos) << message();
  m.params["blend"]["parts"][0]["weight"] = 1.0;
  EXPECT_NE(message().find("b0.albedo.R"), std::string::npos) << message();  // the part's channels are missing
  m.params["blend"]["parts"][0]["model"] = "blend";
  EXPECT_NE(message().find("cannot be a part"), std::string::npos) << message();
}

// bench loo's auto rows choose the decoding of an untagged 8-bit set for every predicted light,
// as photorig fit --decode auto does: a Lambertian scene stored as linear codes is fitted on
// them, the same scene stored as sRGB codes is not.
TEST(SelectTest, LeaveOneOutChoosesTheDecodingAsTheFitDoes) {
  const auto tmp = std::filesystem::temp_directory_path() / ("photorig-loo-decode-" + std::to_string(getpid()));
  for (bool stored_linear : {true, false}) {
    SyntheticOptions so = LambertSphere();
    so.lights = 12;
    const testing::Synthetic syn = MakeLambert(so);
    const auto dir = testing::WriteSyntheticSet(
        syn, tmp / (stored_linear ? "linear" : "srgb"), ".png", 8, testing::MaskFile::kWhenPartial,
        stored_linear ? core::WriteOptions::Encode::kLinear : core::WriteOptions::Encode::kSrgb);
    const core::Dataset dataset = core::OpenDataset(dir / "set.lp");
    core::OpenDatasetOptions lin;
    lin.decode = core::ReadOptions::Decode::kLinear;
    const core::Dataset linear = core::OpenDataset(dir / "set.lp", lin);
    FitOptions auto_fit;
    auto_fit.auto_model = true;
    ASSERT_TRUE(DecodeIsAChoice(dataset, auto_fit));
    LooOptions o;
    o.models = {"auto", "lambert"};
    o.every = 12;  // light 0
    o.cv_pixels = 400;
    o.threads = 2;
    const LooSummary s = RunLoo(dataset, o, {}, &linear);
    ASSERT_EQ(s.selections.size(), 1u);
    for (const auto& e : s.selections) {
      EXPECT_EQ(e.at("decode"), stored_linear ? "linear" : "srgb") << e.at("decode_why");
      EXPECT_NE(e.at("decode_why").get<std::string>().find("codes won"), std::string::npos);
    }
    // In file codes the auto row is then at least as good as lambert fitted on the sRGB decoding.
    ASSERT_EQ(s.models.size(), 2u);
    if (stored_linear) {
      EXPECT_LT(s.models[0].stats.RmseCode(), s.models[1].stats.RmseCode());
    }
    // Without the linear copy nothing is chosen: the rows stay in the given decoding.
    o.models = {"auto"};
    const LooSummary plain = RunLoo(dataset, o);
    ASSERT_EQ(plain.selections.size(), 1u);
    EXPECT_FALSE(plain.selections[0].contains("decode"));
  }
  std::filesystem::remove_all(tmp);
}

TEST(SelectTest, TheDecodeWithTheLowerErrorInFileCodesWins) {
  auto result = [](const std::string& model, double code, double se) {
    FitResult r;
    nlohmann::json c = {
        {"chosen", true}, {"cv", {{"rmse_code8", code}}}, {"cv_error", code}, {"cv_se", se}, {"model", model}};
    r.summary.selection =
        FitSummary::Selection{{{"chosen", model}, {"candidates", nlohmann::json::array({c})}}, "", ""};
    return r;
  };
  // Linear lower by 5%: linear.
  DecodeChoice choice = CompareDecodes(result("ptm-lrgb", 10.0, 1.0), result("phong+srf", 9.5, 1.0), 0.01);
  nlohmann::json j = choice.ToJson();
  EXPECT_TRUE(choice.linear);
  EXPECT_EQ(j["chosen"], "linear");
  EXPECT_EQ(j["candidates"].size(), 2u);
  EXPECT_EQ(j["other_selection"]["chosen"], "ptm-lrgb");
  // Within the tolerance: sRGB, the convention, stays.
  choice = CompareDecodes(result("ptm-lrgb", 10.0, 1.0), result("phong+srf", 9.95, 1.0), 0.01);
  j = choice.ToJson();
  EXPECT_FALSE(choice.linear);
  EXPECT_EQ(j["chosen"], "srgb");
  // A blend chosen in one decoding is judged by that decoding's best single model: an sRGB blend
  // at 9.0 whose best single model is at 10.0 loses to a linear single model at 9.5.
  FitResult with_blend = result("blend", 9.0, 1.0);
  nlohmann::json single = {{"chosen", false},  {"cv", {{"rmse_code8", 10.0}}}, {"cv_error", 10.0},
                           {"cv_se", 1.0},     {"model", "lambert"},           {"eligible", true},
                           {"rejected", false}};
  with_blend.summary.selection->table["candidates"].push_back(single);
  choice = CompareDecodes(with_blend, result("phong+srf", 9.5, 1.0), 0.01);
  j = choice.ToJson();
  EXPECT_TRUE(choice.linear) << j["why"];
  EXPECT_NE(j["why"].get<std::string>().find("lambert (the best single model"), std::string::npos) << j["why"];
}

}  // namespace
}  // namespace photorig::fit
