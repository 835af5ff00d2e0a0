#pragma once
// The recorded device sequence, format "photorig.recording/1" (docs/formats.md and
// docs/simulator.md, "OUT/recording/"): the raw frames a camera delivered — bytes in the
// camera's pixel format, with timestamps and sequence numbers — for each lighting state, and
// the GPIO line events. The one definition of the file: the simulator writes it, capture/'s
// replay devices read it (capture/replay/recording.h groups it for serving), and both go
// through these types, this reader and this writer.
//
//   DIR/recording.json      the index below (RecordingIndex);
//   DIR/frames/NNNNNN.raw   bytes_per_line × height bytes per frame, as V4L2 delivers them.
//
// Optional parts (created, rig, transfer, timing, leds, blend) are written only when set, so
// a recording made without a rig (capture's synthetic one) stays small; readers ignore them.

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/capture_set.h"
#include "rig-config/rig.h"

namespace photorig::rigconfig {

inline constexpr const char* kRecordingFormat = "photorig.recording/1";

struct RecordingCamera {
  int width = 0;   // pixels, [1, 16384]
  int height = 0;  // pixels, [1, 16384]
  PixelFormat pixel_format = PixelFormat::kYuyv;
  int bytes_per_line = 0;                       // >= width × BytesPerPixel; 0 on writing = exactly that
  std::optional<Transfer> transfer;             // how the codes relate to linear light, when known
  double fps = 30;                              // (0, 10000]; the file also states frame_interval_ns = 1e9 / fps
  std::string timestamp = "start of exposure";  // what frames[].timestamp_ns means

  int BytesPerLine() const { return bytes_per_line > 0 ? bytes_per_line : width * BytesPerPixel(pixel_format); }
  std::size_t FrameBytes() const { return std::size_t(BytesPerLine()) * height; }
};

// The simulated daemon's timing (docs/simulator.md, "The sequence and its timing").
struct RecordingTiming {
  double delivery_delay_frames = 1.0;
  double switch_delay_us = 300;
  double led_latency_us = 800;
  double frame_jitter_us = 50;
};

struct RecordingLed {
  int id = 0;
  std::string chip;
  int line = 0;
  bool active_high = true;  // "active": "high" | "low"
};

// What one exposure actually saw: `weight` of it lit as `state`.
struct RecordingBlend {
  std::string state;
  double weight = 1;
};

struct RecordingFrame {
  int64_t sequence = 0;               // unique
  int64_t timestamp_ns = 0;           // camera.timestamp says what it is (default 0 when absent)
  std::string file;                   // relative to the recording folder, no ".."
  std::string state;                  // the state commanded
  bool settled = true;                // its light was on for the whole exposure (default true)
  std::vector<RecordingBlend> blend;  // empty = not recorded
  double exposure_us = 0;
  std::size_t bytes = 0;  // size of the file
};

// A lighting state; `frames` are the sequence numbers recorded in it (in frames[]).
struct RecordingState {
  std::string name;
  core::StateKind kind = core::StateKind::kLight;  // default "light" when absent
  std::vector<int> leds;                           // ids lit; empty = all off
  std::vector<int64_t> frames;
};

struct RecordingGpioEvent {
  int64_t timestamp_ns = 0;
  std::string chip;
  int line = 0;
  int value = 0;  // line level after the change (0/1, active-low applied)
  int led = 0;    // LED id
  bool on = false;
};

// recording.json without the frame bytes.
struct RecordingIndex {
  std::string created;  // "" = not written
  nlohmann::json rig;   // the rig snapshot (rigconfig::ToJson); null = not written
  RecordingCamera camera;
  std::optional<RecordingTiming> timing;
  std::vector<RecordingLed> leds;  // empty = not written
  std::vector<RecordingState> states;
  std::vector<RecordingFrame> frames;
  std::vector<RecordingGpioEvent> gpio_events;
};

// DIR/recording.json, or DIR/recording/recording.json when DIR is the simulator's OUT folder.
std::filesystem::path RecordingJsonPath(const std::filesystem::path& dir);

// Reads and checks recording.json (RecordingJsonPath(dir)): InputError naming the file and
// the key ("frames[3].file") on a missing key, a wrong type, a value out of range, a frame
// file outside the folder, a duplicated sequence number, or a state naming a sequence number
// that frames[] does not have. Frame files are not opened (ReadRecordingFrame).
RecordingIndex ReadRecordingIndex(const std::filesystem::path& dir);

// The bytes of one frame of a recording in `dir` (the folder holding recording.json);
// InputError when the file is missing or not camera.FrameBytes() long.
std::vector<uint8_t> ReadRecordingFrame(const std::filesystem::path& dir, const RecordingCamera& camera,
                                        const RecordingFrame& frame);

// Writes one frame file atomically (DIR/frame.file, folders created). Frames first, the index
// last (WriteRecordingIndex), so a recording.json never names a frame not on disk.
void WriteRecordingFrame(const std::filesystem::path& dir, const RecordingFrame& frame, std::string_view bytes);

// Writes DIR/recording.json atomically.
void WriteRecordingIndex(const std::filesystem::path& dir, const RecordingIndex& index);

// "frames/000042.raw": the frame file name of a sequence number.
std::string RecordingFrameFile(int64_t sequence);

}  // namespace photorig::rigconfig
