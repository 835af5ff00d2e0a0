#pragma once
// The capture-set writer: frames through OpenImageIO (16-bit PNG or TIFF, float EXR for
// HDR states or on request), each written atomically, then capture.json replaced
// atomically (temp, fsync, rename) after every frame — so a crash at any moment loses at
// most the frame in flight. Writing runs on its own thread behind a small queue, so disk
// time overlaps the next state's exposure.

#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>

#include "capture/sequencer.h"
#include "core/capture_set.h"

namespace photorig::capture {

struct CaptureWriterOptions {
  std::string image_format = "png";  // "png" | "tiff" | "exr"; HDR states are always "exr"
  // zlib level of PNG frames, [0, 9]. 0 (stored): noisy 16-bit frames compress by ~15 % only,
  // and a 1280×960 RGB frame costs ~120 ms at level 0, ~390 ms at 1, ~500 ms at 6 here.
  int png_compression = 0;
  // Results waiting for the disk before Push() blocks the sequencer, [1, 64]. Deep enough that a
  // short sequence never waits for the disk: 16 × a 1280×960 RGB float image ≈ 240 MB at most.
  int queue_depth = 16;
  // Fault injection (tests, `photorigd --inject-disk-full-after`): frame writes from the
  // Nth (0-based) on fail with ENOSPC, as on a full disk. -1: off.
  int fail_after_frames = -1;

  bool IsValid(std::string* why) const;
};

class CaptureWriter {
 public:
  // Creates DIR/frames and writes capture.json for `set` at once (so a resume finds the plan).
  CaptureWriter(std::filesystem::path dir, core::CaptureSet set, CaptureWriterOptions options = {});
  ~CaptureWriter();  // drains the queue
  CaptureWriter(const CaptureWriter&) = delete;
  CaptureWriter& operator=(const CaptureWriter&) = delete;

  // Queues one state's result. Throws the writer's first error (e.g. SystemError ENOSPC).
  void Push(StateResult&& result);
  // Drains, records `status` ("complete", "aborted", "failed" + error) in capture.json
  // (extra.photorig_capture) and sets complete when every state has a frame. Rethrows the
  // writer's first error after recording it.
  void Finish(const std::string& status, const std::string& error, const nlohmann::json& stats);
  core::CaptureSet set() const;
  int frames_written() const;

 private:
  void Loop();
  void WriteOne(StateResult& result);
  void WriteJson(const std::string& status, const std::string& error, const nlohmann::json& stats);

  std::filesystem::path dir_;
  CaptureWriterOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  core::CaptureSet set_;
  std::deque<StateResult> queue_;
  bool busy_ = false;
  bool stop_ = false;
  std::exception_ptr error_;
  int written_ = 0;
  std::thread thread_;
};

}  // namespace photorig::capture
