// Ground-truth recovery: synthetic stacks with known kd, ks, n, s maps and normals, with
// noise, are recovered within named tolerances.
#include <gtest/gtest.h>

#include <cmath>

#include "fit/fit.h"
#include "tests/fit/synthetic.h"
#include "tests/testing/testing.h"

namespace photorig::fit {
namespace {

using testing::MakeSynthetic;
using testing::SyntheticOptions;

constexpr double kLobeRelTol = 0.05;         // kd, ks within 5 % (noise 0.002)
constexpr double kExponentRelTol = 0.10;     // n within 10 %
constexpr double kSRmsTol = 0.01;            // s maps: RMS error (radiance units)
constexpr double kNormalMeanDegTol = 2.0;    // PS normals, mean angular error
constexpr double kHeldOutRelMseTol = 0.002;  // exact-model data: held-out rel MSE < 0.2 %

FitOptions Options(ModelKind model, NormalsOptions::Mode normals) {
  FitOptions o;
  o.model = model;
  o.normals.mode = normals;
  o.threads = 2;
  o.holdout = 5;
  o.fit_metrics_stride = 1;
  return o;
}

TEST(GroundTruthTest, PaperModelRecoversLobeAndResidualOnAFlatSample) {
  SyntheticOptions so;
  so.s_amplitude = 0.04;
  so.noise = 0.002;
  const auto syn = MakeSynthetic(so);
  const FitResult r =
      FitLoaded(syn.dataset, syn.stack, syn.mask, Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat));
  const auto lobe = BlinnPhongParams::FromJson(r.material.params, "test");
  ASSERT_TRUE(lobe.lobe) << r.summary.ToJson()["lobe"].dump();
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(lobe.kd[c], so.kd[c], kLobeRelTol * so.kd[c]) << "channel " << c;
    EXPECT_NEAR(lobe.ks[c], so.ks[c], kLobeRelTol * so.ks[c]) << "channel " << c;
    EXPECT_NEAR(lobe.n[c], so.n, kExponentRelTol * so.n) << "channel " << c;
  }
  double se = 0;
  int64_t count = 0;
  const int first = r.material.RequireChannel("s.R.x");
  for (int y = 0; y < so.height; ++y)
    for (int x = 0; x < so.width; ++x)
      for (int c = 0; c < 3; ++c)
        for (int a = 0; a < 3; ++a) {
          const double d = r.material.at(x, y, first + 3 * c + a) - syn.s[c][std::size_t(y) * so.width + x][a];
          se += d * d;
          ++count;
        }
  EXPECT_LT(std::sqrt(se / count), kSRmsTol);
  EXPECT_LT(r.summary.held_out.RelMse(), kHeldOutRelMseTol);
  // The paper model beats the lobe alone on data with a residual.
  const FitResult phong =
      FitLoaded(syn.dataset, syn.stack, syn.mask, Options(ModelKind::kPhong, NormalsOptions::Mode::kFlat));
  EXPECT_LT(r.summary.held_out.RelMse(), phong.summary.held_out.RelMse());
}

TEST(GroundTruthTest, PhotometricStereoRecoversSphereNormalsAndAutoPicksThem) {
  SyntheticOptions so;
  so.sphere = true;
  so.width = so.height = 64;
  so.ks[0] = so.ks[1] = so.ks[2] = 0.15;
  so.n = 60;
  so.noise = 0.002;
  const auto syn = MakeSynthetic(so);
  const FitResult r =
      FitLoaded(syn.dataset, syn.stack, syn.mask, Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kAuto));
  EXPECT_EQ(r.summary.ToJson()["normals"]["used"], "ps") << r.summary.ToJson()["normals"].dump();
  double sum = 0;
  int64_t count = 0;
  for (int64_t p = 0; p < r.inputs.pixels(); ++p) {
    if (!syn.mask[p]) continue;
    const float* n = r.inputs.NormalAt(p);
    const double dot =
        std::clamp(n[0] * syn.normals[p].x() + n[1] * syn.normals[p].y() + n[2] * syn.normals[p].z(), -1.0, 1.0);
    sum += std::acos(dot) * 180 / M_PI;
    ++count;
  }
  EXPECT_LT(sum / count, kNormalMeanDegTol);
  EXPECT_LT(r.summary.held_out.RelMse(), 0.01);
}

TEST(GroundTruthTest, AutoKeepsFlatNormalsOnAFlatSample) {
  SyntheticOptions so;
  so.noise = 0.004;
  const auto syn = MakeSynthetic(so);
  const FitResult r =
      FitLoaded(syn.dataset, syn.stack, syn.mask, Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kAuto));
  EXPECT_EQ(r.summary.ToJson()["normals"]["used"], "flat") << r.summary.ToJson()["normals"].dump();
  EXPECT_FALSE(r.summary.ToJson()["normals"]["reason"].get<std::string>().empty());
}

TEST(GroundTruthTest, PooledLobeFitRecoversTheLobeOnASphereWithKnownNormals) {
  SyntheticOptions so;
  so.sphere = true;
  so.width = so.height = 64;
  so.noise = 0.002;
  const auto syn = MakeSynthetic(so);
  FitInputs in = PrepareInputs(syn.dataset, syn.stack, syn.mask);
  for (int64_t p = 0; p < in.pixels(); ++p)
    for (int a = 0; a < 3; ++a) in.normals[3 * p + a] = float(syn.normals[p][a]);
  in.flat_normals = false;
  std::vector<int> all(syn.dataset.size());
  for (int k = 0; k < syn.dataset.size(); ++k) all[k] = k;
  for (auto mode : {LobeFitOptions::Mode::kPooled, LobeFitOptions::Mode::kPaper}) {
    LobeFitOptions lo;
    lo.mode = mode;
    lo.sample_pixels = 800;
    const LobeFitSummary s = FitLobe(in, all, lo);
    ASSERT_TRUE(s.params.lobe) << s.BriefReport();
    for (int c = 0; c < 3; ++c) {
      EXPECT_NEAR(s.params.kd[c], so.kd[c], kLobeRelTol * so.kd[c]) << s.BriefReport();
      EXPECT_NEAR(s.params.ks[c], so.ks[c], kLobeRelTol * so.ks[c]) << s.BriefReport();
      EXPECT_NEAR(s.params.n[c], so.n, kExponentRelTol * so.n) << s.BriefReport();
    }
  }
}

TEST(GroundTruthTest, PerChannelExponentsAreRecovered) {
  // Channel-specific n via a custom shader.
  SyntheticOptions so;
  so.noise = 0.001;
  const double ns[3] = {10, 40, 160};
  so.shade = [&](int, int, int, const Eigen::Vector3d& l) {
    Eigen::Vector3d rgb;
    const Eigen::Vector3d n = Eigen::Vector3d::UnitZ(), v = Eigen::Vector3d::UnitZ();
    for (int c = 0; c < 3; ++c) rgb[c] = core::BlinnPhong<double>(n, l, v, so.kd[c], so.ks[c], ns[c]);
    return rgb;
  };
  const auto syn = MakeSynthetic(so);
  FitOptions o = Options(ModelKind::kPhong, NormalsOptions::Mode::kFlat);
  o.lobe.shared_exponent = false;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
  const auto lobe = BlinnPhongParams::FromJson(r.material.params, "test");
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(lobe.n[c], ns[c], kExponentRelTol * ns[c]) << "channel " << c;
}

// Data that IS a PTM (or an HSH) is fitted exactly by that model.
TEST(GroundTruthTest, LinearBaselinesRecoverTheirOwnModels) {
  for (ModelKind kind : {ModelKind::kPtm, ModelKind::kHsh2, ModelKind::kHsh3, ModelKind::kPtmLrgb}) {
    SyntheticOptions so;
    so.lights = 30;
    so.u16 = false;
    so.shade = [&](int x, int y, int, const Eigen::Vector3d& l) {
      const float lf[3] = {float(l.x()), float(l.y()), float(l.z())};
      float b[9];
      const int m = LinearBasis(kind, lf, b);
      Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
      for (int c = 0; c < 3; ++c) {
        const double tint = kind == ModelKind::kPtmLrgb ? 0.6 + 0.2 * c : 1.0;
        for (int j = 0; j < m; ++j) {
          // The constant term (PTM: last, HSH: first) keeps the data positive (no clipping).
          const int constant = (kind == ModelKind::kPtm || kind == ModelKind::kPtmLrgb) ? m - 1 : 0;
          const double scale = kind == ModelKind::kPtm || kind == ModelKind::kPtmLrgb ? 1.0 : 0.4;
          const double a = kind == ModelKind::kPtmLrgb
                               ? (j == constant ? 0.3 : 0.05 * std::sin(j + 1.0))
                               : 0.04 * std::sin(j + 3 * c + 0.1 * x + 0.07 * y) + (j == constant ? 0.3 / scale : 0.0);
          rgb[c] += tint * a * b[j];
        }
      }
      return rgb;
    };
    const auto syn = MakeSynthetic(so);
    FitOptions o = Options(kind, NormalsOptions::Mode::kFlat);
    o.linear.lambda = 1e-9;
    const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
    EXPECT_LT(r.summary.fit.RelMse(), 1e-6) << ModelName(kind) << ": " << r.summary.BriefReport();
    EXPECT_LT(r.summary.held_out.RelMse(), 1e-5) << ModelName(kind) << ": " << r.summary.BriefReport();
  }
}

TEST(GroundTruthTest, SixteenBitAndFloatStacksAgree) {
  SyntheticOptions so;
  so.s_amplitude = 0.03;
  const auto a = MakeSynthetic(so);
  so.u16 = false;
  const auto b = MakeSynthetic(so);
  const auto o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  const FitResult ra = FitLoaded(a.dataset, a.stack, a.mask, o), rb = FitLoaded(b.dataset, b.stack, b.mask, o);
  EXPECT_NEAR(ra.summary.held_out.RelMse(), rb.summary.held_out.RelMse(), 1e-4);
}

// The paper's residual stage has a vectorised kernel for directional lights and an
// orthographic view; a per-pixel view of (0,0,1) everywhere takes the general kernel on the
// same numbers. Both must give the same s maps and conditioning (same sums, same order).
// A flat sample takes the kernel's per-light shortcut (N·L, N·H and the lobe once per light).
TEST(GroundTruthTest, ResidualFastKernelMatchesTheGeneralOne) {
  for (const bool sphere : {true, false})
    for (const bool u16 : {true, false}) {
      SyntheticOptions so;
      so.sphere = sphere;  // sphere: varied normals, attached shadows, a disc mask (runs of every length)
      so.width = 301;      // a run longer than the kernel's 256-pixel tile
      so.height = 37;
      so.s_amplitude = 0.03;
      so.noise = 0.002;
      so.u16 = u16;
      const auto syn = MakeSynthetic(so);
      FitOptions o = Options(ModelKind::kPhongSrf, sphere ? NormalsOptions::Mode::kPs : NormalsOptions::Mode::kFlat);
      const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
      ASSERT_TRUE(r.summary.ToJson().contains("lobe"));
      const auto lobe = BlinnPhongParams::FromJson(r.material.params, "test");
      FitInputs general = r.inputs;
      general.per_pixel_view = true;
      general.views.assign(3 * general.pixels(), 0.0f);
      for (int64_t p = 0; p < general.pixels(); ++p) general.views[3 * p + 2] = 1.0f;
      LinearFitOptions lo;
      lo.threads = 2;
      core::Material fast = NewMaterial(ModelKind::kPhongSrf, r.inputs);
      core::Material slow = NewMaterial(ModelKind::kPhongSrf, general);
      const LinearFitSummary sf = FitLinear(r.inputs, r.fit_lights, &lobe, lo, &fast);
      const LinearFitSummary ss = FitLinear(general, r.fit_lights, &lobe, lo, &slow);
      EXPECT_EQ(sf.weighted_samples, ss.weighted_samples);
      EXPECT_EQ(sf.no_data_pixels, ss.no_data_pixels);
      EXPECT_GT(sf.weighted_samples, 0);
      for (const char* name : {"s.R.x", "s.G.y", "s.B.z", "cond"}) {
        const int c = fast.RequireChannel(name);
        double worst = 0;
        for (int y = 0; y < fast.height(); ++y)
          for (int x = 0; x < fast.width(); ++x)
            worst = std::max(worst, double(std::fabs(fast.at(x, y, c) - slow.at(x, y, c))));
        EXPECT_LT(worst, 1e-5) << name << (u16 ? " (16-bit)" : " (float)") << (sphere ? " sphere" : " flat");
      }
    }
}

}  // namespace
}  // namespace photorig::fit

namespace photorig::fit {
namespace {

// The EXR round trip (channels come back sorted by name) renders exactly what was fitted.
TEST(GroundTruthTest, SavedMaterialsRenderLikeFittedOnes) {
  SyntheticOptions so;
  so.s_amplitude = 0.03;
  so.width = 20;
  so.height = 16;
  const auto syn = MakeSynthetic(so);
  ::photorig::testing::TempDir tmp;
  for (ModelKind kind : {ModelKind::kPhongSrf, ModelKind::kPhong, ModelKind::kPtm, ModelKind::kPtmLrgb,
                         ModelKind::kHsh2, ModelKind::kHsh3}) {
    FitOptions o;
    o.model = kind;
    o.normals.mode = NormalsOptions::Mode::kFlat;
    const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
    const auto path = tmp / (std::string("m") + std::to_string(int(kind)) + ".exr");
    core::WriteMaterial(path, r.material);
    const core::Material back = core::ReadMaterial(path);
    EXPECT_EQ(back.model, r.material.model);
    const Reconstructor a(r.material), b(back);
    const float l[3] = {0.3f, -0.2f, 0.932737905f}, v[3] = {0, 0, 1};
    for (int y = 0; y < so.height; y += 3)
      for (int x = 0; x < so.width; x += 3) {
        float ra[3], rb[3];
        a.RenderPixel(x, y, l, v, ra);
        b.RenderPixel(x, y, l, v, rb);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(ra[c], rb[c], 1e-6f) << ModelName(kind) << " at " << x << "," << y;
      }
  }
}

}  // namespace
}  // namespace photorig::fit
