// The on-disk contracts: capture.json, calibration.json and the material EXR round-trip, and
// their readers reject malformed input with the key and the expected form.
#include <gtest/gtest.h>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "core/material_model.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

namespace fs = std::filesystem;
using testing::ExpectInputError;

CaptureSet SampleSet() {
  CaptureSet set;
  set.camera = {8, 6, "YUYV", 10000, 1.0};
  for (int id = 0; id < 3; ++id) {
    CaptureLed led;
    led.id = id;
    led.position_mm = Eigen::Vector3d(100.0 * (id - 1), 0, 200);
    led.intensity = Eigen::Vector3f(1, 0.9f, 0.8f);
    set.leds.push_back(led);
    set.states.push_back({"led" + std::to_string(id), core::StateKind::kLight, {id}, {10000}});
  }
  set.states.push_back({"dark-start", core::StateKind::kDark, {}, {10000}});
  return set;
}

TEST(CaptureSet, RoundTripAndMissingStates) {
  testing::TempDir dir;
  CaptureSet set = SampleSet();
  set.frames.push_back({0, "frames/led0.png", 10000, 4, 123456789, {10, 11, 12, 13}, false});
  WriteCaptureSet(dir.path(), set);
  const CaptureSet back = ReadCaptureSet(dir.path());
  ASSERT_EQ(back.states.size(), 4u);
  ASSERT_EQ(back.frames.size(), 1u);
  EXPECT_EQ(back.frames[0].sequence, (std::vector<int64_t>{10, 11, 12, 13}));
  EXPECT_EQ(back.frames[0].timestamp_ns, 123456789);
  EXPECT_EQ(back.MissingStates(), (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(back.leds[2].position_mm->x(), 100.0);
  EXPECT_FALSE(back.complete);
}

TEST(CaptureSet, OpensAsDatasetWithPointLightsFromRig) {
  testing::TempDir dir;
  CaptureSet set = SampleSet();
  fs::create_directories(dir / "frames");
  for (int i = 0; i < 3; ++i) {
    Image im(8, 6, 3, 0.1f * (i + 1));
    WriteImage(dir / ("frames/led" + std::to_string(i) + ".png"), im.view(), {.bits = 16});
  }
  for (int i = 0; i < 3; ++i) {
    set.frames.push_back({i, "frames/led" + std::to_string(i) + ".png", i == 2 ? 20000.0 : 10000.0, 1, 0, {}, false});
  }
  WriteCaptureSet(dir.path(), set);
  const Dataset d = OpenDataset(dir.path());
  EXPECT_EQ(d.format, DatasetFormat::kCaptureSet);
  ASSERT_EQ(d.size(), 3);
  EXPECT_EQ(d.lights.model, LightModel::kPoint);
  EXPECT_NEAR(d.lights.lights[0].position_in_sample_mm->x(), -100, 1e-12);
  EXPECT_DOUBLE_EQ(d.exposure_scale[2], 0.5);  // twice the median exposure
}

TEST(CaptureSet, MalformedDocumentsNameTheKey) {
  testing::TempDir dir;
  const auto write = [&](nlohmann::json j) { testing::WriteText(dir / "capture.json", j.dump()); };
  nlohmann::json good = ToJson(SampleSet());

  nlohmann::json j = good;
  j["format"] = "photorig.capture/9";
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"capture.json", "/format", "photorig.capture/1"});

  j = good;
  j["leds"][1]["id"] = 0;
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"/leds/1/id", "unique"});

  j = good;
  j["frames"] = {{{"state", 0}, {"file", "../../etc/passwd"}}};
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"/frames/0/file", "inside the capture folder"});

  j = good;
  j["frames"] = {{{"state", 7}, {"file", "frames/x.png"}}};
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"/frames/0/state", "index into /states"});

  j = good;
  j["states"][0]["leds"] = {42};
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"/states/0/leds/0", "LED listed"});

  j = good;
  j["camera"].erase("width");
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"/camera/width", "missing"});

  j = good;
  j["leds"][0]["intensity"] = {1, "a", 1};
  write(j);
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"/leds/0/intensity/1", "a number"});

  testing::WriteText(dir / "capture.json", "{\n  \"format\": \"photorig.capture/1\",\n  \"camera\": {,\n}");
  ExpectInputError([&] { ReadCaptureSet(dir.path()); }, {"capture.json:3", "invalid JSON"});

  // A listed frame that is missing on disk.
  j = good;
  j["frames"] = {{{"state", 0}, {"file", "frames/led0.png"}}};
  write(j);
  ExpectInputError([&] { OpenDataset(dir.path()); }, {"frames/led0.png", "missing"});
}

TEST(Calibration, RoundTripAndGeometry) {
  testing::TempDir dir;
  Calibration c;
  CameraGeometry g;
  g.intrinsics = {640, 480, 800, 800, 320, 240, {-0.1, 0.01, 0, 0, 0}, "brown5"};
  // Camera 300 mm above the sample, looking down: sample z up = camera -z.
  Eigen::Matrix3d r;
  r << 1, 0, 0, 0, -1, 0, 0, 0, -1;
  g.cam_from_sample.linear() = r;
  g.cam_from_sample.translation() = Eigen::Vector3d(0, 0, 300);
  c.camera = g;
  c.light_model = LightModel::kPoint;
  c.leds.push_back(
      {5, Eigen::Vector3d(0, 0.6, 0.8), Eigen::Vector3d(0, 150, 200), 0.5, Eigen::Vector3f(1, 1, 1), 0.9, "spheres"});
  WriteCalibration(dir / "calibration.json", c);
  const Calibration back = ReadCalibration(dir / "calibration.json");
  ASSERT_TRUE(back.camera.has_value());
  EXPECT_DOUBLE_EQ(back.camera->intrinsics.fx, 800);
  EXPECT_EQ(back.light_model, LightModel::kPoint);
  EXPECT_NEAR(back.leds[0].position_in_sample_mm->y(), 150, 1e-12);
  // The principal point sees the sample origin straight down.
  const auto p = back.camera->PointOnSample(320, 240);
  ASSERT_TRUE(p.has_value());
  EXPECT_NEAR(p->norm(), 0, 1e-9);
  EXPECT_NEAR(back.camera->ViewDirInSample(320, 240).z(), 1.0, 1e-12);
  // Project/Unproject are inverse with distortion.
  const Eigen::Vector2d px = g.intrinsics.Project(Eigen::Vector3d(0.2, -0.15, 1.0));
  const Eigen::Vector3d ray = g.intrinsics.Unproject(px.x(), px.y());
  EXPECT_NEAR(ray.x(), 0.2, 1e-7);
  EXPECT_NEAR(ray.y(), -0.15, 1e-7);
  EXPECT_THROW(back.Lights({6}, dir / "calibration.json"), InputError);
}

TEST(Calibration, RejectsNonRotation) {
  testing::TempDir dir;
  testing::WriteText(dir / "c.json", R"({"format":"photorig.calibration/1","leds":[],
    "camera":{"intrinsics":{"width":4,"height":4,"fx":1,"fy":1,"cx":2,"cy":2},
    "cam_from_sample":{"rotation":[[2,0,0],[0,1,0],[0,0,1]],"translation_mm":[0,0,1]}}})");
  ExpectInputError([&] { ReadCalibration(dir / "c.json"); }, {"/camera/cam_from_sample/rotation", "rotation matrix"});
}

TEST(Material, RoundTripWithMetadata) {
  testing::TempDir dir;
  Material m(5, 3, {"mask", "s.R.x", "s.R.y", "s.R.z"});
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 5; ++x)
      for (int c = 0; c < 4; ++c) m.at(x, y, c) = 0.1f * x - 0.05f * y + c;
  m.model = "phong+srf";
  m.params = {{"kd", {0.5, 0.4, 0.3}}, {"n", 42.0}};
  m.provenance = {{"dataset", "x"}};
  WriteMaterial(dir / "m.exr", m);
  const Material back = ReadMaterial(dir / "m.exr");
  EXPECT_EQ(back.model, "phong+srf");
  EXPECT_EQ(back.params["n"].get<double>(), 42.0);
  EXPECT_EQ(back.channel_names(), m.channel_names());
  EXPECT_EQ(back.RequireChannel("s.R.y"), 2);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 5; ++x)
      for (int c = 0; c < 4; ++c) EXPECT_FLOAT_EQ(back.at(x, y, c), m.at(x, y, c));
  EXPECT_THROW(back.RequireChannel("nope"), InputError);
}

TEST(Material, ForeignAndTruncatedFilesAreRefused) {
  testing::TempDir dir;
  Image im(4, 4, 3, 0.5f);
  WriteImage(dir / "plain.exr", im.view(), {.bits = 32});
  ExpectInputError([&] { ReadMaterial(dir / "plain.exr"); }, {"plain.exr", "not a photorig material"});
  ExpectInputError([&] { ReadMaterial(dir / "none.exr"); }, {"none.exr", "not found"});
  Material m(64, 64, {"a", "b", "c"});
  WriteMaterial(dir / "m.exr", m);
  fs::resize_file(dir / "m.exr", fs::file_size(dir / "m.exr") / 3);
  EXPECT_THROW(ReadMaterial(dir / "m.exr"), InputError);
}

TEST(Fs, AtomicWriteReplacesWholeFiles) {
  testing::TempDir dir;
  WriteFileAtomic(dir / "a.txt", "first");
  WriteFileAtomic(dir / "a.txt", "second");
  EXPECT_EQ(ReadFile(dir / "a.txt"), "second");
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir.path())) ++n;
  EXPECT_EQ(n, 1);
  EXPECT_THROW(WriteFileAtomic(dir / "no/such/dir/a.txt", "x"), SystemError);
}

// The material-model catalogue: the channel layout of every model is the on-disk contract of
// docs/formats.md, written out here in full so that an edit to the catalogue that moves a
// channel fails (a new model adds its line).
TEST(MaterialCatalogue, ChannelLayoutsAreTheDocumentedOnes) {
  auto join = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& n : v) s += (s.empty() ? "" : " ") + n;
    return s;
  };
  const std::string base = "mask normal.x normal.y normal.z";
  const std::vector<std::pair<MaterialModel, std::string>> expected = {
      {MaterialModel::kPhongSrf, " s.R.x s.R.y s.R.z s.G.x s.G.y s.G.z s.B.x s.B.y s.B.z cond"},
      {MaterialModel::kPhong, ""},
      {MaterialModel::kPtm,
       " ptm.R.0 ptm.R.1 ptm.R.2 ptm.R.3 ptm.R.4 ptm.R.5 ptm.G.0 ptm.G.1 ptm.G.2 ptm.G.3 ptm.G.4 ptm.G.5"
       " ptm.B.0 ptm.B.1 ptm.B.2 ptm.B.3 ptm.B.4 ptm.B.5"},
      {MaterialModel::kPtmLrgb, " ptm.Y.0 ptm.Y.1 ptm.Y.2 ptm.Y.3 ptm.Y.4 ptm.Y.5 rgb.R rgb.G rgb.B"},
      {MaterialModel::kHsh2,
       " hsh.R.0 hsh.R.1 hsh.R.2 hsh.R.3 hsh.G.0 hsh.G.1 hsh.G.2 hsh.G.3 hsh.B.0 hsh.B.1 hsh.B.2 hsh.B.3"},
      {MaterialModel::kHsh3,
       " hsh.R.0 hsh.R.1 hsh.R.2 hsh.R.3 hsh.R.4 hsh.R.5 hsh.R.6 hsh.R.7 hsh.R.8"
       " hsh.G.0 hsh.G.1 hsh.G.2 hsh.G.3 hsh.G.4 hsh.G.5 hsh.G.6 hsh.G.7 hsh.G.8"
       " hsh.B.0 hsh.B.1 hsh.B.2 hsh.B.3 hsh.B.4 hsh.B.5 hsh.B.6 hsh.B.7 hsh.B.8"},
      {MaterialModel::kLambert, " albedo.R albedo.G albedo.B"},
      {MaterialModel::kPhongSrfAlbedo, " s.R.x s.R.y s.R.z a.R s.G.x s.G.y s.G.z a.G s.B.x s.B.y s.B.z a.B"},
      {MaterialModel::kPhongSrf2,
       " q.R.0 q.R.1 q.R.2 q.R.3 q.R.4 q.R.5 q.G.0 q.G.1 q.G.2 q.G.3 q.G.4 q.G.5 q.B.0 q.B.1 q.B.2 q.B.3 q.B.4 q.B.5"},
      {MaterialModel::kWardSrf, " s.R.x s.R.y s.R.z s.G.x s.G.y s.G.z s.B.x s.B.y s.B.z"},
      {MaterialModel::kMultiPhongSrf, " s.R.x s.R.y s.R.z s.G.x s.G.y s.G.z s.B.x s.B.y s.B.z label"},
      {MaterialModel::kBlend, ""},  // its parts' channels follow under "b<k>." (core/blend.h)
  };
  ASSERT_EQ(expected.size(), AllModels().size());
  for (const auto& [model, channels] : expected) {
    SCOPED_TRACE(ModelName(model));
    EXPECT_EQ(join(MaterialChannels(model)), base + channels);
    // Terms: colour c's term j at c * LinearTerms + j (one set for the luminance model).
    const int terms = LinearTerms(model);
    EXPECT_EQ(int(TermChannels(model).size()), (ModelInfo(model).luminance ? 1 : 3) * terms);
    // What a renderer uploads: every channel but mask, normals and the diagnostics.
    const auto& coefficients = CoefficientChannels(model);
    EXPECT_EQ(std::find(coefficients.begin(), coefficients.end(), "cond"), coefficients.end());
    EXPECT_EQ(coefficients.size() + 4 + (model == MaterialModel::kPhongSrf ? 1 : 0), MaterialChannels(model).size());
  }
  EXPECT_EQ(BytesPerPixel(MaterialModel::kPhongSrf), 4 * 14);
  EXPECT_EQ(BytesPerPixel(MaterialModel::kWardSrf), 52);
  EXPECT_EQ(BytesPerPixel(MaterialModel::kMultiPhongSrf), 53);  // "label" is one byte
}

TEST(MaterialCatalogue, NamesParseBackAndUnknownNamesDoNot) {
  for (MaterialModel model : AllModels()) {
    ASSERT_TRUE(ParseModelName(ModelName(model)).has_value()) << ModelName(model);
    EXPECT_EQ(*ParseModelName(ModelName(model)), model);
    EXPECT_EQ(&ModelInfo(model), &kMaterialModels[int(model)]);
    EXPECT_NE(ModelNameList().find(ModelName(model)), std::string::npos);
    EXPECT_NE(std::string(ModelInfo(model).summary), "");
  }
  EXPECT_EQ(ParseModelName("paper"), MaterialModel::kPhongSrf);
  EXPECT_FALSE(ParseModelName("Phong").has_value());
  EXPECT_FALSE(ParseModelName("").has_value());
  EXPECT_EQ(ModelNameList().rfind("phong+srf, phong, ptm", 0), 0u);
}

TEST(MaterialCatalogue, ClassesFollowTheLobeAndTheBasis) {
  for (MaterialModel model : AllModels()) {
    SCOPED_TRACE(ModelName(model));
    const MaterialModelInfo& info = ModelInfo(model);
    // Light-basis models are the only ones that ignore the normal; the extended ones are the
    // only ones the streaming fit cannot do.
    EXPECT_EQ(UsesNormals(model), !IsLightBasis(info.basis));
    EXPECT_EQ(Streamable(model), !IsExtendedModel(model) && !IsBlend(model));
    EXPECT_FALSE(IsLightBasis(info.basis) && IsPixelBasis(info.basis));
    EXPECT_LE(BasisTerms(info.basis), kMaxBasisTerms);
    // A lobe and basis pair the fit knows (material_model.h, MaterialModelInfo).
    const bool no_or_phong = info.lobe == LobeKind::kNone || info.lobe == LobeKind::kBlinnPhong;
    const bool pair_known = (no_or_phong && (IsPixelBasis(info.basis) || info.basis == Basis::kNone)) ||
                            (info.lobe == LobeKind::kNone && IsLightBasis(info.basis)) ||
                            (info.lobe != LobeKind::kNone && info.basis == Basis::kHalfVector);
    EXPECT_TRUE(pair_known);
    EXPECT_TRUE(!info.luminance || IsLightBasis(info.basis));
    // PixelBasis / LightBasis write exactly BasisTerms values for their own kind, none otherwise.
    const float n[3] = {0, 0, 1}, l[3] = {0.6f, 0, 0.8f}, h[3] = {0.31622776f, 0, 0.9486833f};
    float out[kMaxBasisTerms + 1];
    std::fill(std::begin(out), std::end(out), -7.0f);
    const int written =
        IsLightBasis(info.basis) ? LightBasis(info.basis, l, out) : PixelBasis(info.basis, n, l, h, out);
    const bool has_formula = IsLightBasis(info.basis) || IsPixelBasis(info.basis);
    EXPECT_EQ(written, has_formula ? BasisTerms(info.basis) : 0);
    for (int j = 0; j <= kMaxBasisTerms; ++j) EXPECT_EQ(out[j] == -7.0f, j >= written) << j;
  }
  EXPECT_TRUE(UsesLobe(MaterialModel::kPhongSrf2));
  EXPECT_FALSE(UsesLobe(MaterialModel::kWardSrf));
  EXPECT_TRUE(IsResidualModel(MaterialModel::kLambert));
  EXPECT_TRUE(IsLightBasisModel(MaterialModel::kPtmLrgb));
}

}  // namespace
}  // namespace photorig::core
