#pragma once
// A recorded device sequence as the replay devices serve it. The file format and its one
// reader and writer are rig-config/recording.h ("photorig.recording/1", written by the
// simulator, docs/simulator.md "OUT/recording/"); this is the view the fake V4L2 device and
// the fake LEDs need: a state's frames grouped by exposure, with their bytes loaded. The
// replay serves the settled ones (light on for the whole exposure) in turn, or all of them
// when none is settled.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "capture/frame.h"
#include "capture/leds.h"
#include "core/capture_set.h"
#include "rig-config/rig.h"

namespace photorig::capture {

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
  core::StateKind kind = core::StateKind::kLight;
  std::vector<int> leds;  // ids lit, ascending; empty = dark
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
// recording/) through rigconfig::ReadRecordingIndex, and every frame served. InputError naming
// file and key on anything malformed, a frame file that is missing or whose size does not
// match the format.
Recording ReadRecording(const std::filesystem::path& dir);

// Writes it back through rigconfig::WriteRecordingIndex (frames first, recording.json last,
// atomically). The frames written are the ones served (unsettled ones are not kept).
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
