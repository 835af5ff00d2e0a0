// Real photographs (../shared/data, skipped with 77 when absent): normals against DiLiGenT's
// ground truth, held-out errors of the paper model and the PTM baseline against the
// reference figures of issue 3, and the CLI end to end (fit, render, eval).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "core/dataset.h"
#include "core/fs.h"
#include "core/material.h"
#include "fit/fit.h"
#include "tests/testing/testing.h"

namespace photorig::fit {
namespace {

// Reference (issue 3): a plain trimmed Lambertian fit gets 2.15° on diligent_ball.
constexpr double kBallNormalMeanDegTol = 3.0;
// Reference held-out relative MSE (another implementation): paper 6.5 %, PTM 9.9 % on
// diligent_ball --holdout 8; paper 0.87 %, PTM 3.1 % on uw_psm_chrome/gray --holdout 4.
// We require at most the reference + 1 percentage point.
constexpr double kBallPaperTol = 0.075, kBallPtmTol = 0.109;
constexpr double kGrayPaperTol = 0.0187, kGrayPtmTol = 0.041;

struct Loaded {
  core::Dataset dataset;
  core::ImageStack stack;
  std::vector<uint8_t> mask;
};

Loaded Load(const std::filesystem::path& path) {
  Loaded l;
  l.dataset = core::OpenDataset(path);
  core::LoadStackOptions o;
  o.progress = false;
  l.stack = core::LoadStack(l.dataset, o);
  l.mask = core::LoadMask(l.dataset);
  return l;
}

FitOptions Options(ModelKind kind, int holdout) {
  FitOptions o;
  o.model = kind;
  o.holdout = holdout;
  o.normals.mode = NormalsOptions::Mode::kAuto;
  return o;
}

TEST(RealDataTest, DiligentBallNormalsMatchGroundTruth) {
  PHOTORIG_REQUIRE_DATA(ball, "diligent_ball");
  const Loaded l = Load(ball);
  const FitResult r = FitLoaded(l.dataset, l.stack, l.mask, Options(ModelKind::kPhongSrf, 8));
  ASSERT_EQ(r.summary.ToJson()["normals"]["used"], "ps") << r.summary.ToJson()["normals"].dump();
  const std::vector<float> gt = ReadNormalMap(ball / "Normal_gt.png", r.inputs.width, r.inputs.height);
  double sum = 0;
  int64_t count = 0;
  for (int64_t p = 0; p < r.inputs.pixels(); ++p) {
    if (!r.inputs.mask[p]) continue;
    const float* n = r.inputs.NormalAt(p);
    const double d = std::clamp(double(n[0] * gt[3 * p] + n[1] * gt[3 * p + 1] + n[2] * gt[3 * p + 2]), -1.0, 1.0);
    sum += std::acos(d) * 180.0 / M_PI;
    ++count;
  }
  const double mean = sum / count;
  RecordProperty("normal_mean_error_deg", std::to_string(mean));
  EXPECT_LT(mean, kBallNormalMeanDegTol);
}

TEST(RealDataTest, DiligentBallHeldOutErrorsBeatTheReference) {
  PHOTORIG_REQUIRE_DATA(ball, "diligent_ball");
  const Loaded l = Load(ball);
  const FitResult paper = FitLoaded(l.dataset, l.stack, l.mask, Options(ModelKind::kPhongSrf, 8));
  const FitResult ptm = FitLoaded(l.dataset, l.stack, l.mask, Options(ModelKind::kPtm, 8));
  std::cout << "diligent_ball holdout 8: " << paper.summary.BriefReport() << "\n  " << ptm.summary.BriefReport()
            << "\n";
  EXPECT_LT(paper.summary.held_out.RelMse(), kBallPaperTol);
  EXPECT_LT(ptm.summary.held_out.RelMse(), kBallPtmTol);
  EXPECT_LT(paper.summary.held_out.RelMse(), ptm.summary.held_out.RelMse());
}

TEST(RealDataTest, UwGrayHeldOutErrorsBeatTheReference) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const Loaded l = Load(uw / "gray");
  const FitResult paper = FitLoaded(l.dataset, l.stack, l.mask, Options(ModelKind::kPhongSrf, 4));
  const FitResult ptm = FitLoaded(l.dataset, l.stack, l.mask, Options(ModelKind::kPtm, 4));
  std::cout << "uw gray holdout 4: " << paper.summary.BriefReport() << "\n  " << ptm.summary.BriefReport() << "\n";
  EXPECT_LT(paper.summary.held_out.RelMse(), kGrayPaperTol);
  EXPECT_LT(ptm.summary.held_out.RelMse(), kGrayPtmTol);
}

// Pooled lobe on the sRGB-decoded gray sphere: the grid's best start is a needle lobe
// (n = 1e4, ks ≈ 20) that lowers the fitted cost by 0.008 % and spikes every unseen light
// whose highlight lands on a pixel (held-out rel MSE 44 %); the information criterion drops it.
TEST(RealDataTest, UwGrayPooledLobeHasNoNeedle) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const Loaded l = Load(uw / "gray" / "derived_lights_xiumingzhang.lp");
  FitOptions o = Options(ModelKind::kPhongSrf, 4);
  o.lobe.mode = LobeFitOptions::Mode::kPooled;
  const FitResult r = FitLoaded(l.dataset, l.stack, l.mask, o);
  std::cout << "uw gray pooled holdout 4: " << r.summary.BriefReport() << "\n";
  EXPECT_LT(r.summary.held_out.RelMse(), kGrayPaperTol);
  const auto& params = r.material.params;
  for (int c = 0; c < 3; ++c) EXPECT_LT(params["ks"][c].get<double>(), 2.0) << r.summary.ToJson()["lobe"].dump();
}

// An 8-bit set read as linear codes is judged in its file codes: the report says so and the
// page's error table and per-light plot are headed and filled with them (they said sRGB8).
TEST(RealDataTest, LinearCodesPageShowsFileCodes) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const auto bin = ::photorig::testing::BinDir() / "photorig";
  if (!std::filesystem::exists(bin)) GTEST_SKIP() << "photorig binary not built at " << bin;
  ::photorig::testing::TempDir tmp;
  for (const char* decode : {"linear", "srgb"}) {
    const auto mat = tmp / (std::string(decode) + ".exr");
    std::string out;
    ASSERT_EQ(::photorig::testing::RunCommand(bin.string() + " fit " + (uw / "gray").string() + " -o " + mat.string() +
                                                  " --holdout 4 --model lambert -q --decode " + decode,
                                              &out),
              0)
        << out;
    const bool linear = std::string(decode) == "linear";
    const auto report = nlohmann::json::parse(core::ReadFile(tmp / (std::string(decode) + ".report.json")));
    EXPECT_EQ(report["metrics"]["rmse_metric"], linear ? "rmse_code8" : "rmse_srgb8");
    const std::string html = core::ReadFile(tmp / (std::string(decode) + ".report.html"));
    EXPECT_EQ(html.find("RMSE (8-bit file codes)") != std::string::npos, linear) << decode;
    EXPECT_EQ(html.find("RMSE (8-bit sRGB codes)") != std::string::npos, !linear) << decode;
  }
}

// The streaming fit's selection scores an 8-bit set read as linear codes in its file codes, as
// the in-memory fit's does (both take SelectOptionsFor; the streaming one kept sRGB8).
TEST(RealDataTest, StreamingSelectionOfLinearCodesScoresFileCodes) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const auto bin = ::photorig::testing::BinDir() / "photorig";
  if (!std::filesystem::exists(bin)) GTEST_SKIP() << "photorig binary not built at " << bin;
  ::photorig::testing::TempDir tmp;
  for (const char* stream : {"always", "never"}) {
    const auto mat = tmp / (std::string(stream) + ".exr");
    std::string out;
    ASSERT_EQ(::photorig::testing::RunCommand(
                  bin.string() + " fit " + (uw / "gray").string() + " -o " + mat.string() +
                      " --holdout 4 --candidates lambert,ptm-lrgb -q --no-html --decode linear" + " --stream " + stream,
                  &out),
              0)
        << out;
    const auto report = nlohmann::json::parse(core::ReadFile(tmp / (std::string(stream) + ".report.json")));
    EXPECT_EQ(report["selection"]["metric"], "rmse_code8") << stream;
  }
}

TEST(RealDataTest, CliFitRenderEvalEndToEnd) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const auto bin = ::photorig::testing::BinDir() / "photorig";
  if (!std::filesystem::exists(bin)) GTEST_SKIP() << "photorig binary not built at " << bin;
  ::photorig::testing::TempDir tmp;
  const auto mat = tmp / "gray.exr";
  std::string out;
  ASSERT_EQ(::photorig::testing::RunCommand(bin.string() + " fit " + (uw / "gray").string() + " -o " + mat.string() +
                                                " --holdout 4 --model phong+srf",
                                            &out),
            0)
      << out;
  EXPECT_TRUE(std::filesystem::exists(tmp / "gray.report.json")) << out;
  EXPECT_TRUE(std::filesystem::exists(tmp / "gray.report.html")) << out;
  const core::Material m = core::ReadMaterial(mat);
  EXPECT_EQ(m.model, "phong+srf");
  EXPECT_GE(m.FindChannel("s.G.y"), 0);
  ASSERT_EQ(::photorig::testing::RunCommand(
                bin.string() + " render " + mat.string() + " --light 0.3,0.2,0.9 -o " + (tmp / "r.png").string(), &out),
            0)
      << out;
  EXPECT_TRUE(std::filesystem::exists(tmp / "r.png"));
  ASSERT_EQ(::photorig::testing::RunCommand(bin.string() + " eval " + mat.string() + " " + (uw / "gray").string() +
                                                " --report " + (tmp / "eval.json").string(),
                                            &out),
            0)
      << out;
  EXPECT_NE(out.find("rel MSE"), std::string::npos) << out;
  // Bad input exits 2 with a message naming the option.
  EXPECT_EQ(::photorig::testing::RunCommand(
                bin.string() + " fit " + (uw / "gray").string() + " -o " + mat.string() + " --quality ultra", &out),
            2)
      << out;
  EXPECT_NE(out.find("--quality"), std::string::npos) << out;
}

// uw gray's default fit (--model auto) is fitted on its file codes (the decode choice): the
// material file says it holds display values, and render and eval read it so; an sRGB-decoded
// fit of the same set is a linear material (no "encoding" key, as before).
TEST(RealDataTest, CliDefaultFitOfAnUntagged8BitSetRecordsItsDisplayEncoding) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const auto bin = ::photorig::testing::BinDir() / "photorig";
  if (!std::filesystem::exists(bin)) GTEST_SKIP() << "photorig binary not built at " << bin;
  ::photorig::testing::TempDir tmp;
  const std::string set = (uw / "gray").string();
  std::string out;
  ASSERT_EQ(
      ::photorig::testing::RunCommand(
          bin.string() + " fit " + set + " -o " + (tmp / "auto.exr").string() + " --quality fast --no-html -q", &out),
      0)
      << out;
  const core::Material m = core::ReadMaterial(tmp / "auto.exr");
  const nlohmann::json report = nlohmann::json::parse(core::ReadFile(tmp / "auto.report.json"));
  ASSERT_EQ(report["decode_choice"]["chosen"], "linear") << report["decode_choice"].dump();
  EXPECT_EQ(m.params.value("encoding", std::string()), "srgb") << m.params.dump();
  EXPECT_EQ(m.provenance.value("decode", std::string()), "linear");
  EXPECT_EQ(report.value("material_encoding", std::string()), "srgb");
  // eval: the decoded rendering against the sRGB-decoded images, and the sum against the codes:
  // the same error in file codes.
  double code8[2] = {0, 0};
  for (int i = 0; i < 2; ++i) {
    ASSERT_EQ(
        ::photorig::testing::RunCommand(bin.string() + " eval " + (tmp / "auto.exr").string() + " " + set +
                                            (i ? " --decode linear" : "") + " --report " + (tmp / "eval.json").string(),
                                        &out),
        0)
        << out;
    const nlohmann::json e = nlohmann::json::parse(core::ReadFile(tmp / "eval.json"));
    code8[i] = e["overall"]["rmse_code8"].get<double>();
    EXPECT_TRUE(e.contains("compared_as"));
  }
  EXPECT_NEAR(code8[0], code8[1], 0.05);
  EXPECT_LT(code8[0], 8.0);  // the fit's own error in codes is ~4
  // An explicitly sRGB-decoded fit is linear radiance, untagged.
  ASSERT_EQ(::photorig::testing::RunCommand(bin.string() + " fit " + set + " -o " + (tmp / "srgb.exr").string() +
                                                " --model ptm --decode srgb --quality fast --no-html -q",
                                            &out),
            0)
      << out;
  const core::Material s = core::ReadMaterial(tmp / "srgb.exr");
  EXPECT_FALSE(s.params.contains("encoding")) << s.params.dump();
  EXPECT_FALSE(s.provenance.contains("decode"));
}

// --working-space display on a 16-bit linear set (diligent_ball): a PTM of display values,
// tagged as a fit of 8-bit codes is; eval decodes it and scores the set's radiance (the report's
// own figures); a web export carries it without projection. On an 8-bit set it is --decode
// linear; contradicting options and unknown values exit 2 naming --working-space.
TEST(RealDataTest, CliDisplayWorkingSpaceFitsDisplayValuesOfALinearSet) {
  PHOTORIG_REQUIRE_DATA(ball, "diligent_ball");
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  const auto bin = ::photorig::testing::BinDir() / "photorig";
  if (!std::filesystem::exists(bin)) GTEST_SKIP() << "photorig binary not built at " << bin;
  ::photorig::testing::TempDir tmp;
  std::string out;
  const std::string fit = bin.string() + " fit " + ball.string() + " --model ptm --quality fast --no-html -q -o ";
  ASSERT_EQ(::photorig::testing::RunCommand(fit + (tmp / "d.exr").string() + " --working-space display", &out), 0)
      << out;
  const core::Material m = core::ReadMaterial(tmp / "d.exr");
  EXPECT_EQ(m.params.value("encoding", std::string()), "srgb") << m.params.dump();
  EXPECT_EQ(m.provenance.value("working_space", std::string()), "display");
  const nlohmann::json report = nlohmann::json::parse(core::ReadFile(tmp / "d.report.json"));
  EXPECT_EQ(report.value("working_space", std::string()), "display");
  EXPECT_EQ(report.value("material_encoding", std::string()), "srgb");
  ASSERT_EQ(::photorig::testing::RunCommand(bin.string() + " eval " + (tmp / "d.exr").string() + " " + ball.string() +
                                                " --report " + (tmp / "eval.json").string(),
                                            &out),
            0)
      << out;
  const nlohmann::json e = nlohmann::json::parse(core::ReadFile(tmp / "eval.json"));
  EXPECT_EQ(e.value("compared_as", std::string()).rfind("linear radiance", 0), 0u) << e.dump();
  // every light was fitted; the report scores every 16th pixel (--quality fast), eval all
  EXPECT_NEAR(e["overall"]["rmse_srgb8"].get<double>(), report["metrics"]["fit"]["rmse_srgb8"].get<double>(), 0.1);
  EXPECT_LT(e["overall"]["rmse_srgb8"].get<double>(), 4.0);  // 3.22 measured (linear PTM: 3.27)
  ASSERT_EQ(::photorig::testing::RunCommand(bin.string() + " export " + (tmp / "d.exr").string() +
                                                " --format web --json -o " + (tmp / "web").string(),
                                            &out),
            0)
      << out;
  EXPECT_NE(out.find("none (already display-encoded)"), std::string::npos) << out;
  // The default stays a linear material.
  ASSERT_EQ(::photorig::testing::RunCommand(fit + (tmp / "l.exr").string(), &out), 0) << out;
  EXPECT_FALSE(core::ReadMaterial(tmp / "l.exr").params.contains("encoding"));
  // 8-bit: display is --decode linear, the same material.
  const std::string gray = bin.string() + " fit " + (uw / "gray").string() + " --model ptm --quality fast --no-html -q";
  ASSERT_EQ(::photorig::testing::RunCommand(gray + " --working-space display -o " + (tmp / "g1.exr").string(), &out), 0)
      << out;
  ASSERT_EQ(::photorig::testing::RunCommand(gray + " --decode linear -o " + (tmp / "g2.exr").string(), &out), 0) << out;
  const core::Material g1 = core::ReadMaterial(tmp / "g1.exr"), g2 = core::ReadMaterial(tmp / "g2.exr");
  EXPECT_EQ(g1.params, g2.params);
  EXPECT_EQ(g1.params.value("encoding", std::string()), "srgb");
  ASSERT_EQ(g1.channel_names(), g2.channel_names());
  ASSERT_EQ(g1.width(), g2.width());
  ASSERT_EQ(g1.height(), g2.height());
  EXPECT_TRUE(std::equal(g1.data(), g1.data() + std::size_t(g1.width()) * g1.height() * g1.channels(), g2.data()));
  for (const std::string bad : {" --working-space displayed", " --working-space display --decode srgb",
                                " --working-space linear --decode linear"}) {
    EXPECT_EQ(::photorig::testing::RunCommand(gray + bad + " -o " + (tmp / "bad.exr").string(), &out), 2) << bad;
    EXPECT_NE(out.find("--working-space"), std::string::npos) << out;
    EXPECT_FALSE(std::filesystem::exists(tmp / "bad.exr"));
  }
}

}  // namespace
}  // namespace photorig::fit
