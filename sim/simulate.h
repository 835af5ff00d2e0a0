#pragma once
// `photorig simulate`: renders what a rig's camera and GPIO lines would deliver for a known
// material, and writes (docs/simulator.md describes every file):
//
//   OUT/capture/    a capture set (core/capture_set.h) as photorig's capture writes it:
//                   capture.json, frames/<state>.png (16-bit linear), mask.png;
//   OUT/recording/  the recorded device sequence (rig-config/recording.h):
//                   recording.json + frames/<seq>.raw in the camera's pixel format, and the
//                   GPIO line events — what the replay devices of capture/ serve;
//   OUT/truth/      truth.json, calibration.json (the true geometry as calibration/ would
//                   write it), material.exr (image-space truth maps), flat_field.exr.
//
// The same rig, options and seed give byte-identical files (the simulated clock starts at
// start_time_ns; no wall-clock time is written).

#include <cstdint>
#include <filesystem>
#include <string>

#include "rig-config/rig.h"
#include "sim/scene.h"
#include "sim/sensor.h"
#include "sim/timeline.h"
#include "sim/truth.h"

namespace photorig::sim {

// The user's hand-held views of the printed board, for the intrinsics: capture-set states of
// kind "board_view" after the sequence, not in the recording (they are not lighting states the
// daemon sequences). Only when the rig has a board.
struct BoardViewOptions {
  int count = 10;            // [0, 100]; 0 = none
  double min_tilt_deg = 20;  // [0, 80]
  double max_tilt_deg = 45;  // [min, 80]
  double white = 0.6;        // sensor value of the print's white, (0, 1]

  bool IsValid(std::string* why) const;
};

// Each stage's options: the scene (geometry and radiometry truth, material, seed, threads),
// the sensor (noise), the daemon's timing, the board views; and what to write.
struct SimulateOptions {
  SceneOptions scene;
  SensorOptions sensor;
  TimingOptions timing;
  BoardViewOptions board_views;
  bool write_capture = true;
  bool write_recording = true;
  bool write_truth = true;

  bool IsValid(std::string* why) const;
};

struct SimulateSummary {
  bool ok = false;  // false = not run
  int leds = 0;
  int states = 0;           // lighting states of the sequence
  int recorded_frames = 0;  // frames in the recording
  int capture_frames = 0;   // frames in the capture set
  int board_views = 0;      // of which hand-held board views
  int width = 0, height = 0;
  double scene_seconds = 0;   // building the scene (G-buffer, material)
  double render_seconds = 0;  // rendering the state images
  double frame_seconds = 0;   // noise, encoding, decoding, averaging
  double write_seconds = 0;   // files
  double total_seconds = 0;
  std::filesystem::path out;

  std::string BriefReport() const;
};

// Simulates `rig` into out_dir (created; existing files of the same names are replaced).
// InputError for options that do not fit the rig; SystemError for file failures.
SimulateSummary Simulate(const rigconfig::Rig& rig, const SimulateOptions& options,
                         const std::filesystem::path& out_dir);

}  // namespace photorig::sim
