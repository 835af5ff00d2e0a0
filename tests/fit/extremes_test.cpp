// The extremes matrix (issue 3, item 9): grazing and below-horizon lights, n = 1 and 1e4,
// ks = 0, saturated and black pixels, all lights near the normal, three lights, duplicated
// lights, constant images. For every case and every model: every output finite, s bounded,
// and failures reported (lobe dropped, ill-conditioned pixels counted), not hidden.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/image_io.h"
#include "fit/fit.h"
#include "tests/fit/synthetic.h"
#include "tests/testing/testing.h"

namespace photorig::fit {
namespace {

using testing::MakeSynthetic;
using testing::SpiralLights;
using testing::SyntheticOptions;

constexpr double kMaxAbsCoefficient = 50.0;  // no "huge s": regularised solutions stay bounded

struct Case {
  std::string name;
  SyntheticOptions options;
  NormalsOptions::Mode normals = NormalsOptions::Mode::kFlat;
};

std::vector<Case> Cases() {
  std::vector<Case> cases;
  auto base = [] {
    SyntheticOptions o;
    o.width = 24;
    o.height = 20;
    o.s_amplitude = 0.02;
    o.noise = 0.002;
    return o;
  };
  {
    Case c{"grazing_and_below_horizon", base()};
    c.options.directions = SpiralLights(12, 0.5, 80);
    for (int k = 0; k < 4; ++k) c.options.directions.emplace_back(std::cos(k * 1.6), std::sin(k * 1.6), -0.3);
    c.options.directions.emplace_back(1.0, 0.0, 1e-6);
    cases.push_back(c);
  }
  {
    Case c{"n_1", base()};
    c.options.n = 1.0;
    cases.push_back(c);
  }
  {
    Case c{"n_1e4", base()};
    c.options.n = 1e4;
    c.options.directions = SpiralLights(20, 20, 89.5);
    c.options.directions.emplace_back(0, 0, 1);
    cases.push_back(c);
  }
  {
    Case c{"ks_0", base()};
    c.options.ks[0] = c.options.ks[1] = c.options.ks[2] = 0.0;
    c.options.s_amplitude = 0;
    cases.push_back(c);
  }
  {
    Case c{"saturated_and_black", base()};
    c.options.kd[0] = c.options.kd[1] = c.options.kd[2] = 1.4;  // clips to 1 under high lights
    c.options.directions = SpiralLights(16, 2, 85);
    c.options.shade = [](int x, int, int k, const Eigen::Vector3d& l) {
      if (x < 4) return Eigen::Vector3d(0, 0, 0);                              // black columns
      const double f = 1.4 * std::max(0.0, l.z()) + (k % 5 == 0 ? 2.0 : 0.0);  // some saturate
      return Eigen::Vector3d(f, f * 0.9, f * 0.8);
    };
    cases.push_back(c);
  }
  {
    Case c{"all_lights_near_normal", base()};
    c.options.directions = SpiralLights(10, 87, 89.9);
    cases.push_back(c);
  }
  {
    Case c{"three_lights", base()};
    c.options.directions = SpiralLights(3, 30, 70);
    cases.push_back(c);
  }
  {
    Case c{"duplicated_lights", base()};
    const auto one = SpiralLights(2, 40, 60);
    for (int k = 0; k < 8; ++k) c.options.directions.push_back(one[k % 2]);
    cases.push_back(c);
  }
  {
    Case c{"constant_images", base()};
    c.options.shade = [](int, int, int, const Eigen::Vector3d&) { return Eigen::Vector3d(0.5, 0.5, 0.5); };
    cases.push_back(c);
  }
  {
    Case c{"constant_images_ps_normals", base(), NormalsOptions::Mode::kPs};
    c.options.shade = [](int, int, int, const Eigen::Vector3d&) { return Eigen::Vector3d(0.5, 0.5, 0.5); };
    cases.push_back(c);
  }
  return cases;
}

void ExpectFiniteReport(const nlohmann::json& j, const std::string& where) {
  if (j.is_number()) {
    EXPECT_TRUE(std::isfinite(j.get<double>())) << where;
  } else if (j.is_object()) {
    for (const auto& [k, v] : j.items()) ExpectFiniteReport(v, where + "/" + k);
  } else if (j.is_array()) {
    for (std::size_t i = 0; i < j.size(); ++i) ExpectFiniteReport(j[i], where + "/" + std::to_string(i));
  }
}

class ExtremesTest : public ::testing::TestWithParam<int> {};

TEST_P(ExtremesTest, EveryModelStaysFiniteAndReports) {
  const Case c = Cases()[GetParam()];
  const auto syn = MakeSynthetic(c.options);
  for (ModelKind kind : AllModels()) {
    SCOPED_TRACE(c.name + " / " + ModelName(kind));
    FitOptions o;
    o.model = kind;
    o.normals.mode = c.normals;
    o.threads = 2;
    o.holdout = syn.dataset.size() >= 6 ? 3 : 0;
    const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, o);
    const core::Material& m = r.material;
    const std::size_t n = std::size_t(m.width()) * m.height() * m.channels();
    int64_t bad = 0;
    float max_abs = 0;
    for (std::size_t i = 0; i < n; ++i) {
      bad += !std::isfinite(m.data()[i]);
      if (m.channel_names()[i % m.channels()] != "cond") max_abs = std::max(max_abs, std::fabs(m.data()[i]));
    }
    EXPECT_EQ(bad, 0);
    EXPECT_LT(max_abs, kMaxAbsCoefficient);
    ExpectFiniteReport(r.summary.ToJson(), "report");
    EXPECT_TRUE(std::isfinite(r.summary.fit.RelMse()));
    if (kind == ModelKind::kPhongSrf || kind == ModelKind::kPhong) {
      const auto lobe = BlinnPhongParams::FromJson(m.params, "material");
      for (int ch = 0; ch < 3; ++ch) {
        EXPECT_GE(lobe.kd[ch], 0.0);
        EXPECT_GE(lobe.ks[ch], 0.0);
        EXPECT_GE(lobe.n[ch], 1.0);
        EXPECT_LE(lobe.n[ch], 1e4);
      }
      EXPECT_FALSE(r.summary.ToJson()["lobe"]["note"].get<std::string>().empty());
    }
    if (kind == ModelKind::kPhongSrf) {
      // Conditioning is reported: a map in the material and a summary in the report.
      EXPECT_GE(m.FindChannel("cond"), 0);
      EXPECT_TRUE(r.summary.ToJson()["linear"].contains("cond_log10_max"));
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Matrix, ExtremesTest, ::testing::Range(0, static_cast<int>(Cases().size())),
                         [](const ::testing::TestParamInfo<int>& param) { return Cases()[param.param].name; });

TEST(ExtremesReportTest, KsZeroDropsTheLobeAndSaysSo) {
  SyntheticOptions o;
  o.width = 24;
  o.height = 20;
  o.ks[0] = o.ks[1] = o.ks[2] = 0.0;
  o.noise = 0.001;
  const auto syn = MakeSynthetic(o);
  FitOptions fo;
  fo.normals.mode = NormalsOptions::Mode::kFlat;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, fo);
  EXPECT_FALSE(r.material.params["lobe"].get<bool>());
  EXPECT_NE(r.summary.ToJson()["lobe"]["note"].get<std::string>().find("dropped"), std::string::npos);
  for (int c = 0; c < 3; ++c) EXPECT_EQ(r.material.params["ks"][c].get<double>(), 0.0);
}

// The pooled lobe fit's information criterion (a lobe must pay for its parameters) must not
// drop a real lobe in noise: a shiny sphere's lobe is kept and recovered, a matte one's is
// dropped. (The needle lobe it exists for is in real_data_test: uw gray, sRGB, pooled.)
TEST(ExtremesReportTest, PooledLobeMustPayForItsParameters) {
  auto fit = [](double ks, double noise) {
    SyntheticOptions o;
    o.width = 40;
    o.height = 40;
    o.sphere = true;
    o.ks[0] = o.ks[1] = o.ks[2] = ks;
    o.noise = noise;
    o.u16 = false;  // no clipping at 0: zero-mean noise
    const auto syn = MakeSynthetic(o);
    // The true normals, so that only noise and the glints are left for a lobe to explain.
    core::Image normals(o.width, o.height, 3);
    for (int y = 0; y < o.height; ++y)
      for (int x = 0; x < o.width; ++x)
        for (int c = 0; c < 3; ++c)
          normals.at(x, y, c) = static_cast<float>(syn.normals[std::size_t(y) * o.width + x][c]);
    const photorig::testing::TempDir dir;
    const auto file = dir.path() / "normals.exr";
    core::WriteOptions wo;
    wo.bits = 32;
    core::WriteImage(file, normals.view(), wo);
    FitOptions fo;
    fo.normals.mode = NormalsOptions::Mode::kFile;
    fo.normals.file = file;
    fo.lobe.mode = LobeFitOptions::Mode::kPooled;
    return FitLoaded(syn.dataset, syn.stack, syn.mask, fo);
  };
  const FitResult matte = fit(0.0, 0.004);
  EXPECT_FALSE(matte.material.params["lobe"].get<bool>()) << matte.summary.ToJson()["lobe"]["note"];
  EXPECT_NE(matte.summary.ToJson()["lobe"]["note"].get<std::string>().find("dropped"), std::string::npos);
  const FitResult shiny = fit(0.3, 0.02);
  EXPECT_TRUE(shiny.material.params["lobe"].get<bool>()) << shiny.summary.ToJson()["lobe"]["note"];
  EXPECT_NEAR(shiny.material.params["n"][0].get<double>(), 40.0, 8.0);
}

TEST(ExtremesReportTest, RankDeficientLightsAreReportedIllConditioned) {
  SyntheticOptions o;
  o.width = 24;
  o.height = 20;
  o.directions = SpiralLights(10, 88, 89.9);
  const auto syn = MakeSynthetic(o);
  FitOptions fo;
  fo.normals.mode = NormalsOptions::Mode::kFlat;
  const FitResult r = FitLoaded(syn.dataset, syn.stack, syn.mask, fo);
  EXPECT_GT(r.summary.ToJson()["linear"]["ill_conditioned_pixels"].get<int64_t>(), 0);
  EXPECT_GT(r.summary.ToJson()["linear"]["cond_log10_max"].get<double>(), 2.0);
}

// What cannot be fitted is refused (issue 15 item 8): an empty mask, all-black images.
TEST(ExtremesReportTest, EmptyMaskAndAllBlackImagesAreRefused) {
  SyntheticOptions o;
  o.width = 16;
  o.height = 12;
  auto syn = MakeSynthetic(o);
  std::fill(syn.mask.begin(), syn.mask.end(), 0);
  photorig::testing::ExpectInputError([&] { FitLoaded(syn.dataset, syn.stack, syn.mask, FitOptions{}); },
                                      {"mask", "selects no pixel"});
  o.shade = [](int, int, int, const Eigen::Vector3d&) { return Eigen::Vector3d(0, 0, 0); };
  const auto black = MakeSynthetic(o);
  photorig::testing::ExpectInputError([&] { FitLoaded(black.dataset, black.stack, black.mask, FitOptions{}); },
                                      {"images", "carries signal"});
}

}  // namespace
}  // namespace photorig::fit
