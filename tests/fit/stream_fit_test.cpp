// The streaming fit (fit/stream_fit.h) against the in-memory fit on the same files, and the
// streaming readers and writer it is built on (core/image_stream.h, core/material_writer.h).
#include "fit/stream_fit.h"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>

#include "core/dataset.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/image_stream.h"
#include "core/material_writer.h"
#include "fit/fit.h"
#include "fit/tiles.h"
#include "tests/fit/synthetic.h"
#include "tests/testing/testing.h"

namespace photorig::fit {
namespace {

namespace fs = std::filesystem;
using testing::MakeSynthetic;
using testing::SyntheticOptions;

// reduce = 1 (pass 1 at full size): the lobe is the in-memory lobe and the per-pixel
// solves see identical samples; only float rounding of the per-band geometry differs.
constexpr double kExactTol = 1e-5;
// reduce = 4 (box means): the lobe sees block means over the mask's interior blocks.
constexpr double kReducedLobeRelTol = 0.02;  // kd, ks within 2 %
constexpr double kReducedExponentRelTol = 0.05;
constexpr double kReducedSAbsTol = 0.01;  // s within 0.01 (s amplitude 0.04)
// JPEG DCT scaling against box means of the full decode, in 16-bit linear units.
constexpr double kDctMeanTol = 0.01 * 65535;

fs::path WriteSet(const testing::Synthetic& syn, const fs::path& dir, const std::string& ext = ".png", int bits = 16) {
  return testing::WriteSyntheticSet(syn, dir, ext, bits);
}

FitOptions Options(ModelKind model, NormalsOptions::Mode normals) {
  FitOptions o;
  o.model = model;
  o.normals.mode = normals;
  o.threads = 2;
  o.holdout = 5;
  o.fit_metrics_stride = 1;
  return o;
}

StreamFitOptions Forced(int band_rows, int reduce) {
  StreamFitOptions s;
  s.mode = StreamFitOptions::Mode::kAlways;
  s.band_rows = band_rows;
  s.reduce = reduce;
  return s;
}

FitResult InMemory(const core::Dataset& d, const core::ImageStack& stack, const FitOptions& o) {
  return FitLoaded(d, stack, core::LoadMask(d), o);
}

core::ImageStack Load(const core::Dataset& d) {
  core::LoadStackOptions lo;
  lo.progress = false;
  return core::LoadStack(d, lo);
}

// Largest |a − b| over the channels both materials hold (by name) and every pixel.
double MaxChannelDiff(const core::Material& a, const core::Material& b, const std::string& prefix = "") {
  EXPECT_EQ(a.width(), b.width());
  EXPECT_EQ(a.height(), b.height());
  // OpenEXR stores channels sorted by name: compare the sets.
  auto sorted = [](std::vector<std::string> v) {
    std::sort(v.begin(), v.end());
    return v;
  };
  EXPECT_EQ(sorted(a.channel_names()), sorted(b.channel_names()));
  double worst = 0;
  for (int ca = 0; ca < a.channels(); ++ca) {
    const std::string& name = a.channel_names()[ca];
    if (name.rfind(prefix, 0) != 0) continue;
    const int cb = b.FindChannel(name);
    if (cb < 0) continue;
    for (int y = 0; y < a.height(); ++y)
      for (int x = 0; x < a.width(); ++x) worst = std::max(worst, double(std::fabs(a.at(x, y, ca) - b.at(x, y, cb))));
  }
  return worst;
}

// A sphere filling the frame (mask = disc), with a little noise.
SyntheticOptions SmallSphere() {
  SyntheticOptions so;
  so.width = so.height = 56;
  so.sphere = true;
  so.noise = 0.001;
  return so;
}

SyntheticOptions FlatTextured() {
  SyntheticOptions so;
  so.width = 61;  // odd sizes: partial bands and partial reduction blocks
  so.height = 45;
  so.s_amplitude = 0.04;
  so.noise = 0.002;
  return so;
}

TEST(StreamFitTest, MatchesTheInMemoryFitExactlyAtFullSizePass1) {
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(FlatTextured());
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  const core::ImageStack stack = Load(d);
  const FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  const FitResult mem = InMemory(d, stack, o);
  const StreamFitResult str = FitStreaming(d, o, Forced(7, 1), tmp / "m.exr");
  ASSERT_TRUE(str.summary.run);
  EXPECT_GT(str.summary.bands, 1);
  const core::Material m = core::ReadMaterial(tmp / "m.exr");
  EXPECT_EQ(m.model, mem.material.model);
  EXPECT_EQ(m.provenance.value("streamed", false), true);
  EXPECT_LT(MaxChannelDiff(mem.material, m), kExactTol);
  const auto a = BlinnPhongParams::FromJson(mem.material.params, "memory");
  const auto b = BlinnPhongParams::FromJson(m.params, "stream");
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(a.kd[c], b.kd[c], kExactTol);
    EXPECT_NEAR(a.ks[c], b.ks[c], kExactTol);
    EXPECT_NEAR(a.n[c], b.n[c], kExactTol * a.n[c]);
  }
  // Same metrics, the held-out ones on every pixel.
  EXPECT_NEAR(str.summary.fit.held_out.RelMse(), mem.summary.held_out.RelMse(), 1e-6);
  EXPECT_EQ(str.summary.fit.held_out.samples, mem.summary.held_out.samples);
  EXPECT_NEAR(str.summary.fit.fit.RelMse(), mem.summary.fit.RelMse(), 1e-6);
  // The image means the paper lobe saw are the exact ones.
  EXPECT_LT(str.summary.lobe_mean_max_rel_diff, 1e-9);
  // The report has every key the in-memory report has.
  const nlohmann::json mem_report = mem.summary.ToJson(), str_report = str.summary.fit.ToJson();
  for (const auto& [key, value] : mem_report.items()) EXPECT_TRUE(str_report.contains(key)) << key;
  EXPECT_TRUE(str_report.contains("streaming"));
}

TEST(StreamFitTest, ReducedPass1KeepsTheLobeAndResidualClose) {
  photorig::testing::TempDir tmp;
  const SyntheticOptions so = FlatTextured();
  const auto syn = MakeSynthetic(so);
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  const core::ImageStack stack = Load(d);
  const FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  const FitResult mem = InMemory(d, stack, o);
  const StreamFitResult str = FitStreaming(d, o, Forced(16, 4), tmp / "m.exr");
  EXPECT_EQ(str.summary.reduce, 4);
  const core::Material m = core::ReadMaterial(tmp / "m.exr");
  const auto a = BlinnPhongParams::FromJson(mem.material.params, "memory");
  const auto b = BlinnPhongParams::FromJson(m.params, "stream");
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(b.kd[c], a.kd[c], kReducedLobeRelTol * a.kd[c]) << c;
    EXPECT_NEAR(b.ks[c], a.ks[c], kReducedLobeRelTol * a.ks[c]) << c;
    EXPECT_NEAR(b.n[c], a.n[c], kReducedExponentRelTol * a.n[c]) << c;
  }
  EXPECT_LT(MaxChannelDiff(mem.material, m, "s."), kReducedSAbsTol);
  EXPECT_LT(MaxChannelDiff(mem.material, m, "normal."), 1e-6);
  EXPECT_LT(MaxChannelDiff(mem.material, m, "mask"), 1e-6);
  EXPECT_GE(str.summary.lobe_mean_max_rel_diff, 0.0);
  EXPECT_LT(str.summary.lobe_mean_max_rel_diff, 0.02);
  EXPECT_NEAR(str.summary.fit.held_out.RelMse(), mem.summary.held_out.RelMse(),
              0.1 * mem.summary.held_out.RelMse() + 1e-5);
}

TEST(StreamFitTest, SphereGetsTheSamePerPixelPhotometricStereo) {
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(SmallSphere());
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  ASSERT_TRUE(d.mask.has_value());
  const core::ImageStack stack = Load(d);
  const FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kAuto);
  const FitResult mem = InMemory(d, stack, o);
  ASSERT_EQ(mem.summary.ToJson()["normals"]["used"], "ps");
  const StreamFitResult str = FitStreaming(d, o, Forced(9, 2), tmp / "m.exr");
  EXPECT_EQ(str.summary.fit.ToJson()["normals"]["used"], "ps") << str.summary.fit.ToJson()["normals"].dump();
  const core::Material m = core::ReadMaterial(tmp / "m.exr");
  // PS is per pixel: band by band it gives the same normals.
  EXPECT_LT(MaxChannelDiff(mem.material, m, "normal."), 1e-5);
  EXPECT_LT(MaxChannelDiff(mem.material, m, "mask"), 1e-6);
  EXPECT_NEAR(str.summary.fit.held_out.RelMse(), mem.summary.held_out.RelMse(),
              0.2 * mem.summary.held_out.RelMse() + 1e-4);
}

TEST(StreamFitTest, CalibratedCameraViewsMatchBandByBand) {
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(FlatTextured());
  core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  core::CameraGeometry cam;
  cam.intrinsics = {d.info.width, d.info.height, 80, 80, 30.2, 21.7, {-0.05, 0.01, 0, 0, 0}, "brown5"};
  cam.cam_from_sample.translation() = Eigen::Vector3d(2, -3, 150);
  cam.cam_from_sample.linear() = Eigen::AngleAxisd(3.1, Eigen::Vector3d(1, 0.1, 0).normalized()).toRotationMatrix();
  d.camera = cam;
  const core::ImageStack stack = Load(d);
  const FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  const FitResult mem = InMemory(d, stack, o);
  ASSERT_TRUE(mem.summary.ToJson()["geometry"]["per_pixel_view"].get<bool>());
  const StreamFitResult str = FitStreaming(d, o, Forced(5, 1), tmp / "m.exr");
  const core::Material m = core::ReadMaterial(tmp / "m.exr");
  EXPECT_EQ(m.params["camera"], mem.material.params["camera"]);
  // Views enter H, so s only agrees when every band used its own rows' views.
  EXPECT_LT(MaxChannelDiff(mem.material, m, "s."), 1e-4);
  EXPECT_NEAR(str.summary.fit.held_out.RelMse(), mem.summary.held_out.RelMse(), 1e-5);
}

TEST(StreamFitTest, OtherModelsStreamToo) {
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(FlatTextured());
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  const core::ImageStack stack = Load(d);
  for (ModelKind kind : {ModelKind::kPtm, ModelKind::kHsh3, ModelKind::kPhongSrf2}) {
    const FitOptions o = Options(kind, NormalsOptions::Mode::kFlat);
    const FitResult mem = InMemory(d, stack, o);
    FitStreaming(d, o, Forced(8, 1), tmp / "m.exr");
    const core::Material m = core::ReadMaterial(tmp / "m.exr");
    EXPECT_EQ(m.model, ModelName(kind));
    EXPECT_LT(MaxChannelDiff(mem.material, m), 1e-4) << ModelName(kind);
  }
}

TEST(StreamFitTest, RowReaderGivesLoadStackSamples) {
  photorig::testing::TempDir tmp;
  SyntheticOptions so = FlatTextured();
  so.lights = 3;
  const auto syn = MakeSynthetic(so);
  for (const auto& [ext, bits] : std::vector<std::pair<std::string, int>>{{".png", 16}, {".png", 8}, {".jpg", 8}}) {
    const fs::path dir = tmp / ("set" + std::to_string(bits) + ext.substr(1));
    const core::Dataset d = core::OpenDataset(WriteSet(syn, dir, ext, bits));
    const core::ImageStack stack = Load(d);
    for (int k = 0; k < d.size(); ++k) {
      auto r =
          core::ImageRowReader::Open(d.images[k], d.read, d.info.width, d.info.height, core::StackStorage::kUInt16);
      std::vector<uint16_t> rows(std::size_t(d.info.width) * 3 * 10);
      r->Skip(3);
      r->Read(10, rows.data());
      int64_t diff = 0;
      for (int y = 0; y < 10; ++y)
        for (int x = 0; x < d.info.width; ++x)
          for (int c = 0; c < 3; ++c)
            diff = std::max<int64_t>(diff, std::abs(int(rows[(std::size_t(y) * d.info.width + x) * 3 + c]) -
                                                    int(stack.U16(k).at(x, y + 3, c))));
      EXPECT_EQ(diff, 0) << ext << " " << bits << " bits, image " << k;
      EXPECT_EQ(r->next_row(), 13);
    }
    // Reduced decode: DCT scaling for JPEG, box means otherwise; both near the box means.
    const int f = 4, rw = (d.info.width + f - 1) / f, rh = (d.info.height + f - 1) / f;
    std::vector<uint16_t> red(std::size_t(rw) * rh * 3);
    const bool dct = core::ReadImageReduced(d.images[0], d.read, d.info.width, d.info.height, f,
                                            core::StackStorage::kUInt16, 1.0f, red.data(), nullptr);
    EXPECT_EQ(dct, ext == ".jpg");
    double worst = 0;
    for (int ry = 0; ry < rh - 1; ++ry)
      for (int rx = 0; rx < rw - 1; ++rx)
        for (int c = 0; c < 3; ++c) {
          double mean = 0;
          for (int y = ry * f; y < ry * f + f; ++y)
            for (int x = rx * f; x < rx * f + f; ++x) mean += stack.U16(0).at(x, y, c);
          mean /= f * f;
          worst = std::max(worst, std::fabs(mean - red[(std::size_t(ry) * rw + rx) * 3 + c]));
        }
    EXPECT_LT(worst, dct ? kDctMeanTol : 0.51) << ext;
  }
}

TEST(StreamFitTest, CorruptImageLeavesNoMaterial) {
  photorig::testing::TempDir tmp;
  SyntheticOptions so = FlatTextured();
  so.width = 64, so.height = 64, so.lights = 8;
  const auto syn = MakeSynthetic(so);
  const fs::path dir = WriteSet(syn, tmp / "set", ".jpg", 8);
  const core::Dataset d = core::OpenDataset(dir);
  // Truncate one JPEG after its header: pass 1 or pass 2 must fail with an InputError.
  const fs::path victim = d.images[6];
  const auto size = fs::file_size(victim);
  fs::resize_file(victim, size / 3);
  FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  o.holdout = 0;
  EXPECT_THROW(FitStreaming(d, o, Forced(8, 1), tmp / "m.exr"), core::InputError);
  EXPECT_FALSE(fs::exists(tmp / "m.exr"));
  for (const auto& e : fs::directory_iterator(tmp.path())) EXPECT_EQ(e.path().extension(), "") << e.path();
}

TEST(StreamFitTest, MaterialWriterIsAtomic) {
  photorig::testing::TempDir tmp;
  {
    core::MaterialWriter w(tmp / "a.exr", 4, 3, {"mask", "x"}, "phong", {{"k", 1}}, {});
    const std::vector<float> rows(4 * 2 * 2, 0.5f);
    w.WriteRows(2, rows.data());
    EXPECT_FALSE(fs::exists(tmp / "a.exr"));
  }  // destroyed uncommitted
  EXPECT_TRUE(fs::is_empty(tmp.path()));
  core::MaterialWriterOptions wo;
  wo.compression = "none";
  core::MaterialWriter w(tmp / "b.exr", 4, 3, {"mask", "x"}, "phong", {{"k", 1}}, {{"p", 2}}, wo);
  std::vector<float> rows(4 * 3 * 2);
  for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = float(i);
  w.WriteRows(1, rows.data());
  w.WriteRows(2, rows.data() + 8);
  w.Commit();
  const core::Material m = core::ReadMaterial(tmp / "b.exr");
  EXPECT_EQ(m.model, "phong");
  EXPECT_EQ(m.params["k"], 1);
  EXPECT_EQ(m.at(3, 2, 1), 23.0f);
  core::MaterialWriterOptions bad;
  bad.compression = "lzma";
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("lzma"), std::string::npos);
}

TEST(StreamFitTest, DecisionFollowsTheBudget) {
  core::Dataset d;
  d.info.width = 4608, d.info.height = 2592;
  d.images.assign(41, "x.jpg");
  d.lights.lights.resize(41);
  d.exposure_scale.assign(41, 1.0);
  FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kAuto);
  StreamFitOptions s;
  const StreamDecision big = DecideStreaming(d, o, s);
  EXPECT_TRUE(big.stream) << big.reason;
  EXPECT_GT(big.in_memory_bytes, int64_t(41) * 4608 * 2592 * 6);  // the 16-bit stack alone
  EXPECT_LT(big.streaming_bytes, int64_t(768) << 20) << big.reason;
  d.info.width = 612, d.info.height = 512;
  d.images.assign(96, "x.png");
  d.lights.lights.resize(96);
  d.exposure_scale.assign(96, 1.0);
  const StreamDecision ball = DecideStreaming(d, o, s);
  EXPECT_FALSE(ball.stream) << ball.reason;
  s.mode = StreamFitOptions::Mode::kAlways;
  EXPECT_TRUE(DecideStreaming(d, o, s).stream);
  s.band_rows = 0;
  std::string why;
  EXPECT_FALSE(s.IsValid(&why));
  EXPECT_NE(why.find("band_rows"), std::string::npos);
}

TEST(StreamFitTest, CliChoosesThePathAndSaysWhy) {
  const auto bin = photorig::testing::BinDir() / "photorig";
  if (!fs::exists(bin)) GTEST_SKIP() << "photorig binary not built at " << bin;
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(FlatTextured());
  const fs::path dir = WriteSet(syn, tmp / "set", ".jpg", 8);
  std::string out;
  // A small set stays in memory under --stream auto; --stream always forces the streaming
  // path, --stream never the in-memory one, and both say which ran and why.
  ASSERT_EQ(photorig::testing::RunCommand(bin.string() + " fit " + dir.string() + " -o " + (tmp / "s.exr").string() +
                                              " --model phong+srf --holdout 5 --stream always --band-rows 8",
                                          &out),
            0)
      << out;
  EXPECT_NE(out.find("memory: "), std::string::npos) << out;
  EXPECT_NE(out.find("streaming (forced)"), std::string::npos) << out;
  const auto report = nlohmann::json::parse(core::ReadFile(tmp / "s.report.json"));
  EXPECT_TRUE(report.contains("streaming")) << report.dump(1);
  EXPECT_GT(report["metrics"]["held_out"]["samples"].get<int64_t>(), 0);
  EXPECT_TRUE(fs::exists(tmp / "s.report.html"));
  ASSERT_EQ(photorig::testing::RunCommand(bin.string() + " fit " + dir.string() + " -o " + (tmp / "m.exr").string() +
                                              " --model phong+srf --holdout 5 --stream never --no-html",
                                          &out),
            0)
      << out;
  const auto mem = nlohmann::json::parse(core::ReadFile(tmp / "m.report.json"));
  EXPECT_FALSE(mem.contains("streaming"));
  EXPECT_NE(mem.value("memory_plan", std::string()).find("in memory"), std::string::npos);
  EXPECT_NE(
      photorig::testing::RunCommand(
          bin.string() + " fit " + dir.string() + " -o " + (tmp / "x.exr").string() + " --stream sometimes", &out),
      0);
  EXPECT_NE(out.find("--stream"), std::string::npos) << out;
}

TEST(StreamFitTest, LooIsRefusedWithAReason) {
  core::Dataset d;
  FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  o.loo = true;
  photorig::testing::ExpectInputError([&] { FitStreaming(d, o, Forced(8, 1), "never.exr"); }, {"--loo", "max-memory"});
}

// --- the tiled fit (fit/tiles.h) -----------------------------------------------------------------

TEST(TiledFitTest, TilesCoverEveryBandOnceAndEvenly) {
  for (int bands : {1, 2, 7, 64, 1001})
    for (int tiles : {1, 2, 3, 4, 16, 2000}) {
      const auto t = TileBands(bands, tiles);
      ASSERT_EQ(int(t.size()), std::min(bands, tiles));
      int next = 0, smallest = bands, largest = 0;
      for (const auto& [b0, b1] : t) {
        EXPECT_EQ(b0, next);
        EXPECT_GT(b1, b0);
        smallest = std::min(smallest, b1 - b0), largest = std::max(largest, b1 - b0);
        next = b1;
      }
      EXPECT_EQ(next, bands);
      EXPECT_LE(largest - smallest, 1) << bands << " bands, " << tiles << " tiles";
    }
}

// Every stage as its own "task": globals, the tiles in reverse order, the merge — against the
// untiled streaming fit of the same files: the same bytes.
void ExpectTiledEqualsStreamed(const core::Dataset& d, const FitOptions& o, const StreamFitOptions& s, int tiles,
                               const fs::path& tmp) {
  const StreamFitResult untiled = FitStreaming(d, o, s, tmp / "streamed.exr");
  const fs::path dir = tmp / "tiles";
  FitTileGlobals(d, o, s, tiles, dir);
  const int n = TileCount(dir);
  EXPECT_EQ(n, std::min(tiles, (d.info.height + s.band_rows - 1) / s.band_rows));
  for (int i = n - 1; i >= 0; --i) FitTile(d, o, s, dir, i);
  FitTile(d, o, s, dir, 0);  // a task re-run after a kill: replaces its files
  const StreamFitResult merged = MergeTiles(d, o, s, dir, tmp / "tiled.exr");
  EXPECT_EQ(core::ReadFile(tmp / "tiled.exr"), core::ReadFile(tmp / "streamed.exr"))
      << ModelName(o.model) << ", " << tiles << " tiles: the merged material differs from the streaming fit's";
  const auto &a = untiled.summary.fit, &b = merged.summary.fit;
  EXPECT_EQ(a.model, b.model);
  EXPECT_NEAR(a.fit.RelMse(), b.fit.RelMse(), 1e-12 * std::max(1.0, a.fit.RelMse()));
  EXPECT_EQ(a.fit.samples, b.fit.samples);
  EXPECT_NEAR(a.held_out.RelMse(), b.held_out.RelMse(), 1e-12 * std::max(1.0, a.held_out.RelMse()));
  ASSERT_EQ(a.linear.has_value(), b.linear.has_value());
  if (a.linear) {
    const LinearFitSummary &la = a.linear->fit, &lb = b.linear->fit;
    EXPECT_EQ(la.pixels, lb.pixels);
    EXPECT_EQ(la.samples, lb.samples);
    EXPECT_EQ(la.weighted_samples, lb.weighted_samples);
    EXPECT_EQ(la.no_data_pixels, lb.no_data_pixels);
    EXPECT_EQ(la.ill_conditioned_pixels, lb.ill_conditioned_pixels);
    EXPECT_NEAR(la.cond_log10_mean, lb.cond_log10_mean, 1e-12);
  }
  ASSERT_TRUE(a.normals && b.normals);
  EXPECT_EQ(a.normals->used.mode, b.normals->used.mode);
  ASSERT_TRUE(b.tiles.has_value());
  EXPECT_EQ(static_cast<int>(b.tiles->tiles.size()), n);
  // The report's preview: the same material samples and the same measured samples.
  EXPECT_EQ(MaxChannelDiff(untiled.preview, merged.preview), 0.0);
  ASSERT_EQ(untiled.shown_lights, merged.shown_lights);
  for (int k : merged.shown_lights)
    for (int y = 0; y < merged.preview_stack->height(); ++y)
      for (int x = 0; x < merged.preview_stack->width(); ++x)
        for (int c = 0; c < 3; ++c)
          ASSERT_EQ(untiled.preview_stack->Value(k, x, y, c), merged.preview_stack->Value(k, x, y, c))
              << "light " << k << " at " << x << "," << y;
  EXPECT_EQ(untiled.preview_mask, merged.preview_mask);
}

TEST(TiledFitTest, MergedMaterialIsTheStreamingFitsByteForByte) {
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(FlatTextured());
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  for (ModelKind kind : {ModelKind::kPhongSrf, ModelKind::kPtm, ModelKind::kLambert}) {
    const fs::path t = tmp / ModelName(kind);
    fs::create_directories(t);
    ExpectTiledEqualsStreamed(d, Options(kind, NormalsOptions::Mode::kFlat), Forced(4, 2), 3, t);
  }
}

TEST(TiledFitTest, SphereWithMaskAndModelSelection) {
  // Bands outside the mask (the stand-in rows), per-band photometric stereo, --model auto.
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(SmallSphere());
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kAuto);
  o.auto_model = true;
  // Two pass-1 runs are compared (the untiled fit fits its own globals), so this also checks
  // that pass 1 is reproducible on two threads (the normals' sums were once summed per worker,
  // in the order the workers finished, which tipped the selection now and then).
  fs::create_directories(tmp / "fit");
  ExpectTiledEqualsStreamed(d, o, Forced(5, 2), 4, tmp / "fit");
}

TEST(TiledFitTest, RefusesAFolderMadeWithOtherOptionsAndAMissingTile) {
  photorig::testing::TempDir tmp;
  const auto syn = MakeSynthetic(FlatTextured());
  const core::Dataset d = core::OpenDataset(WriteSet(syn, tmp / "set"));
  const FitOptions o = Options(ModelKind::kPhongSrf, NormalsOptions::Mode::kFlat);
  const fs::path dir = tmp / "tiles";
  FitTileGlobals(d, o, Forced(4, 2), 3, dir);
  try {
    FitTile(d, o, Forced(8, 2), dir, 0);
    ADD_FAILURE() << "a tile with other band rows was fitted";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("band_rows"), std::string::npos) << e.what();
  }
  EXPECT_THROW(FitTile(d, o, Forced(4, 2), dir, 3), core::InputError);  // out of range
  FitTile(d, o, Forced(4, 2), dir, 0);
  FitTile(d, o, Forced(4, 2), dir, 2);
  try {
    MergeTiles(d, o, Forced(4, 2), dir, tmp / "m.exr");
    ADD_FAILURE() << "merged without tile 1";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tile 1"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(tmp / "m.exr"));
  // A truncated tile file is an error naming it, and leaves no material.
  FitTile(d, o, Forced(4, 2), dir, 1);
  const fs::path rows = dir / "tile-1.exr";
  const std::string bytes = core::ReadFile(rows);
  {
    std::ofstream f(rows, std::ios::binary | std::ios::trunc);
    f.write(bytes.data(), std::streamsize(bytes.size() / 2));
  }
  try {
    MergeTiles(d, o, Forced(4, 2), dir, tmp / "m.exr");
    ADD_FAILURE() << "merged a truncated tile";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("tile-1.exr"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(tmp / "m.exr"));
}

}  // namespace
}  // namespace photorig::fit
