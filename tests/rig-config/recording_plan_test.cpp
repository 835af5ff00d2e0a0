// The shared contracts of rig-config/: the lighting plan (plan.h) and the recording format
// (recording.h) — a round trip, and every error path naming the file and the key.

#include <gtest/gtest.h>

#include <functional>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "rig-config/plan.h"
#include "rig-config/recording.h"
#include "rig-config/rig.h"
#include "tests/testing/testing.h"

namespace photorig::rigconfig {
namespace {

Rig TwoLedRig(int dark_frames, bool board) {
  std::string yaml =
      "camera: {width: 64, height: 48, exposure_us: 4000}\n"
      "leds:\n"
      "  - {id: 3, line: 4, position_mm: [100, 0, 50]}\n"
      "  - {id: 1, line: 5, position_mm: [-100, 0, 50]}\n"
      "sequence: {order: [1, 3], frames_per_state: 3, dark_frames: " +
      std::to_string(dark_frames) + ", exposure_brackets_us: [1000, 4000]}\n";
  if (board) yaml += "targets: {apriltag_board: {tag_size_mm: 10, rows: 2, cols: 2}}\n";
  return ParseRig(yaml, "two.yaml");
}

TEST(Plan, DarkAtBothEndsOnlyWithDarkFramesAndTheBoardOnlyWithABoard) {
  const auto states = PlanStates(TwoLedRig(2, true));
  ASSERT_EQ(states.size(), 5u);
  EXPECT_EQ(states[0].name, "dark-start");
  EXPECT_EQ(states[0].kind, core::StateKind::kDark);
  EXPECT_TRUE(states[0].leds.empty());
  EXPECT_EQ(states[1].name, "led01");  // sequence.order
  EXPECT_EQ(states[2].name, "led03");
  EXPECT_EQ(states[2].exposures_us, (std::vector<double>{1000, 4000}));
  EXPECT_EQ(states[3].kind, core::StateKind::kBoard);
  EXPECT_EQ(states[3].leds, (std::vector<int>{3, 1}));
  ASSERT_EQ(states[3].exposures_us.size(), 1u);
  EXPECT_EQ(states[3].exposures_us[0], TwoLedRig(2, true).BoardExposureUs());
  EXPECT_EQ(states[4].name, "dark-end");

  const auto bare = PlanStates(TwoLedRig(0, false));
  ASSERT_EQ(bare.size(), 2u);
  EXPECT_EQ(bare[0].name, "led01");
  EXPECT_EQ(bare[1].name, "led03");
}

TEST(Plan, KeptFramesUseDarkFramesForDarkStatesOnly) {
  EXPECT_EQ(KeptFrames(3, 2, core::StateKind::kDark), 2);
  EXPECT_EQ(KeptFrames(3, 0, core::StateKind::kDark), 3);
  EXPECT_EQ(KeptFrames(3, 2, core::StateKind::kLight), 3);
  EXPECT_EQ(KeptFrames(3, 2, core::StateKind::kBoard), 3);
}

RecordingIndex SmallIndex() {
  RecordingIndex index;
  index.created = "1970-01-01T00:00:01Z";
  index.rig = {{"name", "two"}};
  index.camera.width = 4;
  index.camera.height = 2;
  index.camera.pixel_format = PixelFormat::kY16;
  index.camera.transfer = Transfer::kLinear;
  index.camera.fps = 25;
  index.timing = RecordingTiming{};
  index.leds = {{3, "gpiochip0", 4, true}, {1, "gpiochip1", 5, false}};
  index.states = {{"dark-start", core::StateKind::kDark, {}, {0}}, {"led03", core::StateKind::kLight, {3}, {1, 2}}};
  for (int64_t q = 0; q < 3; ++q) {
    RecordingFrame f;
    f.sequence = q;
    f.timestamp_ns = 1000000000 + q * 40000000;
    f.file = RecordingFrameFile(q);
    f.state = q == 0 ? "dark-start" : "led03";
    f.settled = q != 1;
    if (q == 1) f.blend = {{"led03", 0.25}, {"dark-start", 0.75}};
    f.exposure_us = 4000;
    f.bytes = 16;
    index.frames.push_back(f);
  }
  index.gpio_events = {{1000300000, "gpiochip0", 4, 1, 3, true}};
  return index;
}

void WriteSmall(const std::filesystem::path& dir, const RecordingIndex& index) {
  for (const auto& f : index.frames) WriteRecordingFrame(dir, f, std::string(16, char(f.sequence)));
  WriteRecordingIndex(dir, index);
}

TEST(Recording, RoundTripsEveryField) {
  testing::TempDir tmp;
  const RecordingIndex in = SmallIndex();
  WriteSmall(tmp.path(), in);
  EXPECT_EQ(RecordingFrameFile(42), "frames/000042.raw");
  const RecordingIndex out = ReadRecordingIndex(tmp.path());
  EXPECT_EQ(out.created, in.created);
  EXPECT_EQ(out.rig, in.rig);
  EXPECT_EQ(out.camera.width, 4);
  EXPECT_EQ(out.camera.pixel_format, PixelFormat::kY16);
  EXPECT_EQ(out.camera.BytesPerLine(), 8);
  EXPECT_EQ(out.camera.transfer, Transfer::kLinear);
  EXPECT_EQ(out.camera.fps, 25);
  ASSERT_TRUE(out.timing.has_value());
  EXPECT_EQ(out.timing->led_latency_us, in.timing->led_latency_us);
  ASSERT_EQ(out.leds.size(), 2u);
  EXPECT_FALSE(out.leds[1].active_high);
  ASSERT_EQ(out.states.size(), 2u);
  EXPECT_EQ(out.states[1].frames, (std::vector<int64_t>{1, 2}));
  ASSERT_EQ(out.frames.size(), 3u);
  EXPECT_FALSE(out.frames[1].settled);
  ASSERT_EQ(out.frames[1].blend.size(), 2u);
  EXPECT_EQ(out.frames[1].blend[1].state, "dark-start");
  EXPECT_EQ(out.frames[1].blend[1].weight, 0.75);
  EXPECT_EQ(out.frames[2].timestamp_ns, in.frames[2].timestamp_ns);
  ASSERT_EQ(out.gpio_events.size(), 1u);
  EXPECT_EQ(out.gpio_events[0].timestamp_ns, 1000300000);
  EXPECT_TRUE(out.gpio_events[0].on);
  EXPECT_EQ(ReadRecordingFrame(tmp.path(), out.camera, out.frames[2]), std::vector<uint8_t>(16, 2));
  // The simulator's OUT folder is accepted for its recording/.
  testing::TempDir outer;
  WriteSmall(outer.path() / "recording", in);
  EXPECT_EQ(ReadRecordingIndex(outer.path()).frames.size(), 3u);
}

TEST(Recording, OptionalPartsAreLeftOutAndDefaulted) {
  testing::TempDir tmp;
  RecordingIndex in = SmallIndex();
  in.created.clear();
  in.rig = nullptr;
  in.timing.reset();
  in.leds.clear();
  in.camera.transfer.reset();
  WriteSmall(tmp.path(), in);
  const nlohmann::json j = nlohmann::json::parse(core::ReadFile(tmp.path() / "recording.json"));
  for (const char* key : {"created", "rig", "timing", "leds"}) EXPECT_FALSE(j.contains(key)) << key;
  EXPECT_FALSE(j["camera"].contains("transfer"));
  EXPECT_FALSE(j["frames"][0].contains("blend"));
  const RecordingIndex out = ReadRecordingIndex(tmp.path());
  EXPECT_FALSE(out.timing.has_value());
  EXPECT_FALSE(out.camera.transfer.has_value());
}

// Edits the written recording.json, then expects ReadRecordingIndex to fail naming `key`.
void ExpectError(const std::function<void(nlohmann::json*)>& edit, const std::string& key, const std::string& says) {
  testing::TempDir tmp;
  WriteSmall(tmp.path(), SmallIndex());
  nlohmann::json j = nlohmann::json::parse(core::ReadFile(tmp.path() / "recording.json"));
  edit(&j);
  core::WriteFileAtomic(tmp.path() / "recording.json", j.dump());
  try {
    ReadRecordingIndex(tmp.path());
    ADD_FAILURE() << "no error; expected one at " << key;
  } catch (const core::InputError& e) {
    EXPECT_EQ(e.location().file, (tmp.path() / "recording.json").string());
    EXPECT_EQ(e.location().key, key) << e.what();
    EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
  }
}

TEST(Recording, ErrorsNameTheFileAndTheKey) {
  ExpectError([](nlohmann::json* j) { (*j)["format"] = "photorig.recording/9"; }, "/format", "photorig.recording/1");
  ExpectError([](nlohmann::json* j) { (*j)["camera"]["pixel_format"] = "MJPG"; }, "/camera/pixel_format",
              "YUYV, GREY, Y16 or RGB24");
  ExpectError([](nlohmann::json* j) { (*j)["camera"]["bytes_per_line"] = 4; }, "/camera/bytes_per_line", "[8,");
  ExpectError([](nlohmann::json* j) { (*j)["camera"]["fps"] = 0; }, "/camera/fps", "(0, 10000]");
  ExpectError([](nlohmann::json* j) { (*j)["frames"][1]["file"] = "../x.raw"; }, "/frames/1/file", "inside");
  ExpectError([](nlohmann::json* j) { (*j)["frames"][2]["sequence"] = 0; }, "/frames/2/sequence", "not used");
  ExpectError([](nlohmann::json* j) { (*j)["frames"][0].erase("exposure_us"); }, "/frames/0/exposure_us", "missing");
  ExpectError([](nlohmann::json* j) { (*j)["states"][1]["frames"].push_back(9); }, "/states/1/frames/2",
              "listed in frames[]");
  ExpectError([](nlohmann::json* j) { (*j)["states"] = nlohmann::json::array(); }, "/states", "non-empty");
  ExpectError([](nlohmann::json* j) { (*j)["states"][0]["kind"] = "flash"; }, "/states/0/kind",
              "light, dark, board, board_view, sphere, white or ambient");
}

TEST(Recording, AFrameOfTheWrongSizeIsAnError) {
  testing::TempDir tmp;
  const RecordingIndex in = SmallIndex();
  WriteSmall(tmp.path(), in);
  core::WriteFileAtomic(tmp.path() / in.frames[1].file, std::string(15, 'x'));
  EXPECT_THROW(ReadRecordingFrame(tmp.path(), in.camera, in.frames[1]), core::InputError);
}

}  // namespace
}  // namespace photorig::rigconfig
