// The extended models (fit/extended_models.h): the anisotropic Ward lobe (core/ward.h) and
// several Blinn-Phong lobes with a per-pixel label. Physics of the Ward formula, derivatives of
// its Ceres functor against numeric ones (GradientChecker), recovery of a known lobe, of a known
// number of materials, and the save → load → render round trip.
#include "fit/extended_models.h"

#include <ceres/ceres.h>
#include <ceres/gradient_checker.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/capture_set.h"
#include "core/image_io.h"
#include "core/ward.h"
#include "fit/fit.h"
#include "tests/fit/synthetic.h"
#include "tests/testing/testing.h"

namespace photorig::fit {
namespace {

using testing::MakeSynthetic;
using testing::SyntheticOptions;

constexpr double kPi = 3.14159265358979323846;

// A flat brushed sample: anisotropic Ward lobe, axis at 30°.
constexpr double kAx = 0.30, kAy = 0.08, kPhi = 30 * kPi / 180;
constexpr double kKd[3] = {0.20, 0.15, 0.10}, kKs[3] = {0.50, 0.50, 0.45};

testing::Synthetic MakeBrushed(int lights = 60, double noise = 0.001) {
  SyntheticOptions so;
  so.width = 24, so.height = 20;
  so.lights = lights;
  so.noise = noise;
  so.min_elevation_deg = 20;
  so.shade = [](int, int, int, const Eigen::Vector3d& l) {
    const double n[3] = {0, 0, 1}, v[3] = {0, 0, 1};
    Eigen::Vector3d rgb;
    for (int c = 0; c < 3; ++c) rgb[c] = core::Ward<double>(n, l.data(), v, kKd[c], kKs[c], kAx, kAy, kPhi);
    return rgb;
  };
  return MakeSynthetic(so);
}

// Two materials side by side: a glossy reddish lobe (left) and a broad bluish one (right).
testing::Synthetic MakeTwoMaterials() {
  SyntheticOptions so;
  so.width = 32, so.height = 24;
  so.lights = 40;
  so.noise = 0.001;
  so.shade = [w = so.width](int x, int, int, const Eigen::Vector3d& l) {
    const Eigen::Vector3d n = Eigen::Vector3d::UnitZ(), v = Eigen::Vector3d::UnitZ();
    const bool left = x < w / 2;
    const double kd[3] = {left ? 0.45 : 0.10, left ? 0.15 : 0.20, left ? 0.10 : 0.40};
    Eigen::Vector3d rgb;
    for (int c = 0; c < 3; ++c)
      rgb[c] = core::BlinnPhong<double>(n, l, v, kd[c], left ? 0.6 : 0.15, left ? 120.0 : 6.0);
    return rgb;
  };
  return MakeSynthetic(so);
}

FitOptions Named(ModelKind kind) {
  FitOptions o;
  o.model = kind;
  o.normals.mode = NormalsOptions::Mode::kFlat;
  o.threads = 2;
  o.holdout = 5;
  return o;
}

TEST(WardTest, IsReciprocalAndNonNegative) {
  const double n[3] = {0.1, -0.2, std::sqrt(1 - 0.05)};
  const double a[3] = {0.3, 0.2, std::sqrt(1 - 0.13)}, b[3] = {-0.5, 0.1, std::sqrt(1 - 0.26)};
  // Ward's BRDF is f / (N·L); reciprocity: f(a → b)/(N·a) = f(b → a)/(N·b).
  const double fab = core::Ward<double>(n, a, b, 0.0, 1.0, 0.1, 0.4, 0.7);
  const double fba = core::Ward<double>(n, b, a, 0.0, 1.0, 0.1, 0.4, 0.7);
  EXPECT_GT(fab, 0.0);
  EXPECT_NEAR(fab / core::Dot3(n, a), fba / core::Dot3(n, b), 1e-12);
  const double below[3] = {0, 0.6, -0.8};
  EXPECT_EQ(core::Ward<double>(n, below, b, 0.3, 1.0, 0.1, 0.4, 0.7), 0.0);
}

TEST(WardTest, IsotropicLimitIsCloseToBlinnPhong) {
  // α² = 2/n: near the mirror direction the two lobes agree to a few percent of the peak.
  const double n = 200, alpha = std::sqrt(2.0 / n);
  const double nrm[3] = {0, 0, 1}, v[3] = {0, 0, 1};
  for (double deg : {0.0, 3.0, 6.0}) {
    const double t = 2 * deg * kPi / 180;  // light angle for a half-vector angle `deg`
    const double l[3] = {std::sin(t), 0, std::cos(t)};
    const double ward = core::Ward<double>(nrm, l, v, 0.0, 1.0, alpha, alpha, 0.3);
    const double phong = core::BlinnPhong<double>(nrm, l, v, 0.0, 1.0, n);
    EXPECT_NEAR(ward / std::sqrt(l[2]), phong, 0.05) << deg;
  }
}

TEST(WardTest, AxisAngleStretchesTheHighlight) {
  const double nrm[3] = {0, 0, 1}, v[3] = {0, 0, 1};
  const double t = 0.2;
  const double along[3] = {std::sin(t), 0, std::cos(t)}, across[3] = {0, std::sin(t), std::cos(t)};
  // αx > αy along x (φ = 0): the highlight extends further along x.
  EXPECT_GT(core::Ward<double>(nrm, along, v, 0.0, 1.0, 0.3, 0.05, 0.0),
            10 * core::Ward<double>(nrm, across, v, 0.0, 1.0, 0.3, 0.05, 0.0));
  // φ = 90° swaps the axes.
  EXPECT_NEAR(core::Ward<double>(nrm, along, v, 0.0, 1.0, 0.3, 0.05, kPi / 2),
              core::Ward<double>(nrm, across, v, 0.0, 1.0, 0.3, 0.05, 0.0), 1e-9);
}

// The precomputed samples of three pixels of a curved patch under one light (the cost's mean).
struct WardPatch {
  std::vector<WardSample> samples;
  double nl_sum = 0;
  int count = 0;
};
WardPatch MakePatch(const float* n, const float* l, const float* v, int pixels) {
  WardPatch p;
  p.count = pixels;
  for (int i = 0; i < pixels; ++i) {
    WardSample w;
    double nl = 0;
    if (MakeWardSample(n + 3 * i, l + 3 * i, v + 3 * i, &w, &nl)) p.samples.push_back(w);
    p.nl_sum += nl;
  }
  return p;
}
WardCost CostOf(const WardPatch& p, bool aniso) {
  WardCost f;
  f.samples = p.samples.data();
  f.samples_count = int(p.samples.size());
  f.count = p.count;
  f.mean_n_dot_l = p.nl_sum / p.count;
  f.anisotropic = aniso;
  return f;
}

TEST(WardTest, CostDerivativesMatchNumericOnes) {
  // Three pixels of a curved patch, one light.
  const float n[9] = {0, 0, 1, 0.2f, 0, 0.9797959f, 0, -0.3f, 0.9539392f};
  const float l[9] = {0.3f, 0.2f, 0.9327379f, 0.3f, 0.2f, 0.9327379f, 0.3f, 0.2f, 0.9327379f};
  const float v[9] = {0, 0, 1, 0, 0, 1, 0, 0, 1};
  const WardPatch patch = MakePatch(n, l, v, 3);
  ASSERT_EQ(patch.samples.size(), 3u);
  for (bool aniso : {true, false}) {
    auto* f = new WardCost(CostOf(patch, aniso));
    f->target[0] = 0.2, f->target[1] = 0.3, f->target[2] = 0.1;
    ceres::AutoDiffCostFunction<WardCost, 3, 3, 3, 3> cost(f);
    ceres::NumericDiffOptions nd;
    ceres::GradientChecker checker(&cost, static_cast<const std::vector<const ceres::Manifold*>*>(nullptr), nd);
    double kd[3] = {0.2, 0.3, 0.1}, ks[3] = {0.5, 0.4, 0.3};
    double shape[3] = {core::WardParameterFromAlpha(0.15), core::WardParameterFromAlpha(0.35), 0.4};
    const double* params[3] = {kd, ks, shape};
    ceres::GradientChecker::ProbeResults results;
    EXPECT_TRUE(checker.Probe(params, 1e-6, &results)) << results.error_log;
  }
}

// A random unit vector with z >= min_z (rejection sampling in the unit ball).
void RandomUnit(std::mt19937& rng, float min_z, float* p) {
  std::uniform_real_distribution<float> u(-1, 1);
  do {
    p[0] = u(rng), p[1] = u(rng), p[2] = u(rng);
  } while (p[2] < min_z || p[0] * p[0] + p[1] * p[1] + p[2] * p[2] > 1 ||
           p[0] * p[0] + p[1] * p[1] + p[2] * p[2] < 0.01f);
  const float r = std::sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]);
  for (int a = 0; a < 3; ++a) p[a] /= r;
}

TEST(WardTest, WrittenOutJacobianMatchesAutodiff) {
  // EvaluateWardCost (the solves' cost) against WardCost's autodiff, value and Jacobian, at
  // random parameters over the whole range of α and φ, both models, on 64 random pixels
  // (including a normal along the tangent, which takes the perpendicular axis).
  std::mt19937 rng(11);
  const int pixels = 64;
  std::vector<float> n(3 * pixels), l(3 * pixels), v(3 * pixels);
  auto unit = [&](float* p, float min_z) { RandomUnit(rng, min_z, p); };
  for (int i = 0; i < pixels; ++i) unit(&n[3 * i], 0.3f), unit(&l[3 * i], 0.05f), unit(&v[3 * i], 0.2f);
  n[0] = 0.6f, n[1] = 0, n[2] = 0.8f;  // along φ = 0's tangent
  const WardPatch patch = MakePatch(n.data(), l.data(), v.data(), pixels);
  ASSERT_GT(patch.samples.size(), 40u);
  std::uniform_real_distribution<double> shape_u(-6, 6), phi_u(0, kPi), k_u(0, 2);
  int compared = 0;
  for (bool aniso : {true, false})
    for (int trial = 0; trial < 50; ++trial) {
      WardCost f = CostOf(patch, aniso);
      f.target[0] = 0.2, f.target[1] = 0.3, f.target[2] = 0.1;
      double kd[3] = {k_u(rng), k_u(rng), k_u(rng)}, ks[3] = {k_u(rng), k_u(rng), k_u(rng)};
      double shape[3] = {shape_u(rng), shape_u(rng), trial == 0 ? 0.0 : phi_u(rng)};
      const double* params[3] = {kd, ks, shape};
      double r_auto[3], j_auto[3][9], r[3], j[3][9];
      double* jac_auto[3] = {j_auto[0], j_auto[1], j_auto[2]};
      ceres::AutoDiffCostFunction<WardCost, 3, 3, 3, 3> autodiff(new WardCost(f));
      ASSERT_TRUE(autodiff.Evaluate(params, r_auto, jac_auto));
      EvaluateWardCost(f, kd, ks, shape, r, j[0], j[1], j[2]);
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(r[c], r_auto[c], 1e-12 * (1 + std::abs(r_auto[c])));
      for (int b = 0; b < 3; ++b)
        for (int e = 0; e < 9; ++e) {
          EXPECT_NEAR(j[b][e], j_auto[b][e], 1e-9 * (1 + std::abs(j_auto[b][e]))) << "block " << b << " entry " << e;
          ++compared;
        }
    }
  EXPECT_GT(compared, 2000);
}

TEST(WardTest, PrecomputedCostMatchesTheFormula) {
  // The fit's rearranged cost (WardSample) against core::Ward, the one formula, on random
  // normals, lights and views, including lights below the horizon and a normal along the axis.
  std::mt19937 rng(7);
  const int pixels = 64;
  std::vector<float> n(3 * pixels), l(3 * pixels), v(3 * pixels);
  auto unit = [&](float* p, float min_z) { RandomUnit(rng, min_z, p); };
  for (int i = 0; i < pixels; ++i) unit(&n[3 * i], 0.3f), unit(&l[3 * i], -0.5f), unit(&v[3 * i], 0.2f);
  // Pixel 0: normal exactly along the tangent axis of φ = 0 (the frame's fall-back axis).
  n[0] = 1, n[1] = 0, n[2] = 0;
  l[0] = 0.8f, l[1] = 0, l[2] = 0.6f;
  const WardPatch patch = MakePatch(n.data(), l.data(), v.data(), pixels);
  for (const double phi : {0.0, 0.4, 2.0}) {
    for (const bool aniso : {true, false}) {
      const double kd[3] = {0.2, 0.3, 0.1}, ks[3] = {0.5, 0.4, 0.3};
      const double shape[3] = {core::WardParameterFromAlpha(0.12), core::WardParameterFromAlpha(0.4), phi};
      const double ax = core::WardAlphaFromParameter(shape[0]);
      const double ay = aniso ? core::WardAlphaFromParameter(shape[1]) : ax;
      double expected[3] = {0, 0, 0};
      for (int i = 0; i < pixels; ++i) {
        const double nn[3] = {n[3 * i], n[3 * i + 1], n[3 * i + 2]}, ll[3] = {l[3 * i], l[3 * i + 1], l[3 * i + 2]},
                     vv[3] = {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
        for (int c = 0; c < 3; ++c) expected[c] += core::Ward<double>(nn, ll, vv, kd[c], ks[c], ax, ay, phi) / pixels;
      }
      WardCost f = CostOf(patch, aniso);
      double r[3];
      ASSERT_TRUE(f(kd, ks, shape, r));
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(r[c], expected[c], 1e-12 + 1e-9 * expected[c]) << phi << " " << aniso;
    }
  }
}

TEST(WardTest, FitRecoversAKnownAnisotropicLobe) {
  const testing::Synthetic syn = MakeBrushed(60, 0.0005);
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, Named(ModelKind::kWardSrf));
  const WardParams w = WardParams::FromJson(r.material.params, "material");
  EXPECT_NEAR(w.alpha_x, kAx, 0.03);
  EXPECT_NEAR(w.alpha_y, kAy, 0.01);
  EXPECT_NEAR(w.phi, kPhi, 3 * kPi / 180);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(w.kd[c], kKd[c], 0.02);
  EXPECT_LT(r.summary.held_out.RelMse(), 2e-4);
  // One isotropic Blinn-Phong lobe cannot: the paper's model is far worse on held-out lights.
  const FitResult paper = FitLoaded(syn.dataset, syn.stack, syn.mask, Named(ModelKind::kPhongSrf));
  EXPECT_GT(paper.summary.held_out.RelMse(), 5 * r.summary.held_out.RelMse());
}

// On a curved sample the observations are pooled (each sampled pixel under each light, with its
// own N): a brushed sphere with its true normals gives back its lobe, and WardFitOptions' kAuto
// picks the pooled observations there (the paper's image means on the same sphere are counted).
TEST(WardTest, PooledObservationsRecoverTheLobeOfACurvedSample) {
  SyntheticOptions so;
  so.width = 40, so.height = 40;
  so.sphere = true;
  so.lights = 60;
  so.noise = 0.0005;
  so.min_elevation_deg = 20;
  const double cx = so.width / 2.0, cy = so.height / 2.0, r = so.width / 2.0 - 1;
  so.shade = [=](int x, int y, int, const Eigen::Vector3d& l) {
    const double u = (x + 0.5 - cx) / r, v = -(y + 0.5 - cy) / r;
    const double n[3] = {u, v, std::sqrt(std::max(0.0, 1 - u * u - v * v))}, view[3] = {0, 0, 1};
    Eigen::Vector3d rgb;
    for (int c = 0; c < 3; ++c) rgb[c] = core::Ward<double>(n, l.data(), view, kKd[c], kKs[c], kAx, kAy, kPhi);
    return rgb;
  };
  const testing::Synthetic syn = MakeSynthetic(so);
  FitInputs in = PrepareInputs(syn.dataset, syn.stack, syn.mask);
  for (int64_t p = 0; p < in.pixels(); ++p)
    for (int a = 0; a < 3; ++a) in.normals[3 * p + a] = float(syn.normals[p][a]);
  in.flat_normals = false;
  std::vector<int> lights(in.count());
  for (int k = 0; k < in.count(); ++k) lights[k] = k;
  LobeFitOptions lobe;
  lobe.mode = LobeFitOptions::Mode::kPooled;
  const BlinnPhongParams start = FitLobe(in, lights, lobe).params;
  WardFitOptions wo;  // kAuto: pooled on these curved normals
  const WardFitSummary fit = FitWard(in, lights, wo, start);
  EXPECT_GT(fit.observations, in.count()) << "pooled: more observations than lights";
  EXPECT_NEAR(fit.params.alpha_x, kAx, 0.03);
  EXPECT_NEAR(fit.params.alpha_y, kAy, 0.01);
  EXPECT_NEAR(fit.params.phi, kPhi, 5 * kPi / 180);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(fit.params.kd[c], kKd[c], 0.02);
    EXPECT_NEAR(fit.params.ks[c], kKs[c], 0.1);
  }
  wo.mode = LobeFitOptions::Mode::kPaper;
  EXPECT_EQ(FitWard(in, lights, wo, start).observations, in.count());
}

TEST(MultiLobeTest, FindsTwoMaterialsAndTheirLabels) {
  const testing::Synthetic syn = MakeTwoMaterials();
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, Named(ModelKind::kMultiPhongSrf));
  ASSERT_TRUE(r.summary.ToJson().contains("extended"));
  EXPECT_EQ(r.material.params["lobe_count"].get<int>(), 2) << r.summary.ToJson()["extended"].dump();
  const int label = r.material.RequireChannel("label");
  // The two halves get two labels (up to their order).
  int agree = 0, total = 0;
  const float left = r.material.at(2, 2, label);
  for (int y = 0; y < r.material.height(); ++y)
    for (int x = 0; x < r.material.width(); ++x) {
      const bool same = r.material.at(x, y, label) == left;
      agree += same == (x < r.material.width() / 2);
      ++total;
    }
  EXPECT_GE(agree, total * 98 / 100);
  const auto lobes = LobesFromJson(r.material.params, "material");
  ASSERT_EQ(lobes.size(), 2u);
  const int l = int(std::lround(left));
  EXPECT_NEAR(lobes[l].n[0], 120.0, 25.0);
  EXPECT_LT(lobes[1 - l].n[0], 40.0);  // the broad lobe (n = 6; kd·N·L and a broad lobe trade off)
  const FitResult paper = FitLoaded(syn.dataset, syn.stack, syn.mask, Named(ModelKind::kPhongSrf));
  EXPECT_LT(r.summary.held_out.RelMse(), 0.2 * paper.summary.held_out.RelMse());
}

TEST(MultiLobeTest, OneMaterialNeedsOneLobe) {
  const testing::Synthetic syn = MakeBrushed(40, 0.002);  // one material (anisotropic, but uniform)
  FitOptions o = Named(ModelKind::kMultiPhongSrf);
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  EXPECT_EQ(r.material.params["lobe_count"].get<int>(), 1) << r.summary.ToJson()["extended"].dump();
}

TEST(ExtendedModelsTest, SavedMaterialsRenderAsFitted) {
  photorig::testing::TempDir dir;
  for (ModelKind kind : {ModelKind::kWardSrf, ModelKind::kMultiPhongSrf}) {
    const testing::Synthetic syn = kind == ModelKind::kWardSrf ? MakeBrushed(30) : MakeTwoMaterials();
    const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, Named(kind));
    const auto path = dir.path() / (std::string(ModelName(kind)) + ".exr");
    core::WriteMaterial(path, r.material);
    const core::Material back = core::ReadMaterial(path);
    const Reconstructor a(r.material), b(back);
    const float l[3] = {0.3f, -0.2f, 0.9327379f}, v[3] = {0, 0, 1};
    for (int y = 0; y < back.height(); y += 3)
      for (int x = 0; x < back.width(); x += 3) {
        float pa[3], pb[3];
        a.RenderPixel(x, y, l, v, pa);
        b.RenderPixel(x, y, l, v, pb);
        for (int c = 0; c < 3; ++c) EXPECT_FLOAT_EQ(pa[c], pb[c]) << ModelName(kind);
      }
    EXPECT_EQ(BytesPerPixel(kind), kind == ModelKind::kWardSrf ? 52 : 53);
  }
}

TEST(ExtendedModelsTest, OptionsAreValidated) {
  std::string why;
  MultiLobeOptions m;
  EXPECT_TRUE(m.IsValid(&why)) << why;
  m.max_lobes = 5;
  EXPECT_FALSE(m.IsValid(&why));
  WardFitOptions w;
  EXPECT_TRUE(w.IsValid(&why)) << why;
  w.phi_starts = 0;
  EXPECT_FALSE(w.IsValid(&why));
}

TEST(ExtendedModelsTest, AutoChoosesTheLobeTheSampleNeeds) {
  // Brushed sample: ward+srf; two materials: multi-phong+srf (against the paper's model and PTM).
  for (bool brushed : {true, false}) {
    const testing::Synthetic syn = brushed ? MakeBrushed(40, 0.001) : MakeTwoMaterials();
    FitOptions o = Named(ModelKind::kPhongSrf);
    o.auto_model = true;
    o.select.folds = 4;
    o.select.max_pixels = 400;
    o.select.candidates = {ModelKind::kPhongSrf, ModelKind::kPtm, ModelKind::kWardSrf, ModelKind::kMultiPhongSrf};
    const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
    const auto sel = r.summary.ToJson()["selection"];
    EXPECT_EQ(r.summary.model, brushed ? "ward+srf" : "multi-phong+srf") << sel["brief"].get<std::string>();
  }
}

TEST(DarkNoiseTest, TemporalVarianceOfDarkFramesIgnoresTheFixedPattern) {
  photorig::testing::TempDir dir;
  const int w = 40, h = 30;
  const double sigma = 0.01;
  std::mt19937 rng(3);
  std::normal_distribution<double> g(0.0, 1.0);
  core::CaptureSet set;
  set.camera.width = w, set.camera.height = h;
  for (int i = 0; i < 2; ++i) {
    core::CaptureState st;
    st.name = i == 0 ? "dark-start" : "dark-end";
    st.kind = core::StateKind::kDark;
    set.states.push_back(st);
    core::Image img(w, h, 3, 0.0f);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x)
        for (int c = 0; c < 3; ++c)  // fixed pattern (the same in both) + temporal noise
          img.at(x, y, c) = float(0.05 + 0.02 * ((x * 7 + y * 3) % 5) + sigma * g(rng));
    std::filesystem::create_directories(dir.path() / "frames");
    core::WriteOptions wo;
    wo.bits = 16;
    core::WriteImage(dir.path() / "frames" / (st.name + ".png"), img.view(), wo);
    core::CaptureFrame f;
    f.state = i;
    f.file = "frames/" + st.name + ".png";
    set.frames.push_back(f);
  }
  core::WriteCaptureSet(dir.path(), set);
  core::Dataset d;
  d.format = core::DatasetFormat::kCaptureSet;
  d.root = dir.path();
  d.descriptor = dir.path() / "capture.json";
  d.info.width = w, d.info.height = h;
  const DarkNoise dn = EstimateDarkNoise(d, std::vector<uint8_t>(std::size_t(w) * h, 1));
  ASSERT_TRUE(dn.found);
  EXPECT_EQ(dn.frames, 2);
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(std::sqrt(dn.variance[c]), sigma, 0.15 * sigma) << dn.source;
  // Not a capture set: nothing found (the quantisation floor is used).
  d.format = core::DatasetFormat::kLp;
  EXPECT_FALSE(EstimateDarkNoise(d, {}).found);
}

}  // namespace
}  // namespace photorig::fit
