// photorig export (fit/export/): web, .ptm, .rti and maps writers, their readers, the loss
// figures, bad input, the material EXR's preview channels.
#include "fit/export/export.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>

#include "core/dataset.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "fit/export/display.h"
#include "fit/export/jpeg.h"
#include "fit/export/legacy.h"
#include "fit/export/maps.h"
#include "fit/export/web.h"
#include "fit/fit.h"
#include "tests/fit/synthetic.h"
#include "tests/testing/testing.h"

namespace photorig::fit::exporter {
namespace {

namespace fs = std::filesystem;

// Thresholds, each with its reason.
// 8-bit planes over a coefficient range r quantise each term to r/255; JPEG at quality 100
// adds ~1 code. Renderings of a smooth synthetic sphere then agree within ~2 sRGB8 RMSE.
constexpr double kWebRoundTripRmse8 = 2.0;
// A .ptm/.rti read back equals the writer's own dequantised material (same formula, float32).
constexpr double kLegacyExactTol = 1e-5;
// Renderings of a file vs the display material it quantises: 8-bit terms, ~1 sRGB8 RMSE.
constexpr double kLegacyRmse8 = 1.5;

fs::path WriteSet(const fit::testing::Synthetic& syn, const fs::path& dir) {
  return fit::testing::WriteSyntheticSet(syn, dir, ".png", 16, fit::testing::MaskFile::kAlways);
}

fit::testing::SyntheticOptions Sphere() {
  fit::testing::SyntheticOptions o;
  o.sphere = true;
  o.width = 40;
  o.height = 36;
  o.lights = 24;
  o.n = 12;
  return o;
}

// A fitted material of `model` on a synthetic sphere (its dataset written to `dir`).
core::Material Fitted(ModelKind model, const fs::path& dir) {
  const auto syn = fit::testing::MakeSynthetic(Sphere());
  WriteSet(syn, dir);
  const core::Dataset ds = core::OpenDataset(dir);
  core::LoadStackOptions lso;
  lso.progress = false;
  const core::ImageStack stack = core::LoadStack(ds, lso);
  FitOptions fo;
  fo.model = model;
  fo.normals.mode = NormalsOptions::Mode::kPs;
  FitResult r = FitLoaded(ds, stack, core::LoadMask(ds), fo);
  return std::move(r.material);
}

TEST(ExportTest, WebRoundTripOfPtmAndHshMatchesWithinQuantisation) {
  photorig::testing::TempDir tmp;
  for (ModelKind model : {ModelKind::kPtm, ModelKind::kPtmLrgb, ModelKind::kHsh3, ModelKind::kHsh2}) {
    SCOPED_TRACE(ModelName(model));
    const core::Material m = Fitted(model, tmp / (std::string("set_") + ModelName(model)));
    ASSERT_TRUE(m.provenance.contains("lights"));
    ExportOptions o;
    o.format = ExportFormat::kWeb;
    o.output = tmp / (std::string("web_") + ModelName(model));
    o.quality = 100;
    const nlohmann::json r = Export(m, o);
    ASSERT_TRUE(fs::exists(o.output / "info.json"));
    EXPECT_EQ(r["lights"]["source"], "material");
    EXPECT_GT(r["fidelity"]["vs_float"]["psnr_db"].get<double>(), 30.0);
    const core::Material back = ReadWeb(o.output);
    EXPECT_EQ(back.model, model == ModelKind::kPtmLrgb ? "ptm-lrgb" : ModelName(model));
    // The read-back renders as the export's own quantised material: compare with the float
    // material's display projection, the part that is quantisation alone.
    std::string src;
    const auto lights = ExportLights(m, &src);
    const core::Material display = ProjectToDisplay(m, model, lights, 0, nullptr);
    const Fidelity f = CompareRenderings(display, back, lights, 0, 0);
    EXPECT_LT(f.rmse_srgb8, kWebRoundTripRmse8);
    const nlohmann::json info = nlohmann::json::parse(core::ReadFile(o.output / "info.json"));
    EXPECT_EQ(info["nplanes"].get<int>(), int(info["materials"][0]["scale"].size()));
    EXPECT_EQ(info["lights"].size(), 3 * lights.size());
  }
}

// The export states its loss against the float material and whether it meets the target.
// Issue 17's target (0.5 dB at default settings) is not met on this synthetic sphere (ptm 5.2 dB,
// hsh3 1.7 dB at quality 100): its fit error is near 0, and the loss is relative to it (real
// sets meet it: docs/benchmarks.md "Export"), so this checks the report, not the target.
TEST(ExportTest, ReportsTheLossAgainstItsTarget) {
  for (const ModelKind kind : {ModelKind::kPtm, ModelKind::kHsh3}) {
    photorig::testing::TempDir tmp;
    const core::Material m = Fitted(kind, tmp / "set");
    ExportOptions o;
    o.format = ExportFormat::kWeb;
    o.output = tmp / "web";
    const nlohmann::json r = Export(m, o);
    const auto& f = r["fidelity"];
    const double loss = f["loss_db"].get<double>();
    EXPECT_TRUE(std::isfinite(loss)) << f.dump(1);
    EXPECT_GE(loss, 0.0) << f.dump(1);
    EXPECT_EQ(f["within_target"].get<bool>(), loss <= f["max_loss_db"].get<double>()) << f.dump(1);
    EXPECT_GE(f["jpeg_quality"].get<int>(), 70) << ModelName(kind);
  }
}

TEST(ExportTest, EvalScoresAWebExportOnTheDatasetLikeTheFloatMaterial) {
  photorig::testing::TempDir tmp;
  const core::Material m = Fitted(ModelKind::kPtm, tmp / "set");
  ExportOptions o;
  o.format = ExportFormat::kWeb;
  o.output = tmp / "web";
  o.quality = 95;
  Export(m, o);
  const core::Material back = OpenAnyMaterial(o.output);
  EvalOptions eo;
  const auto ef = EvaluateMaterial(m, tmp / "set", eo);
  const auto ex = EvaluateMaterial(back, tmp / "set", eo);
  const double pf = ef["overall"]["psnr_db"].get<double>(), px = ex["overall"]["psnr_db"].get<double>();
  EXPECT_GT(px, 25.0);
  // The export can only lose against the data, and not much (sRGB re-projection + 8 bits).
  EXPECT_LT(pf - px, 3.0) << "float " << pf << " dB, export " << px << " dB";
  // The same folder as relight writes it (no mask.png, no "photorig" key, opened by its
  // info.json): every pixel is a sample, so eval scores the whole frame unless given the data
  // set's mask (`photorig eval FOLDER SET --mask SET/mask.png`), which scores it as above.
  const fs::path relight = tmp / "relight";
  fs::copy(o.output, relight);
  fs::remove(relight / "mask.png");
  nlohmann::json info = nlohmann::json::parse(core::ReadFile(relight / "info.json"));
  info.erase("photorig");
  core::WriteFileAtomic(relight / "info.json", info.dump());
  const core::Material rl = OpenAnyMaterial(relight / "info.json");
  EXPECT_EQ(rl.model, "ptm");
  const auto whole = EvaluateMaterial(rl, tmp / "set", eo);
  EXPECT_GT(whole["overall"]["samples"].get<int64_t>(), ex["overall"]["samples"].get<int64_t>());
  EvalOptions masked = eo;
  masked.mask = tmp / "set" / "mask.png";
  const auto er = EvaluateMaterial(rl, tmp / "set", masked);
  EXPECT_EQ(er["overall"]["samples"], ex["overall"]["samples"]);
  EXPECT_NEAR(er["overall"]["psnr_db"].get<double>(), px, 0.05) << er["overall"].dump();
}

TEST(ExportTest, PtmAndRtiFilesReadBackWithinQuantisation) {
  photorig::testing::TempDir tmp;
  for (ModelKind model : {ModelKind::kPtm, ModelKind::kPtmLrgb, ModelKind::kHsh3, ModelKind::kHsh2}) {
    SCOPED_TRACE(ModelName(model));
    const core::Material m = Fitted(model, tmp / (std::string("set_") + ModelName(model)));
    std::string src;
    const auto lights = ExportLights(m, &src);
    const core::Material display = ProjectToDisplay(m, model, lights, 0, nullptr);
    const bool ptm = model == ModelKind::kPtm || model == ModelKind::kPtmLrgb;
    const fs::path file = tmp / (std::string("out_") + ModelName(model) + (ptm ? ".ptm" : ".rti"));
    const core::Material q = ptm ? WritePtm(file, display, 0.0) : WriteRti(file, display, 0.0);
    const core::Material back = ReadLegacyRti(file);
    ASSERT_EQ(back.model, display.model);
    ASSERT_EQ(back.width(), display.width());
    double worst_exact = 0;
    for (const std::string& name : display.channel_names()) {
      if (name == "mask" || name.rfind("normal.", 0) == 0) continue;
      const int b = back.RequireChannel(name), c = q.RequireChannel(name);
      for (int y = 0; y < display.height(); ++y)
        for (int x = 0; x < display.width(); ++x)
          worst_exact = std::max(worst_exact, double(std::abs(back.at(x, y, b) - q.at(x, y, c))));
    }
    EXPECT_LT(worst_exact, kLegacyExactTol);
    // Renderings of the file match the display material within the 8-bit step.
    const Fidelity f = CompareRenderings(display, back, lights, 0, 0);
    EXPECT_LT(f.rmse_srgb8, kLegacyRmse8) << f.ToJson().dump();
    // Byte layout: the header names the published format.
    const std::string bytes = core::ReadFile(file);
    if (ptm) {
      EXPECT_EQ(bytes.rfind(model == ModelKind::kPtm ? "PTM_1.2\nPTM_FORMAT_RGB\n" : "PTM_1.2\nPTM_FORMAT_LRGB\n", 0),
                0u);
    } else {
      EXPECT_EQ(bytes.rfind("#HSH1.2\n3\n", 0), 0u);
    }
  }
}

// A fit of 8-bit files read as linear codes (--decode linear, or the decode --model auto
// chooses on uw gray, cat and rock) predicts the codes / 255: display values. fit::RecordEncoding
// tags it "encoding": "srgb"; then render gives back the predicted codes, eval compares like
// with like, and an export writes the coefficients as they are (no projection).
TEST(ExportTest, AFitOfFileCodesIsRenderedEvaluatedAndExportedAsDisplayValues) {
  photorig::testing::TempDir tmp;
  const auto syn = fit::testing::MakeSynthetic(Sphere());
  fit::testing::WriteSyntheticSet(syn, tmp / "set", ".png", 8, fit::testing::MaskFile::kAlways);
  core::OpenDatasetOptions open;
  open.decode = core::ReadOptions::Decode::kLinear;
  const core::Dataset ds = core::OpenDataset(tmp / "set", open);
  core::LoadStackOptions lso;
  lso.progress = false;
  const core::ImageStack stack = core::LoadStack(ds, lso);
  FitOptions fo;
  fo.model = ModelKind::kPtm;
  fo.normals.mode = NormalsOptions::Mode::kPs;
  const core::Material codes = FitLoaded(ds, stack, core::LoadMask(ds), fo).material;  // untagged
  core::Material m = codes;
  ASSERT_TRUE(RecordEncoding(ds, &m.params, &m.provenance));
  EXPECT_EQ(m.params["encoding"], "srgb");
  EXPECT_EQ(m.provenance["decode"], "linear");
  {  // The same files sRGB-decoded (the default) are not tagged: those materials do not change.
    nlohmann::json params = codes.params, provenance = codes.provenance;
    EXPECT_FALSE(RecordEncoding(core::OpenDataset(tmp / "set"), &params, &provenance));
    EXPECT_EQ(params, codes.params);
    EXPECT_EQ(provenance, codes.provenance);
  }
  // render: the sRGB encoding of the rendering is the fitted prediction of the codes.
  std::string src;
  const auto lights = ExportLights(m, &src);
  const Reconstructor decoded(m), stored(m, Reconstructor::Output::kStored), untagged(codes);
  EXPECT_TRUE(decoded.display_encoded());
  double worst = 0, spread = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      if (!decoded.Masked(x, y)) continue;
      float v[3];
      decoded.ViewAt(x, y, v);
      for (const auto& l : lights) {
        float a[3], b[3], c[3];
        decoded.RenderPixel(x, y, l.data(), v, a);
        stored.RenderPixel(x, y, l.data(), v, b);
        untagged.RenderPixel(x, y, l.data(), v, c);
        for (int k = 0; k < 3; ++k) {
          worst = std::max(worst, 255.0 * std::abs(core::LinearToSrgb(a[k]) - std::clamp(c[k], 0.0f, 1.0f)));
          spread = std::max(spread, double(std::abs(b[k] - c[k])));
        }
      }
    }
  EXPECT_LT(worst, 0.01);  // codes, float rounding only
  EXPECT_EQ(spread, 0.0);
  // eval with --decode linear compares its sum with the codes: the fit's own figures; with the
  // default decoding, its decoded rendering with the decoded images: the same code error (the
  // clamp to [0, 1] aside).
  EvalOptions eo;
  eo.decode = core::ReadOptions::Decode::kLinear;
  const auto e_codes = EvaluateMaterial(m, tmp / "set", eo);
  const auto e_untagged = EvaluateMaterial(codes, tmp / "set", eo);
  EXPECT_EQ(e_codes["compared_as"].get<std::string>().rfind("file codes", 0), 0u);
  EXPECT_DOUBLE_EQ(e_codes["overall"]["rmse_code8"].get<double>(), e_untagged["overall"]["rmse_code8"].get<double>());
  EXPECT_DOUBLE_EQ(e_codes["overall"]["psnr_db"].get<double>(), e_untagged["overall"]["psnr_db"].get<double>());
  const auto e_decoded = EvaluateMaterial(m, tmp / "set", EvalOptions{});
  EXPECT_EQ(e_decoded["compared_as"].get<std::string>().rfind("linear radiance", 0), 0u);
  EXPECT_NEAR(e_decoded["overall"]["rmse_code8"].get<double>(), e_untagged["overall"]["rmse_code8"].get<double>(), 0.1);
  // web (quality 100) and .ptm: no projection; they read back as the coefficients within the
  // formats' quantisation (sRGB8 differences of decoded renderings = code differences).
  for (const ExportFormat f : {ExportFormat::kWeb, ExportFormat::kPtm}) {
    ExportOptions o;
    o.format = f;
    o.output = tmp / (f == ExportFormat::kWeb ? "web" : "m.ptm");
    o.quality = 100;
    const nlohmann::json r = Export(m, o);
    EXPECT_EQ(r["projection"]["kind"], "none (already display-encoded)") << r.dump(1);
    // The export's own figures are of what it wrote (a .ptm's dequantised copy once put the
    // coefficients in the wrong channels: the file was right, its reported loss 1 dB on uw gray).
    EXPECT_LT(r["fidelity"]["vs_float"]["rmse_srgb8"].get<double>(),
              f == ExportFormat::kWeb ? kWebRoundTripRmse8 : kLegacyRmse8)
        << r["fidelity"].dump();
    const core::Material back = OpenAnyMaterial(o.output);
    const Fidelity fid = CompareRenderings(m, back, lights, 0, 0);
    EXPECT_LT(fid.rmse_srgb8, f == ExportFormat::kWeb ? kWebRoundTripRmse8 : kLegacyRmse8) << fid.ToJson().dump();
    EXPECT_LT(fid.p99_srgb8, 4.0) << fid.ToJson().dump();
  }
  // maps of a lobe model fitted on the codes: its normals; the albedo of the decoded rendering
  // (its kd is a display value).
  fo.model = ModelKind::kPhongSrf;
  core::Material lobe = FitLoaded(ds, stack, core::LoadMask(ds), fo).material;
  const SurfaceMaps as_codes = ExtractMaps(lobe, lights, 0);
  ASSERT_TRUE(RecordEncoding(ds, &lobe.params, &lobe.provenance));
  const SurfaceMaps maps = ExtractMaps(lobe, lights, 0);
  EXPECT_NE(maps.method.find("decoded rendering"), std::string::npos) << maps.method;
  double normal_diff = 0, mean_codes = 0, mean_decoded = 0;
  for (int y = 0; y < lobe.height(); ++y)
    for (int x = 0; x < lobe.width(); ++x)
      for (int c = 0; c < 3; ++c) {
        normal_diff = std::max(normal_diff, double(std::abs(maps.normal.at(x, y, c) - as_codes.normal.at(x, y, c))));
        mean_codes += as_codes.albedo.at(x, y, c), mean_decoded += maps.albedo.at(x, y, c);
      }
  EXPECT_EQ(normal_diff, 0.0);
  {  // against the same sphere fitted on the sRGB-decoded files
    const core::Dataset sd = core::OpenDataset(tmp / "set");
    const core::ImageStack ss = core::LoadStack(sd, lso);
    const core::Material lin = FitLoaded(sd, ss, core::LoadMask(sd), fo).material;
    const SurfaceMaps ml = ExtractMaps(lin, lights, 0);
    double mean_lin = 0;
    for (int y = 0; y < lobe.height(); ++y)
      for (int x = 0; x < lobe.width(); ++x)
        for (int c = 0; c < 3; ++c) mean_lin += ml.albedo.at(x, y, c);
    // The decoded albedo is nearer the linear fit's kd than the codes' kd is (sums over the
    // sphere: codes 768, decoded 1061, sRGB-decoded fit 941; the decoded one is a least-squares
    // albedo of the whole rendering, the lobe's share included).
    EXPECT_LT(std::abs(mean_decoded - mean_lin), std::abs(mean_codes - mean_lin))
        << "codes kd " << mean_codes << ", decoded " << mean_decoded << ", sRGB-decoded fit " << mean_lin;
  }
}

// --working-space display (FitOptions::WorkingSpace::kDisplay) on a linear set: the model is
// fitted to the sRGB encoding of the radiance (stored × gain) and the material is tagged as a fit
// of 8-bit codes is. DisplayInputs carries the stored samples' validity by value.
TEST(ExportTest, DisplayInputsEncodeTheRadianceAndKeepTheSamplesValidity) {
  core::ImageStack stack(1, 3, 1, 3, core::StackStorage::kUInt16);
  const uint16_t values[9] = {65535, 1000, 1000, 100, 50, 0, 30000, 20000, 10000};  // saturated, black, valid
  std::copy(values, values + 9, stack.U16(0).data());
  FitInputs in;
  in.stack = &stack;
  in.width = 3, in.height = 1, in.row_begin = 0, in.row_end = 1, in.mask.assign(3, 1), in.mask_pixels = 3;
  in.gain = {{0.5f, 2.0f, 1.0f}};
  core::ImageStack display;
  const FitInputs d = DisplayInputs(in, &display, 1);
  EXPECT_EQ(d.stack, &display);
  EXPECT_EQ(d.gain[0], (std::array<float, 3>{1.0f, 1.0f, 1.0f}));
  for (int p = 0; p < 3; ++p) {
    float mx = 0, mx_in = 0;
    for (int c = 0; c < 3; ++c) mx = std::max(mx, d.Stored(0, p, c)), mx_in = std::max(mx_in, in.Stored(0, p, c));
    EXPECT_EQ(mx >= d.validity.saturation, mx_in >= in.validity.saturation) << p;
    EXPECT_EQ(mx <= d.validity.black, mx_in <= in.validity.black) << p;
  }
  for (int c = 0; c < 3; ++c)
    EXPECT_FLOAT_EQ(d.Stored(0, 2, c), core::LinearToSrgb(in.Stored(0, 2, c) * in.gain[0][c])) << c;
  EXPECT_GT(d.validity.saturation, core::LinearToSrgb(2.0f));  // above any valid value (gain 2)
}

TEST(ExportTest, ADisplaySpaceFitOfALinearSetRendersTheLinearFitAndIsTaggedSrgb) {
  // Six lights, a PTM's six terms, no ridge: both fits interpolate the samples, so at the fitted
  // lights the display fit's decoded rendering is the linear fit's rendering (float rounding).
  // Per-light RGB intensities (gain != 1, as DiLiGenT's): the radiance is what is encoded.
  fit::testing::SyntheticOptions so;
  so.lights = 6;
  so.min_elevation_deg = 35;
  so.max_elevation_deg = 80;
  so.s_amplitude = 0.05;
  auto syn = fit::testing::MakeSynthetic(so);
  for (int k = 0; k < 6; ++k) syn.dataset.lights.lights[k].intensity = Eigen::Vector3f(1.0f + 0.1f * k, 1.3f, 0.8f);
  FitOptions fo;
  fo.model = ModelKind::kPtm;
  fo.linear.lambda = 0;
  fo.fit_metrics_stride = 1;
  const FitResult lin = FitLoaded(syn.dataset, syn.stack, syn.mask, fo);
  fo.working_space = FitOptions::WorkingSpace::kDisplay;
  const FitResult disp = FitLoaded(syn.dataset, syn.stack, syn.mask, fo);
  EXPECT_EQ(disp.material.params["encoding"], "srgb");
  EXPECT_EQ(disp.material.provenance["working_space"], "display");
  EXPECT_EQ(disp.summary.material_encoding, "srgb");
  EXPECT_EQ(disp.summary.working_space, "display");
  EXPECT_EQ(disp.summary.ToJson()["working_space"], "display");
  EXPECT_FALSE(lin.material.params.contains("encoding"));
  EXPECT_FALSE(lin.summary.working_space.has_value());
  const Reconstructor rl(lin.material), rd(disp.material), sums(disp.material, Reconstructor::Output::kStored);
  ASSERT_TRUE(rd.display_encoded());
  double worst8 = 0, worst_sum = 0;
  const FitInputs& in = lin.inputs;
  for (int y = 0; y < syn.stack.height(); ++y)
    for (int x = 0; x < syn.stack.width(); ++x)
      for (int k = 0; k < 6; ++k) {
        const int64_t p = int64_t(y) * syn.stack.width() + x;
        float l[3], v[3], a[3], b[3], s[3];
        in.LightAt(k, p, l);
        in.ViewAt(p, v);
        rl.RenderPixel(x, y, l, v, a);
        rd.RenderPixel(x, y, l, v, b);
        sums.RenderPixel(x, y, l, v, s);
        for (int c = 0; c < 3; ++c) {
          worst8 = std::max(worst8, 255.0 * std::abs(core::LinearToSrgb(a[c]) - core::LinearToSrgb(b[c])));
          // The stored sum is the display value of the radiance (stored × gain).
          const float radiance = in.Stored(k, p, c) * in.gain[k][c];
          worst_sum = std::max(worst_sum, 255.0 * std::abs(s[c] - core::LinearToSrgb(radiance)));
        }
      }
  EXPECT_LT(worst8, 0.05) << "display fit vs linear fit, sRGB8 codes";
  EXPECT_LT(worst_sum, 0.05) << "display fit's sum vs sRGB(radiance)";
  // Its metrics are linear radiance (the decoded rendering), like the linear fit's: both ~exact.
  EXPECT_GT(disp.summary.fit.Psnr(), 60.0);
  EXPECT_GT(lin.summary.fit.Psnr(), 60.0);
}

TEST(ExportTest, ADisplaySpaceFitIsEvaluatedAsItsReportSaysAndExportedWithoutProjection) {
  photorig::testing::TempDir tmp;
  const auto syn = fit::testing::MakeSynthetic(Sphere());
  WriteSet(syn, tmp / "set");  // 16-bit linear PNGs
  const core::Dataset ds = core::OpenDataset(tmp / "set");
  core::LoadStackOptions lso;
  lso.progress = false;
  const core::ImageStack stack = core::LoadStack(ds, lso);
  FitOptions fo;
  fo.model = ModelKind::kHsh3;
  fo.fit_metrics_stride = 1;
  fo.working_space = FitOptions::WorkingSpace::kDisplay;
  const FitResult disp = FitLoaded(ds, stack, core::LoadMask(ds), fo);
  fo.working_space = FitOptions::WorkingSpace::kAsRead;
  const FitResult lin = FitLoaded(ds, stack, core::LoadMask(ds), fo);
  // eval decodes it and scores the set's radiance on every light (all fitted here): the report's
  // own figures.
  const auto e = EvaluateMaterial(disp.material, tmp / "set", EvalOptions{});
  EXPECT_EQ(e["compared_as"].get<std::string>().rfind("linear radiance", 0), 0u) << e.dump();
  EXPECT_NEAR(e["overall"]["psnr_db"].get<double>(), disp.summary.fit.Psnr(), 1e-6);
  EXPECT_NEAR(e["overall"]["rmse_srgb8"].get<double>(), disp.summary.fit.Rmse8(), 1e-6);
  // Leave-one-out refits are scored as the fit is (decoded): near the held-out error (an
  // undecoded display sum would be off by tens of codes).
  fo.working_space = FitOptions::WorkingSpace::kDisplay;
  fo.holdout = 4;
  fo.loo = true;
  const FitResult loo = FitLoaded(ds, stack, core::LoadMask(ds), fo);
  ASSERT_GT(loo.summary.loo.samples, 0);
  EXPECT_LT(loo.summary.loo.Rmse8(), 1.5 * loo.summary.held_out.Rmse8() + 0.5)
      << "loo " << loo.summary.loo.Rmse8() << ", held out " << loo.summary.held_out.Rmse8();
  // web and .rti carry it as it is; the linear fit's HSH is re-projected onto display values.
  for (const ExportFormat f : {ExportFormat::kWeb, ExportFormat::kRti}) {
    ExportOptions o;
    o.format = f;
    o.output = tmp / (f == ExportFormat::kWeb ? "web" : "m.rti");
    const nlohmann::json r = Export(disp.material, o);
    EXPECT_EQ(r["projection"]["kind"], "none (already display-encoded)") << r.dump(1);
    EXPECT_LT(r["fidelity"]["vs_float"]["rmse_srgb8"].get<double>(),
              f == ExportFormat::kWeb ? kWebRoundTripRmse8 : kLegacyRmse8)
        << r["fidelity"].dump();
    const core::Material back = OpenAnyMaterial(o.output);
    EXPECT_LT(CompareRenderings(disp.material, back, ExportLights(disp.material, nullptr), 0, 0).rmse_srgb8,
              f == ExportFormat::kWeb ? kWebRoundTripRmse8 : kLegacyRmse8);
    o.output = tmp / (f == ExportFormat::kWeb ? "web_lin" : "lin.rti");
    const nlohmann::json rl = Export(lin.material, o);
    EXPECT_NE(rl["projection"]["kind"], "none (already display-encoded)") << rl.dump(1);
  }
}

TEST(ExportTest, ALobeModelNeedsReprojectAndThenReportsTheProjection) {
  photorig::testing::TempDir tmp;
  const core::Material m = Fitted(ModelKind::kPhongSrf, tmp / "set");
  ExportOptions o;
  o.format = ExportFormat::kWeb;
  o.output = tmp / "web";
  EXPECT_THROW(Export(m, o), core::InputError);
  EXPECT_FALSE(fs::exists(o.output));
  o.reproject = true;
  const nlohmann::json r = Export(m, o);
  EXPECT_TRUE(r["projection"].contains("candidates"));
  EXPECT_GT(r["projection"]["fidelity"]["psnr_db"].get<double>(), 20.0);
  const core::Material back = ReadWeb(o.output);
  EXPECT_TRUE(back.model == "ptm" || back.model == "hsh3");
  o.format = ExportFormat::kRti;
  o.output = tmp / "x.rti";
  o.reproject = false;
  EXPECT_THROW(Export(m, o), core::InputError);
}

TEST(ExportTest, RefusesAnExistingOutputUnlessForcedAndLeavesNoTemporary) {
  photorig::testing::TempDir tmp;
  const core::Material m = Fitted(ModelKind::kPtm, tmp / "set");
  ExportOptions o;
  o.format = ExportFormat::kWeb;
  o.output = tmp / "web";
  o.quality = 90;
  fs::create_directories(o.output);
  core::WriteFileAtomic(o.output / "keep.txt", "x");
  EXPECT_THROW(Export(m, o), core::InputError);
  EXPECT_TRUE(fs::exists(o.output / "keep.txt"));
  o.force = true;
  Export(m, o);
  EXPECT_FALSE(fs::exists(o.output / "keep.txt"));
  EXPECT_TRUE(fs::exists(o.output / "plane_0.jpg"));
  for (const auto& e : fs::directory_iterator(tmp.path()))
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
  std::string why;
  ExportOptions bad = o;
  bad.type = "sh";
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("--type"), std::string::npos);
  EXPECT_FALSE(ParseExportFormat("gltf").has_value());
}

TEST(ExportTest, TruncatedInfoJsonOrPlaneIsAClearError) {
  photorig::testing::TempDir tmp;
  const core::Material m = Fitted(ModelKind::kHsh2, tmp / "set");
  ExportOptions o;
  o.format = ExportFormat::kWeb;
  o.output = tmp / "web";
  o.quality = 90;
  Export(m, o);
  const fs::path bad = tmp / "bad";
  fs::copy(o.output, bad);
  const std::string info = core::ReadFile(bad / "info.json");
  core::WriteFileAtomic(bad / "info.json", info.substr(0, info.size() / 2));
  try {
    ReadWeb(bad);
    ADD_FAILURE() << "truncated info.json read";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("info.json"), std::string::npos) << e.what();
  }
  core::WriteFileAtomic(bad / "info.json", info);
  const std::string plane = core::ReadFile(bad / "plane_1.jpg");
  core::WriteFileAtomic(bad / "plane_1.jpg", plane.substr(0, plane.size() / 3));
  try {
    ReadWeb(bad);
    ADD_FAILURE() << "truncated plane read";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("plane_1.jpg"), std::string::npos) << e.what();
  }
  // A truncated .rti too.
  const fs::path rti = tmp / "m.rti";
  o.format = ExportFormat::kRti;
  o.output = rti;
  Export(m, o);
  const std::string bytes = core::ReadFile(rti);
  core::WriteFileAtomic(rti, bytes.substr(0, bytes.size() - 10));
  EXPECT_THROW(ReadLegacyRti(rti), core::InputError);
}

// --tiles deepzoom: libvips writes plane_N.dzi + plane_N_files/LEVEL/COL_ROW.jpg, down to one
// tile (OpenLIME's "deepzoom" layout: level 0 is the one-tile level, as relight writes it).
// Read the pyramid back: the descriptor's size, level 0 a single tile of the image halved to
// fit, and the full-resolution level stitched from its 256-pixel tiles equal to the plane (one
// more JPEG generation: at quality 95 ~1 code mean, a few codes at most on smooth planes).
TEST(ExportTest, DeepZoomPyramidReadsBackAsThePlanes) {
  photorig::testing::TempDir tmp;
  const int w = 300, h = 270;  // 2 × 2 tiles at the top level
  core::Material m(w, h, MaterialChannels(ModelKind::kPtm));
  m.model = "ptm";
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      m.at(x, y, m.RequireChannel("mask")) = 1.0f;
      m.at(x, y, m.RequireChannel("normal.z")) = 1.0f;
      for (const char* c : {"R", "G", "B"}) {
        const float u = float(x) / w, v = float(y) / h;
        m.at(x, y, m.RequireChannel(std::string("ptm.") + c + ".5")) = 0.2f + 0.3f * u * v;  // constant term
        m.at(x, y, m.RequireChannel(std::string("ptm.") + c + ".3")) = 0.2f * u;             // lu
        m.at(x, y, m.RequireChannel(std::string("ptm.") + c + ".4")) = 0.1f * v;             // lv
      }
    }
  ExportOptions o;
  o.format = ExportFormat::kWeb;
  o.output = tmp / "web";
  o.quality = 95;
  o.tiles = "deepzoom";
  o.fidelity_pixels = 4096;
  const nlohmann::json r = Export(m, o);
  ASSERT_TRUE(r.contains("tiles")) << r.dump(1);
  EXPECT_EQ(r["tiles"]["layout"], "deepzoom");
  const std::size_t planes = r["tiles"]["files"].size();
  ASSERT_GT(planes, 0u);
  for (std::size_t i = 0; i < planes; ++i) {
    const std::string stem = "plane_" + std::to_string(i);
    SCOPED_TRACE(stem);
    const std::string dzi = core::ReadFile(o.output / (stem + ".dzi"));
    std::smatch sm;
    ASSERT_TRUE(std::regex_search(dzi, sm, std::regex("Width=\"(\\d+)\"")));
    EXPECT_EQ(std::stoi(sm[1]), w);
    ASSERT_TRUE(std::regex_search(dzi, sm, std::regex("Height=\"(\\d+)\"")));
    EXPECT_EQ(std::stoi(sm[1]), h);
    ASSERT_TRUE(std::regex_search(dzi, sm, std::regex("TileSize=\"(\\d+)\"")));
    const int tile = std::stoi(sm[1]);
    // Level L holds ceil(size / 2^(top − L)); level 0 is the first that fits one tile.
    int top = 0;
    while ((tile << top) < std::max(w, h)) ++top;
    const int levels = top;
    const fs::path files = o.output / (stem + "_files");
    EXPECT_FALSE(fs::exists(files / std::to_string(top + 1)));
    int tw = 0, th = 0;
    const std::string root = core::ReadFile(files / "0" / "0_0.jpg");
    DecodeJpeg(std::vector<uint8_t>(root.begin(), root.end()), files / "0" / "0_0.jpg", 0, 0, &tw, &th);
    EXPECT_EQ(tw, (w + (1 << top) - 1) >> top);
    EXPECT_EQ(th, (h + (1 << top) - 1) >> top);
    EXPECT_FALSE(fs::exists(files / "0" / "1_0.jpg"));
    const std::string plane_bytes = core::ReadFile(o.output / (stem + ".jpg"));
    const std::vector<uint8_t> plane =
        DecodeJpeg(std::vector<uint8_t>(plane_bytes.begin(), plane_bytes.end()), stem + ".jpg", w, h);
    double sum = 0;
    int worst = 0;
    int64_t n = 0;
    for (int ty = 0; ty * tile < h; ++ty)
      for (int tx = 0; tx * tile < w; ++tx) {
        const fs::path f = files / std::to_string(levels) / (std::to_string(tx) + "_" + std::to_string(ty) + ".jpg");
        ASSERT_TRUE(fs::exists(f)) << f;
        const std::string b = core::ReadFile(f);
        const std::vector<uint8_t> t = DecodeJpeg(std::vector<uint8_t>(b.begin(), b.end()), f, 0, 0, &tw, &th);
        EXPECT_EQ(tw, std::min(tile, w - tx * tile)) << f;
        EXPECT_EQ(th, std::min(tile, h - ty * tile)) << f;
        for (int y = 0; y < th; ++y)
          for (int x = 0; x < tw; ++x)
            for (int c = 0; c < 3; ++c) {
              const int a = t[(std::size_t(y) * tw + x) * 3 + c];
              const int p = plane[((std::size_t(ty) * tile + y) * w + tx * tile + x) * 3 + c];
              sum += std::abs(a - p);
              worst = std::max(worst, std::abs(a - p));
              ++n;
            }
      }
    EXPECT_EQ(n, int64_t(w) * h * 3);
    EXPECT_LT(sum / double(n), 1.5) << "mean |tile − plane|, 8-bit codes";
    EXPECT_LE(worst, 8) << "max |tile − plane|, 8-bit codes";
  }
  // The tiled export still reads back as a material (from its plane_N.jpg).
  const core::Material back = ReadWeb(o.output);
  EXPECT_EQ(back.width(), w);
}

TEST(ExportTest, MapsAreWrittenWithTheNormalConvention) {
  photorig::testing::TempDir tmp;
  const core::Material m = Fitted(ModelKind::kPhongSrf, tmp / "set");
  ExportOptions o;
  o.format = ExportFormat::kMaps;
  o.output = tmp / "maps";
  Export(m, o);
  for (const char* f : {"normal.png", "normal.exr", "albedo.png", "albedo.exr", "specular.png", "gloss.png"})
    EXPECT_TRUE(fs::exists(o.output / f)) << f;
  const core::ImageInfo info = core::ReadImageInfo(o.output / "normal.png");
  EXPECT_EQ(info.bits_per_sample, 16);
  bool stated = false;
  for (const auto& [k, v] : info.metadata) stated |= v.find("+Y up") != std::string::npos;
  EXPECT_TRUE(stated);
  // A pixel in the upper part of the sphere has a normal pointing up (+Y), encoded > 0.5.
  const core::Image n = core::ReadImage(o.output / "normal.exr");
  EXPECT_GT(n.at(n.width() / 2, n.height() / 5, 1), 0.3f);
  EXPECT_LT(n.at(n.width() / 2, 4 * n.height() / 5, 1), -0.3f);
  // What the file says: normal.png is data, untagged (no gAMA, cHRM, sRGB or iCCP chunk: a
  // colour-managed reader passes its codes through), holding (n + 1) / 2 as 16-bit codes; the
  // colour maps stay tagged linear (gAMA 1.0).
  const auto has_chunk = [](const std::string& bytes, const char* type) {
    return bytes.find(std::string(type)) != std::string::npos;
  };
  const std::string png = core::ReadFile(o.output / "normal.png");
  for (const char* chunk : {"gAMA", "cHRM", "sRGB", "iCCP"}) EXPECT_FALSE(has_chunk(png, chunk)) << chunk;
  EXPECT_TRUE(has_chunk(png, "tEXt"));
  EXPECT_TRUE(has_chunk(core::ReadFile(o.output / "albedo.png"), "gAMA"));
  core::ReadOptions raw;
  raw.decode = core::ReadOptions::Decode::kLinear;
  const core::Image codes = core::ReadImage(o.output / "normal.png", raw);
  for (int c = 0; c < 3; ++c) {
    const int x = n.width() / 2, y = n.height() / 5;
    EXPECT_NEAR(codes.at(x, y, c), 0.5f * (n.at(x, y, c) + 1.0f), 1.0f / 65535.0f) << c;
  }
}

TEST(ExportTest, MaterialPreviewChannelsAreWrittenAndIgnoredByTheReader) {
  photorig::testing::TempDir tmp;
  const core::Material m = Fitted(ModelKind::kPhongSrf, tmp / "set");
  WriteMaterialWithPreview(tmp / "m.exr", m);
  const core::ImageInfo info = core::ReadImageInfo(tmp / "m.exr");
  EXPECT_EQ(info.channels, m.channels() + 3);
  const core::Material back = core::ReadMaterial(tmp / "m.exr");
  // OpenEXR sorts channels by name: compare by name, never by position.
  ASSERT_EQ(back.channels(), m.channels());
  for (const std::string& name : m.channel_names()) {
    const int a = m.RequireChannel(name), b = back.RequireChannel(name);
    for (int y = 0; y < m.height(); ++y)
      for (int x = 0; x < m.width(); ++x) ASSERT_EQ(back.at(x, y, b), m.at(x, y, a)) << name;
  }
  EXPECT_EQ(back.FindChannel("R"), -1);
}

}  // namespace
}  // namespace photorig::fit::exporter
