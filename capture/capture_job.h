#pragma once
// One capture from start to finish: plan (or resume), sequence, write. The daemon runs one
// of these at a time; tests and benchmarks call it directly.

#include <atomic>
#include <filesystem>
#include <functional>
#include <string>

#include "capture/capture_writer.h"
#include "capture/frame.h"
#include "capture/leds.h"
#include "capture/sequencer.h"
#include "rig-config/rig.h"

namespace photorig::capture {

struct CaptureJobOptions {
  std::filesystem::path dir;  // the capture set folder: ROOT/NAME
  // Everything the job writes resolves under `root` (the daemon's data root): ROOT is opened
  // once, NAME, NAME/frames and each file beneath them without following any symbolic link
  // (capture/dir_fd.h); a link there is an InputError. Empty: dir's parent.
  std::filesystem::path root;
  // false: DIR must not exist (or be empty); the full plan is captured.
  // true: DIR/capture.json is read; frames whose file is missing or unreadable are dropped
  //       from it; only the states without a frame are captured (an absent capture.json
  //       starts afresh).
  bool resume = false;
  SequencerOptions sequencer;
  CaptureWriterOptions writer;

  bool IsValid(std::string* why) const;
};

struct CaptureJobSummary {
  std::string result = "not run";  // "complete", "incomplete" (aborted), "failed"
  std::string error;
  int error_code = 0;
  int states_total = 0;     // states of the plan
  int states_before = 0;    // frames already on disk when the run began
  int frames_on_disk = 0;   // frames listed in capture.json at the end
  int frames_repaired = 0;  // unreadable frames dropped by a resume
  SequenceSummary sequence;

  std::string BriefReport() const;
};

// Runs the job; never throws for device, disk or abort outcomes (they are in the summary),
// throws core::InputError for a bad DIR (exists on a fresh start, not a capture set, not
// directly under root, a symbolic link, or capture.json / frames a symbolic link).
// On resume a listed frame that is not a regular file frames/<plain name> (a link, say) is
// dropped and captured again.
CaptureJobSummary RunCaptureJob(const rigconfig::Rig& rig, LedDriver* leds, FrameSource* camera,
                                const CaptureJobOptions& options,
                                const std::function<void(const CaptureEvent&)>& progress,
                                const std::atomic<bool>* abort);

}  // namespace photorig::capture
