#pragma once
// The sequencer: for each lighting state of a plan, switch the LEDs (and the exposure, per
// bracket), discard the frames exposed before the switch took effect — by timestamp and
// sequence number, never by a fixed sleep — drop the settle frames, average N frames, merge
// brackets to HDR, retry dropped or corrupt frames and timeouts, and report progress.
//
// Frame selection after a switch at time t (MonotonicNs() once the LEDs and exposure are
// set), with s = the last sequence number dequeued before it and P = the frame period:
//   - a frame with sequence ≤ s was queued before the switch: discarded;
//   - a frame whose exposure ended by t (start + P ≤ t: a backlog) is discarded, uncounted;
//   - the others are numbered by sequence number from the frame exposing during the switch
//     (#1; dropped frames keep their numbers); #1..settle_frames are discarded, and so is
//     any frame whose exposure started before t + settle_ms;
//   - the next frames_per_state frames are kept (a corrupt one is replaced).
// So settle_frames must cover the partial frame plus the camera's latency (in frames).
// The LEDs of the next state are switched as soon as the last kept frame is dequeued,
// and kept frames are converted on a second thread (behind a bounded queue), so a
// sequence takes states × (settle + kept) frame periods as long as conversion and the
// sink keep up on average.

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <vector>

#include "capture/convert.h"
#include "capture/frame.h"
#include "capture/leds.h"
#include "core/capture_set.h"
#include "core/hdr.h"
#include "core/image.h"
#include "rig-config/rig.h"

namespace photorig::capture {

struct SequencerOptions {
  int settle_frames = 2;     // frames dropped after each switch (the partial one included), [0, 100]
  double settle_ms = 0;      // frames exposed earlier than this after a switch are dropped too, [0, 10000]
  int frames_per_state = 1;  // frames averaged per state and bracket, [1, 256]
  int dark_frames = 1;       // frames averaged for a "dark" state (0 = frames_per_state), [0, 256]
  // Longest wait for one frame; 0 = max(1 s, 5 frame periods + 2 exposures).
  std::chrono::milliseconds frame_timeout{0};
  int max_timeouts = 3;  // per shot, before the stream is restarted, [0, 100]
  int max_restarts = 1;  // stream restarts per shot before the state fails, [0, 10]
  int max_corrupt = 10;  // corrupt buffers replaced per shot before the state fails
  // Samples at or above this are not used in an HDR merge (core/hdr.h), (0, 1].
  double hdr_saturation = core::kDefaultHdrSaturation;
  // Kept raw frames waiting for conversion before the capture thread blocks, [1, 1024]. The
  // capture thread only dequeues, sorts frames and switches LEDs; a second thread converts,
  // averages, merges and hands states to the sink. 32 × a 1280×960 YUYV frame ≈ 79 MB.
  int queue_frames = 32;
  // Added to the conversion thread's nice value, [0, 19], so that the capture thread wins
  // the CPU within the process whenever a frame is due (capture/thread_priority.h).
  int conversion_nice = 10;
  // SCHED_FIFO priority of the capture thread for the run, [0, 99]; 0 = leave it. Needs
  // CAP_SYS_NICE or RLIMIT_RTPRIO (without, the run goes on at normal priority). Only this
  // keeps frames on time when other processes load every core; the thread sleeps in poll()
  // between frames, so it never holds a core.
  int realtime_priority = 0;
  ConvertOptions convert;

  bool IsValid(std::string* why) const;
};
// The sequencer options of a rig description.
SequencerOptions SequencerOptionsFromRig(const rigconfig::Rig& rig);

// The states of a capture: rigconfig::PlanStates (rig-config/plan.h), shared with the simulator.

// What the sequencer hands over for one state.
struct StateResult {
  int state = 0;
  core::Image image;         // linear; HDR-merged values scaled to frame.exposure_us
  core::CaptureFrame frame;  // metadata (file left empty: the writer names it)
};

struct CaptureEvent {
  std::string phase;  // "switch", "state_done", "warning"
  int state = -1;
  std::string state_name;
  int done = 0;   // states finished in this run
  int total = 0;  // states to do in this run
  std::string message;
};

struct SequenceSummary {
  int states_total = 0;
  int states_done = 0;
  int64_t frames_kept = 0;
  int64_t frames_discarded = 0;  // pre-switch and settle frames
  int64_t frames_dropped = 0;    // sequence gaps seen (lost by the driver)
  int64_t corrupt = 0;
  int timeouts = 0;
  int restarts = 0;
  bool aborted = false;
  std::string error;   // empty on success
  int error_code = 0;  // errno of a device failure (ENODEV: unplugged)
  // Wall time from the start until the last frame was dequeued and the LEDs switched off:
  // what the camera bounds (states × (settle + kept frames) periods at best).
  double capture_seconds = 0;
  // Where a slow run lost its time: the longest a frame waited in the driver after its
  // exposure ended before the capture thread dequeued it (ms; > 4 buffers' worth of frame
  // periods means drops), and the time the capture thread waited on a full conversion queue.
  double max_dequeue_lag_ms = 0;
  double queue_wait_seconds = 0;
  bool realtime = false;  // the capture thread ran SCHED_FIFO (realtime_priority took effect)
  // Wall time until every finished state was handed to the sink (conversion drained).
  double seconds = 0;

  bool ok() const { return error.empty() && !aborted; }
  std::string BriefReport() const;
};

// Captures `todo` (indices into states), in that order. Every result goes to `sink` (which
// may throw to stop the run — the error lands in the summary). Device failures end the run
// with the summary's error set; the LEDs are switched off on every path; the states
// captured in full before the end are still converted and handed to the sink. `abort` is
// polled between frames. `sink` is called from the sequencer's conversion thread, and
// `progress` from it ("state_done") and from the caller's thread: never two at a time.
SequenceSummary RunSequence(const std::vector<core::CaptureState>& states, const std::vector<int>& todo,
                            const SequencerOptions& options, LedDriver* leds, FrameSource* camera,
                            const std::function<void(StateResult&&)>& sink,
                            const std::function<void(const CaptureEvent&)>& progress, const std::atomic<bool>* abort);

}  // namespace photorig::capture
