#pragma once
// The capture-set writer: frames through OpenImageIO (16-bit PNG or TIFF, float EXR for
// HDR states or on request), each written atomically, then capture.json replaced
// atomically (temp, fsync, rename) after every frame. capture.json never lists a frame
// whose file is not complete, so a crash at any moment loses only the states not yet on
// disk (those encoding and those queued, at most encode_threads + queue_depth), and a
// resume captures exactly those. Encoding runs on its own threads behind a bounded queue,
// so disk time overlaps the next states' exposures.
//
// Speed (docs/benchmarks.md, "Capture"; 1280×960 RGB, CPU per frame on the dev box):
// PNG level 0 ≈ 100 ms (no filtering: it cannot help stored data), level 1 ≈ 270 ms, level 6
// ≈ 500 ms; TIFF without compression ≈ 70 ms; EXR (float, zip) ≈ 500 ms.

#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "capture/dir_fd.h"
#include "capture/sequencer.h"
#include "core/capture_set.h"

namespace photorig::capture {

struct CaptureWriterOptions {
  std::string image_format = "png";  // "png" | "tiff" | "exr"; HDR states are always "exr"
  // zlib level of PNG frames, [0, 9]. 0 (stored, no row filters): noisy 16-bit frames
  // compress by ~15 % only, and level 0 is 2.7× faster than level 1 (see above).
  int png_compression = 0;
  // TIFF compression: "none" (fastest: what to use when the disk is fast and the CPU is not),
  // "zip" or "lzw".
  std::string tiff_compression = "none";
  // Frames encoded at once, [1, 8]. Two use both cores of a small board while the capture
  // thread sleeps between frames.
  int encode_threads = 2;
  // Added to the encode threads' nice value, [0, 19]: the capture thread comes first.
  int encode_nice = 10;
  // Results waiting for the disk before Push() blocks the sequencer, [1, 64]. Deep enough that a
  // short sequence never waits for the disk: 16 × a 1280×960 RGB float image ≈ 240 MB at most.
  int queue_depth = 16;
  // Fault injection (tests, `photorigd --inject-disk-full-after`): frame writes from the
  // Nth (0-based) on fail with ENOSPC, as on a full disk. -1: off.
  int fail_after_frames = -1;
  // With fail_after_frames: capture.json replaces fail too from then on, as on a disk that is
  // really full (the end of the run cannot be recorded; `photorigd --inject-disk-full-json`).
  bool fail_json_too = false;

  bool IsValid(std::string* why) const;
};

class CaptureWriter {
 public:
  // Creates DIR/frames and writes capture.json for `set` at once (so a resume finds the plan).
  // Everything is written through `dir` and the frames folder opened beneath it (no link
  // followed: capture/dir_fd.h); frame files are frames/<state name>.<ext>, and a state name
  // that is not a plain file name (IsSafeFileName) is an InputError.
  CaptureWriter(DirFd dir, core::CaptureSet set, CaptureWriterOptions options = {});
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
  // Records status in set_ and replaces capture.json with the newest set_.
  void SaveJson(const std::string& status, const std::string& error, const nlohmann::json& stats);

  DirFd dir_;
  DirFd frames_;
  CaptureWriterOptions options_;
  mutable std::mutex mutex_;
  std::mutex json_mutex_;  // held over a capture.json replace: the last one written is the newest
  std::condition_variable cv_;
  core::CaptureSet set_;
  std::deque<StateResult> queue_;
  int busy_ = 0;  // threads encoding a frame
  bool stop_ = false;
  std::exception_ptr error_;
  int written_ = 0;
  int attempts_ = 0;        // frame writes begun (fault injection counts these)
  bool disk_full_ = false;  // fail_json_too and the injected fault has struck
  std::vector<std::thread> threads_;
};

}  // namespace photorig::capture
