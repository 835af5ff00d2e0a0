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
    set.states.push_back({"led" + std::to_string(id), "light", {id}, {10000}});
  }
  set.states.push_back({"dark-start", "dark", {}, {10000}});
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

}  // namespace
}  // namespace photorig::core
