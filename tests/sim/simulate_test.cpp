// The simulator's outputs: the same seed gives the same bytes; the capture set, recording and
// truth are complete and consistent with each other and with the rig; the pixel formats
// round-trip; material files are checked like every other input.

#include "sim/simulate.h"

#include <gtest/gtest.h>

#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "rig-config/recording.h"
#include "rig-config/rig.h"
#include "sim/pixel_format.h"
#include "tests/testing/testing.h"

namespace photorig::sim {
namespace {

namespace fs = std::filesystem;

// A tiny rig: 3 LEDs, 96×64, a small board and one sphere.
std::string TinyRig(const std::string& pixel_format, const std::string& sequence_extra = "") {
  return "name: tiny\n"
         "camera:\n"
         "  width: 96\n  height: 64\n  pixel_format: " +
         pixel_format +
         "\n  fps: 30\n  exposure_us: 8000\n"
         "  intrinsics_guess: {fx: 150, fy: 150, cx: 47.5, cy: 31.5, distortion: [-0.02, 0, 0, 0, 0]}\n"
         "  mount: {position_mm: [2, -3, 200], look_at_mm: [0, 0, 0], up: [0, 1, 0]}\n"
         "leds:\n"
         "  - {id: 0, line: 4, position_mm: [100, 0, 60]}\n"
         "  - {id: 1, line: 5, position_mm: [-50, 86, 60], intensity: [1, 0.9, 0.8]}\n"
         "  - {id: 7, chip: gpiochip1, line: 0, active: low, position_mm: [0, -40, 140]}\n"
         "sequence: {settle_frames: 2, frames_per_state: 2, dark_frames: 1" +
         sequence_extra +
         "}\n"
         "targets:\n"
         "  apriltag_board: {tag_size_mm: 16, rows: 3, cols: 4, spacing_mm: 4}\n"
         "  mirror_spheres: [{radius_mm: 8, centre_mm: [-52, 0, 8]}]\n"
         "sample: {size_mm: [30, 30]}\n";
}

SimulateOptions Options(uint64_t seed) {
  SimulateOptions o;
  o.scene.seed = seed;
  o.scene.threads = 2;
  o.scene.supersampling = 2;
  o.board_views.count = 0;  // the hand-held board views have their own test
  return o;
}

std::string Slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// Every regular file under dir, relative path → bytes.
std::map<std::string, std::string> Tree(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = Slurp(e.path());
  }
  return files;
}

TEST(SimSimulate, SameSeedSameBytesOtherSeedOtherFrames) {
  const rigconfig::Rig rig = rigconfig::ParseRig(TinyRig("YUYV"), "tiny.yaml");
  testing::TempDir a, b, c;
  Simulate(rig, Options(5), a.path());
  SimulateOptions threads1 = Options(5);
  threads1.scene.threads = 1;  // the thread count must not change a byte
  Simulate(rig, threads1, b.path());
  Simulate(rig, Options(6), c.path());
  const auto ta = Tree(a.path()), tb = Tree(b.path()), tc = Tree(c.path());
  ASSERT_GT(ta.size(), 20u);
  ASSERT_EQ(ta.size(), tb.size());
  for (const auto& [name, bytes] : ta) {
    ASSERT_TRUE(tb.count(name)) << name;
    if (name == "truth/material.exr") continue;  // core::WriteMaterial stamps the write time
    EXPECT_TRUE(bytes == tb.at(name)) << name << " differs between two runs with seed 5";
  }
  const core::Material ma = core::ReadMaterial(a.path() / "truth/material.exr");
  const core::Material mb = core::ReadMaterial(b.path() / "truth/material.exr");
  ASSERT_EQ(ma.channels(), mb.channels());
  EXPECT_TRUE(std::equal(ma.data(), ma.data() + std::size_t(ma.width()) * ma.height() * ma.channels(), mb.data()));
  EXPECT_NE(ta.at("recording/frames/000004.raw"), tc.at("recording/frames/000004.raw"));
  EXPECT_NE(ta.at("truth/truth.json"), tc.at("truth/truth.json"));
}

TEST(SimSimulate, CaptureRecordingAndTruthAreConsistent) {
  const rigconfig::Rig rig = rigconfig::ParseRig(TinyRig("YUYV"), "tiny.yaml");
  testing::TempDir out;
  const SimulateSummary s = Simulate(rig, Options(1), out.path());
  EXPECT_TRUE(s.ok);
  EXPECT_NE(s.BriefReport().find("3 LEDs"), std::string::npos) << s.BriefReport();
  EXPECT_EQ(s.states, 6);  // dark-start, 3 LEDs, board, dark-end (rig-config/plan.h)

  // The capture set reads back through core, with every frame on disk.
  const core::CaptureSet set = core::ReadCaptureSet(out.path() / "capture");
  EXPECT_TRUE(set.complete);
  ASSERT_EQ(set.states.size(), 6u);
  EXPECT_EQ(set.states[0].name, "dark-start");
  EXPECT_EQ(set.states[0].kind, core::StateKind::kDark);
  EXPECT_EQ(set.states[5].name, "dark-end");
  EXPECT_EQ(set.states[1].name, "led00");
  EXPECT_EQ(set.states[3].name, "led07");
  EXPECT_EQ(set.states[4].kind, core::StateKind::kBoard);
  EXPECT_TRUE(set.MissingStates().empty());
  EXPECT_EQ(set.camera.pixel_format, "YUYV");
  EXPECT_EQ(set.rig["name"], "tiny");
  for (const auto& f : set.frames) {
    const core::ImageInfo info = core::ReadImageInfo(out.path() / "capture" / f.file);
    EXPECT_EQ(info.width, 96);
    EXPECT_EQ(info.bits_per_sample, 16);
    EXPECT_EQ(info.channels, 3);
    EXPECT_EQ(f.frames_averaged, set.states[f.state].kind == core::StateKind::kDark ? 1 : 2);
    EXPECT_EQ(f.sequence.size(), std::size_t(f.frames_averaged));
  }
  // A lit frame is brighter than the dark one.
  const core::Image dark = core::ReadImage(out.path() / "capture/frames/dark-start.png");
  const core::Image lit = core::ReadImage(out.path() / "capture/frames/led07.png");
  double sd = 0, sl = 0;
  for (std::size_t i = 0; i < dark.size(); ++i) {
    sd += dark.data()[i];
    sl += lit.data()[i];
  }
  EXPECT_GT(sl, 10 * sd);

  // The recording: frames in order, the settle frames after a switch marked unsettled, the
  // right number of bytes, GPIO events that light each LED once and leave all off.
  const nlohmann::json rec = nlohmann::json::parse(core::ReadFile(out.path() / "recording/recording.json"));
  EXPECT_EQ(rec["format"], rigconfig::kRecordingFormat);
  const auto& frames = rec["frames"];
  ASSERT_EQ(frames.size(), std::size_t(s.recorded_frames));
  EXPECT_EQ(frames.size(), 6u * 4u - 2u);  // (2 settle + 2 kept) per state, the two dark ones keep 1
  int64_t last_t = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i]["sequence"], i);
    EXPECT_GT(frames[i]["timestamp_ns"].get<int64_t>(), last_t);
    last_t = frames[i]["timestamp_ns"];
    EXPECT_EQ(fs::file_size(out.path() / "recording" / frames[i]["file"].get<std::string>()), 96u * 64u * 2u);
  }
  const auto& states = rec["states"];
  ASSERT_EQ(states.size(), 6u);
  for (std::size_t si = 1; si < states.size(); ++si) {
    const auto& ids = states[si]["frames"];
    ASSERT_EQ(ids.size(), states[si]["kind"] == "dark" ? 3u : 4u);
    const auto& first = frames[ids[0].get<int>()];
    EXPECT_FALSE(first["settled"]) << "the first frame after a switch is exposed across it";
    EXPECT_EQ(first["blend"].size(), 2u);
    EXPECT_TRUE(frames[ids.back().get<int>()]["settled"]);
  }
  std::map<int, int> on_events;
  std::map<int, bool> state;
  for (const auto& e : rec["gpio_events"]) {
    const int led = e["led"];
    const bool on = e["on"];
    state[led] = on;
    if (on) ++on_events[led];
    if (led == 7) {
      EXPECT_EQ(e["value"].get<int>(), on ? 0 : 1) << "LED 7 is active low";
    }
  }
  for (int id : {0, 1, 7}) {
    // Switched on for its own state and again for the board — except LED 7, the last in the
    // sequence, which stays lit into the board state.
    EXPECT_EQ(on_events[id], id == 7 ? 1 : 2) << "LED " << id;
    EXPECT_FALSE(state[id]) << "LED " << id << " left on";
  }

  // The truth: geometry as calibration.json, image-space maps, per-tag corners.
  const core::Calibration cal = core::ReadCalibration(out.path() / "truth/calibration.json");
  ASSERT_TRUE(cal.camera.has_value());
  EXPECT_EQ(cal.leds.size(), 3u);
  EXPECT_EQ(cal.light_model, core::LightModel::kPoint);
  const core::Material m = core::ReadMaterial(out.path() / "truth/material.exr");
  EXPECT_EQ(m.width(), 96);
  const int mask = m.RequireChannel("mask");
  int sample_pixels = 0;
  for (int y = 0; y < m.height(); ++y) {
    for (int x = 0; x < m.width(); ++x) sample_pixels += m.at(x, y, mask) > 0.5f;
  }
  const nlohmann::json truth = nlohmann::json::parse(core::ReadFile(out.path() / "truth/truth.json"));
  EXPECT_EQ(truth["sample_pixels"].get<int>(), sample_pixels);
  EXPECT_GT(sample_pixels, 200);
  // 12 cells of pitch 20 mm; the 6 whose printed tag (with its white border) would overlap the
  // 30 × 30 mm sample are left empty.
  EXPECT_EQ(truth["board"]["tags"].size(), 6u);
  EXPECT_EQ(truth["leds"].size(), 3u);
  EXPECT_EQ(truth["leds"][0]["sphere_highlights"].size(), 1u);
}

TEST(SimSimulate, HandHeldBoardViewsAreInTheCaptureSetOnly) {
  const rigconfig::Rig rig = rigconfig::ParseRig(TinyRig("YUYV"), "tiny.yaml");
  testing::TempDir plain, views;
  Simulate(rig, Options(1), plain.path());
  SimulateOptions o = Options(1);
  o.board_views.count = 3;
  const SimulateSummary s = Simulate(rig, o, views.path());
  EXPECT_EQ(s.board_views, 3);
  EXPECT_EQ(s.states, 6 + 3);
  const core::CaptureSet set = core::ReadCaptureSet(views.path() / "capture");
  ASSERT_EQ(set.states.size(), 9u);
  EXPECT_TRUE(set.MissingStates().empty());
  const core::Image board = core::ReadImage(views.path() / "capture/frames/board.png");
  int64_t last_sequence = 0;
  for (int v = 0; v < 3; ++v) {
    const core::CaptureState& st = set.states[6 + v];
    EXPECT_EQ(st.kind, core::StateKind::kBoardView);
    EXPECT_EQ(st.name, "board_view0" + std::to_string(v));
    // A different picture from the board on the plane, with the print's contrast in it.
    const core::Image im = core::ReadImage(views.path() / "capture" / set.frames[set.FrameOfState(6 + v)].file);
    double diff = 0, lo = 1, hi = 0;
    for (std::size_t i = 0; i < im.size(); ++i) {
      diff += std::abs(im.data()[i] - board.data()[i]);
      lo = std::min<double>(lo, im.data()[i]);
      hi = std::max<double>(hi, im.data()[i]);
    }
    EXPECT_GT(diff / im.size(), 0.02);
    EXPECT_GT(hi - lo, 0.3);
    EXPECT_GT(set.frames[set.FrameOfState(6 + v)].sequence.front(), last_sequence);
    last_sequence = set.frames[set.FrameOfState(6 + v)].sequence.back();
  }
  // The recording is the same as without the views; the truth has their poses.
  EXPECT_EQ(Slurp(plain.path() / "recording/recording.json"), Slurp(views.path() / "recording/recording.json"));
  const nlohmann::json truth = nlohmann::json::parse(core::ReadFile(views.path() / "truth/truth.json"));
  ASSERT_EQ(truth["board_views"].size(), 3u);
  EXPECT_EQ(truth["board_views"][0]["state"], "board_view00");
}

TEST(SimSimulate, ExposureBracketsMergeToTheShortest) {
  const rigconfig::Rig rig =
      rigconfig::ParseRig(TinyRig("RGB24", ", exposure_brackets_us: [2000, 8000]"), "bracket.yaml");
  testing::TempDir out;
  SimulateOptions o = Options(2);
  o.write_recording = false;
  Simulate(rig, o, out.path());
  const core::CaptureSet set = core::ReadCaptureSet(out.path() / "capture");
  ASSERT_EQ(set.frames.size(), 6u);
  EXPECT_TRUE(set.frames[1].hdr);
  EXPECT_EQ(set.frames[1].exposure_us, 2000);
  EXPECT_FALSE(fs::exists(out.path() / "recording"));
}

TEST(SimPixelFormat, RoundTrips) {
  core::Image img(8, 2, 3);
  for (int i = 0; i < 8; ++i) {
    for (int c = 0; c < 3; ++c) {
      img.at(i, 0, c) = i / 7.0f;            // greys
      img.at(i, 1, c) = (i + c) % 3 / 2.0f;  // colours
    }
  }
  using rigconfig::PixelFormat;
  using rigconfig::Transfer;
  for (PixelFormat f : {PixelFormat::kRgb24, PixelFormat::kYuyv, PixelFormat::kGrey, PixelFormat::kY16}) {
    SCOPED_TRACE(rigconfig::ToString(f));
    const int ch = FormatChannels(f);
    core::Image in(8, 2, ch);
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 8; ++x)
        for (int c = 0; c < ch; ++c) in.at(x, y, c) = ch == 3 ? img.at(x, y, c) : img.at(x, y, 0);
    for (Transfer t : {Transfer::kSrgb, Transfer::kLinear}) {
      const auto bytes = EncodeFrame(in.view(), f, t);
      ASSERT_EQ(bytes.size(), 16u * rigconfig::BytesPerPixel(f));
      const auto back = DecodeFrame(bytes, 8, 2, f, t);
      // Greys survive every format (YUYV's shared chroma is neutral for them).
      for (int x = 0; x < 8; ++x) {
        for (int c = 0; c < ch; ++c) {
          const double tol = f == PixelFormat::kY16 ? 1e-4 : (t == Transfer::kLinear ? 0.003 : 0.012);
          EXPECT_NEAR(back[std::size_t(x) * ch + c] / 65535.0, in.at(x, 0, c), tol) << x << " " << c;
        }
      }
      if (f == PixelFormat::kRgb24 && t == Transfer::kLinear) {
        for (int x = 0; x < 8; ++x)
          for (int c = 0; c < 3; ++c) EXPECT_NEAR(back[(8 + x) * 3 + c] / 65535.0, in.at(x, 1, c), 0.003);
      }
    }
  }
}

TEST(SimMaterial, PresetsAndFileErrors) {
  for (const auto& name : MaterialPresetNames()) {
    std::string why;
    EXPECT_TRUE(LoadMaterialSpec(name).IsValid(&why)) << name << ": " << why;
  }
  testing::TempDir dir;
  testing::WriteText(dir / "ok.json", R"({"name": "mine", "ks": [0.1, 0.2, 0.3], "exponent": 20})");
  const MaterialSpec ok = LoadMaterialSpec((dir / "ok.json").string());
  EXPECT_EQ(ok.name, "mine");
  EXPECT_DOUBLE_EQ(ok.ks[2], 0.3);
  EXPECT_DOUBLE_EQ(ok.exponent, 20);
  auto expect_error = [&](const std::string& text, const std::string& says) {
    testing::WriteText(dir / "bad.json", text);
    try {
      LoadMaterialSpec((dir / "bad.json").string());
      ADD_FAILURE() << "no error for " << text;
    } catch (const core::InputError& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
      EXPECT_EQ(e.location().file, (dir / "bad.json").string());
    }
  };
  expect_error(R"({"exponnent": 3})", "exponnent");
  expect_error(R"({"exponent": 0.5})", "exponent must be in [1, 10000]");
  expect_error(R"({"ks": [1, 2]})", "ks");
  expect_error(R"({"ks": )", "");
  EXPECT_THROW(LoadMaterialSpec("no-such-material"), core::InputError);
}

TEST(SimSimulate, RigWithoutTargetsAndMonoY16) {
  const rigconfig::Rig rig = rigconfig::ParseRig(
      "camera: {width: 48, height: 32, pixel_format: Y16, intrinsics_guess: {fx: 60, fy: 60, cx: 23.5, cy: 15.5},"
      " mount: {position_mm: [0, 0, 100]}}\n"
      "leds: [{id: 3, line: 1, position_mm: [0, 50, 80]}]\n"
      "sample: {size_mm: [200, 200]}\n",
      "bare.yaml");
  testing::TempDir out;
  const SimulateSummary s = Simulate(rig, Options(9), out.path());
  EXPECT_EQ(s.states, 3);
  const core::ImageInfo info = core::ReadImageInfo(out.path() / "capture/frames/led03.png");
  EXPECT_EQ(info.channels, 1);
  const nlohmann::json truth = nlohmann::json::parse(core::ReadFile(out.path() / "truth/truth.json"));
  EXPECT_TRUE(truth["board"]["tags"].empty());
  EXPECT_EQ(truth["sample_pixels"].get<int>(), 48 * 32);  // the sample fills the view
  EXPECT_EQ(fs::file_size(out.path() / "recording/frames/000000.raw"), 48u * 32u * 2u);
}

TEST(SimSimulate, RejectsBadOptions) {
  const rigconfig::Rig rig = rigconfig::ParseRig(TinyRig("GREY"), "tiny.yaml");
  testing::TempDir out;
  SimulateOptions o = Options(1);
  o.sensor.full_well_e = 0;
  EXPECT_THROW(Simulate(rig, o, out.path()), core::InputError);
  o = Options(1);
  o.scene.supersampling = 0;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("supersampling"), std::string::npos);
}

}  // namespace
}  // namespace photorig::sim
