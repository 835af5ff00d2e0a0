#pragma once
// A recorded device sequence (format "photorig.recording/1", written by the simulator and
// documented in docs/simulator.md, "OUT/recording/"): the raw frames a camera delivered —
// bytes in the camera's pixel format, with timestamps and sequence numbers — for each lighting
// state, and the GPIO line events. The replay backend serves it back through the fake V4L2
// device and the fake LEDs. What this reader uses of recording.json:
//
//   camera       width, height, pixel_format (YUYV, GREY, Y16, RGB24), bytes_per_line, fps
//   states[]     name, kind, leds (ids lit), frames (the sequence numbers recorded in it)
//   frames[]     sequence, timestamp_ns, file, state, settled, exposure_us
//   gpio_events[] timestamp_ns, chip, line, value, led, on
//   frames/NNNNNN.raw  bytes_per_line × height bytes, as V4L2 delivers them
//
// A state's frames are grouped by exposure; the replay serves the settled ones (light on
// for the whole exposure) in turn, or all of them when none is settled.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "capture/frame.h"
#include "capture/leds.h"
#include "rig-config/rig.h"

namespace photorig::capture {

inline constexpr const char* kRecordingFormat = "photorig.recording/1";

struct RecordedFrame {
  std::string file;          // relative to the recording folder
  int64_t timestamp_ns = 0;  // start of exposure
  int64_t sequence = 0;
  bool settled = true;         // the state's light was on for the whole exposure
  std::vector<uint8_t> bytes;  // loaded by ReadRecording
};

// One state at one exposure (a bracketed state gives one per bracket, same name).
struct RecordedState {
  std::string name;
  std::string kind = "light";  // "dark", "light", "board", ...
  std::vector<int> leds;       // ids lit, ascending; empty = dark
  double exposure_us = 0;
  std::vector<RecordedFrame> frames;  // the frames served: settled ones (all when none is)
};

struct Recording {
  FrameFormat format;
  double fps = 30;
  std::vector<RecordedState> states;
  std::vector<LedEvent> gpio_events;

  // The state recorded with exactly these LEDs lit (any order) and the exposure closest to
  // exposure_us; nullptr when no state has these LEDs.
  const RecordedState* Find(const std::vector<int>& leds, double exposure_us) const;
};

// Reads DIR/recording.json (DIR may also be the simulator's OUT folder holding
// recording/) and every frame. InputError naming file and key on anything malformed, a
// frame file that is missing or whose size does not match the format.
Recording ReadRecording(const std::filesystem::path& dir);

// Writes a recording in the same format (frames first, recording.json last, atomically).
void WriteRecording(const std::filesystem::path& dir, const Recording& recording);

struct SynthRecordingOptions {
  int width = 64;  // pixels, even for YUYV
  int height = 48;
  uint32_t fourcc = kFourccYuyv;
  double fps = 30;
  int frames_per_state = 1;  // distinct recorded frames per state (noise differs)
  bool include_dark = true;  // a recorded all-off state
  uint32_t seed = 1;
};

// A recording for `rig` whose every state (each LED alone at each exposure, and dark) has
// content no other state has: a per-state base level and pattern, so tests can tell which
// state a captured frame came from. Used by tests, benchmarks and `photorigd --backend
// replay` when no recording is given.
Recording SynthesizeRecording(const rigconfig::Rig& rig, const SynthRecordingOptions& options);

}  // namespace photorig::capture
