#include "capture/sequencer.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <exception>
#include <limits>
#include <mutex>
#include <sstream>
#include <thread>

#include "capture/thread_priority.h"
#include "core/error.h"
#include "core/hdr.h"
#include "core/log.h"
#include "core/timer.h"
#include "rig-config/plan.h"

namespace photorig::capture {
namespace {

// One (state, bracket) pair: what one switch leads to.
struct Shot {
  int state = 0;
  int bracket = 0;
  std::vector<int> leds;
  double exposure_us = 0;
  int frames = 1;
};

struct Aborted {};

// A kept raw frame (or a reset) on its way from the capture thread to the conversion stage.
struct StageItem {
  int shot = 0;
  bool reset = false;  // the stream restarted: drop what was accumulated for `shot`
  bool last_of_shot = false;
  RawFrame frame;
  core::CaptureFrame meta;  // with the last frame of a state's last bracket
};

// The conversion stage: one thread that converts and averages the kept frames, merges the
// brackets of a state and hands each finished state to the sink, so that the capture
// thread only dequeues, sorts frames and switches LEDs — it is never late for a frame
// because a conversion, an HDR merge or a full writer queue held it up. The queue is
// bounded (Push blocks), so memory is too; raw frame buffers are recycled.
class ConvertStage {
 public:
  ConvertStage(const std::vector<Shot>& shots, const SequencerOptions& options,
               std::function<void(StateResult&&)> deliver)
      : shots_(shots), options_(options), deliver_(std::move(deliver)), thread_([this] { Loop(); }) {}
  ~ConvertStage() { Finish(); }
  ConvertStage(const ConvertStage&) = delete;
  ConvertStage& operator=(const ConvertStage&) = delete;

  // Queues an item; blocks while `queue_frames` wait. Rethrows the stage's first error.
  // Returns the seconds it waited.
  double Push(StageItem&& item) {
    std::unique_lock lock(mutex_);
    double waited = 0;
    if (!error_ && static_cast<int>(queue_.size()) >= options_.queue_frames) {
      const auto t0 = core::SteadyClock::now();
      cv_.wait(lock, [&] { return error_ || static_cast<int>(queue_.size()) < options_.queue_frames; });
      waited = core::Since(t0);
    }
    if (error_) std::rethrow_exception(error_);
    queue_.push_back(std::move(item));
    cv_.notify_all();
    return waited;
  }
  // A frame whose bytes keep the capacity of an earlier one (no page faults per frame).
  RawFrame TakeBuffer() {
    std::lock_guard lock(mutex_);
    if (pool_.empty()) return RawFrame();
    RawFrame f = std::move(pool_.back());
    pool_.pop_back();
    return f;
  }
  void RethrowIfFailed() {
    std::lock_guard lock(mutex_);
    if (error_) std::rethrow_exception(error_);
  }
  // Converts what is queued (the states captured in full reach the sink), then stops.
  void Finish() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    cv_.notify_all();
    if (thread_.joinable()) thread_.join();
  }
  std::exception_ptr error() const {
    std::lock_guard lock(mutex_);
    return error_;
  }

 private:
  void Loop() {
    LowerThisThreadPriority(options_.conversion_nice);
    std::unique_lock lock(mutex_);
    for (;;) {
      cv_.wait(lock, [&] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopped and drained
      StageItem item = std::move(queue_.front());
      queue_.pop_front();
      cv_.notify_all();
      const bool failed = error_ != nullptr;
      lock.unlock();
      std::exception_ptr err;
      if (!failed) {
        try {
          Process(&item);
        } catch (...) {
          err = std::current_exception();
        }
      }
      lock.lock();
      if (err && !error_) error_ = err;
      if (item.frame.bytes.capacity() > 0 && pool_.size() < 8) pool_.push_back(std::move(item.frame));
      cv_.notify_all();
    }
  }

  void Process(StageItem* item) {
    const Shot& shot = shots_[item->shot];
    if (item->reset) {
      sum_ = core::Image();
      return;
    }
    AccumulateLinear(item->frame, options_.convert, &sum_, &scratch_);
    if (!item->last_of_shot) return;
    const float inv = 1.0f / static_cast<float>(shot.frames);
    for (std::size_t i = 0; i < sum_.size(); ++i) sum_.data()[i] *= inv;
    brackets_.push_back(std::move(sum_));
    sum_ = core::Image();
    bracket_exposures_.push_back(shot.exposure_us);
    const bool last_bracket =
        item->shot + 1 == static_cast<int>(shots_.size()) || shots_[item->shot + 1].state != shot.state;
    if (!last_bracket) return;
    StateResult result;
    result.state = shot.state;
    core::CaptureFrame meta = std::move(item->meta);
    meta.frames_averaged = shot.frames;
    if (brackets_.size() == 1) {
      result.image = std::move(brackets_[0]);
      meta.exposure_us = bracket_exposures_[0];
      meta.hdr = false;
    } else {
      const int reference = static_cast<int>(std::min_element(bracket_exposures_.begin(), bracket_exposures_.end()) -
                                             bracket_exposures_.begin());
      result.image = core::MergeHdr(brackets_, bracket_exposures_, reference, options_.hdr_saturation);
      meta.exposure_us = bracket_exposures_[reference];
      meta.hdr = true;
    }
    brackets_.clear();
    bracket_exposures_.clear();
    result.frame = std::move(meta);
    deliver_(std::move(result));
  }

  const std::vector<Shot>& shots_;
  const SequencerOptions& options_;
  std::function<void(StateResult&&)> deliver_;
  // Stage thread only.
  core::Image sum_, scratch_;
  std::vector<core::Image> brackets_;
  std::vector<double> bracket_exposures_;
  // Shared, under mutex_.
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<StageItem> queue_;
  std::vector<RawFrame> pool_;
  bool stop_ = false;
  std::exception_ptr error_;
  std::thread thread_;  // last: started once everything above is constructed
};

}  // namespace

bool SequencerOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (settle_frames < 0 || settle_frames > 100)
    return fail("settle_frames: " + std::to_string(settle_frames) + " not in [0, 100]");
  if (!(settle_ms >= 0 && settle_ms <= 10000)) return fail("settle_ms: not in [0, 10000]");
  if (frames_per_state < 1 || frames_per_state > 256)
    return fail("frames_per_state: " + std::to_string(frames_per_state) + " not in [1, 256]");
  if (dark_frames < 0 || dark_frames > 256) return fail("dark_frames: not in [0, 256]");
  if (frame_timeout.count() < 0) return fail("frame_timeout: negative");
  if (max_timeouts < 0 || max_timeouts > 100) return fail("max_timeouts: not in [0, 100]");
  if (max_restarts < 0 || max_restarts > 10) return fail("max_restarts: not in [0, 10]");
  if (max_corrupt < 0) return fail("max_corrupt: negative");
  if (!(hdr_saturation > 0 && hdr_saturation <= 1)) return fail("hdr_saturation: not in (0, 1]");
  return true;
}

SequencerOptions SequencerOptionsFromRig(const rigconfig::Rig& rig) {
  SequencerOptions o;
  o.settle_frames = rig.sequence.settle_frames;
  o.settle_ms = rig.sequence.settle_ms;
  o.frames_per_state = rig.sequence.frames_per_state;
  o.dark_frames = rig.sequence.dark_frames;
  o.convert.srgb_8bit = rig.camera.transfer == rigconfig::Transfer::kSrgb;
  return o;
}

std::string SequenceSummary::BriefReport() const {
  std::ostringstream s;
  s << "capture: " << states_done << "/" << states_total << " states, " << frames_kept << " frames kept, "
    << frames_discarded << " discarded, " << frames_dropped << " dropped by the driver, " << corrupt << " corrupt, "
    << timeouts << " timeouts, " << restarts << " restarts, " << seconds << " s";
  if (aborted) s << "; aborted";
  if (!error.empty()) s << "; FAILED: " << error;
  return s.str();
}

namespace {

// The (state, bracket) shots of `todo`, in order, each with the frames it keeps.
std::vector<Shot> PlanShots(const std::vector<core::CaptureState>& states, const std::vector<int>& todo,
                            const SequencerOptions& options) {
  std::vector<Shot> shots;
  for (int s : todo) {
    PHOTORIG_CHECK(s >= 0 && s < static_cast<int>(states.size()));
    const auto& st = states[s];
    PHOTORIG_CHECK(!st.exposures_us.empty());
    for (std::size_t b = 0; b < st.exposures_us.size(); ++b) {
      Shot shot;
      shot.state = s;
      shot.bracket = static_cast<int>(b);
      shot.leds = st.leds;
      shot.exposure_us = st.exposures_us[b];
      shot.frames = rigconfig::KeptFrames(options.frames_per_state, options.dark_frames, st.kind);
      shots.push_back(shot);
    }
  }
  return shots;
}

// What ended a run, into the summary.
void RecordFailure(const std::exception_ptr& e, SequenceSummary* summary) {
  try {
    std::rethrow_exception(e);
  } catch (const Aborted&) {
    summary->aborted = true;
  } catch (const core::SystemError& x) {
    summary->error = x.what();
    summary->error_code = x.code();
  } catch (const std::exception& x) {
    summary->error = x.what();
    summary->error_code = EIO;
  } catch (...) {
    summary->error = "unknown error";
    summary->error_code = EIO;
  }
}

// Progress events come from the capture thread ("switch", "warning") and the conversion
// stage ("state_done"): one at a time.
class EventSink {
 public:
  EventSink(const std::vector<core::CaptureState>& states, int total,
            const std::function<void(const CaptureEvent&)>& progress)
      : states_(states), total_(total), progress_(progress) {}
  void Emit(const std::string& phase, int state, const std::string& message) {
    if (!progress_) return;
    CaptureEvent e;
    e.phase = phase;
    e.state = state;
    e.state_name = state >= 0 ? states_[state].name : "";
    e.total = total_;
    e.message = message;
    std::lock_guard lock(mutex_);
    e.done = done_.load();
    progress_(e);
  }
  void StateDone(int state) {
    ++done_;
    Emit("state_done", state, "");
  }
  int done() const { return done_.load(); }

 private:
  const std::vector<core::CaptureState>& states_;
  const int total_;
  const std::function<void(const CaptureEvent&)>& progress_;
  std::mutex mutex_;
  std::atomic<int> done_{0};
};

// The capture thread's loop: for each shot, switch, then sort the frames that arrive by the
// rules in sequencer.h until the shot has its kept frames, and queue them on the stage.
class CaptureLoop {
 public:
  CaptureLoop(const std::vector<Shot>& shots, const SequencerOptions& options, LedDriver* leds, FrameSource* camera,
              ConvertStage* stage, EventSink* events, SequenceSummary* summary,
              std::chrono::steady_clock::time_point t_begin)
      : shots_(shots),
        options_(options),
        leds_(leds),
        camera_(camera),
        stage_(stage),
        events_(events),
        summary_(summary),
        t_begin_(t_begin),
        period_ms_(1000.0 / std::max(1e-3, camera->fps())),
        period_ns_(std::max<int64_t>(1, static_cast<int64_t>(period_ms_ * 1e6))) {}

  void Run(const std::atomic<bool>* abort) {
    camera_->Start();
    SwitchTo(shots_[0]);
    for (std::size_t si = 0; si < shots_.size(); ++si) CaptureShot(si, abort);
  }

 private:
  void SwitchTo(const Shot& shot) {
    if (std::abs(camera_->exposure_us() - shot.exposure_us) > 0.5) camera_->SetExposure(shot.exposure_us);
    leds_->Set(shot.leds);
    t_switch_ = MonotonicNs();
    events_->Emit("switch", shot.state, "");
  }

  std::chrono::milliseconds Timeout(const Shot& shot) const {
    if (options_.frame_timeout.count() > 0) return options_.frame_timeout;
    return std::chrono::milliseconds(
        static_cast<int64_t>(std::max(1000.0, 5 * period_ms_ + 2 * shot.exposure_us / 1000.0)));
  }

  // A timeout: retried, then the stream restarted, then the run fails (ETIMEDOUT).
  // Returns true when the stream was restarted (the shot starts over).
  bool OnTimeout(const Shot& shot, std::chrono::milliseconds timeout, int* timeouts, int* restarts) {
    ++summary_->timeouts;
    events_->Emit("warning", shot.state, "no frame within " + std::to_string(timeout.count()) + " ms");
    if (++*timeouts <= options_.max_timeouts) return false;
    if (++*restarts > options_.max_restarts) {
      core::ThrowErrno("camera: no frame after " + std::to_string(*timeouts) + " timeouts of " +
                           std::to_string(timeout.count()) + " ms and " + std::to_string(*restarts - 1) +
                           " stream restart(s)",
                       ETIMEDOUT);
    }
    ++summary_->restarts;
    camera_->Stop();
    camera_->Start();
    last_seq_ = -1;
    *timeouts = 0;
    return true;
  }

  // Whether frame_ is kept after the switch to the current shot (sequencer.h's rules);
  // counts what it discards. *base_seq: sequence number of the frame before #1, once known.
  bool Keep(int64_t* base_seq) {
    summary_->max_dequeue_lag_ms =
        std::max(summary_->max_dequeue_lag_ms, (MonotonicNs() - frame_.start_ns - period_ns_) / 1e6);
    if (frame_.sequence <= last_seq_) {  // queued before the switch
      ++summary_->frames_discarded;
      return false;
    }
    if (last_seq_ >= 0 && frame_.sequence > last_seq_ + 1) summary_->frames_dropped += frame_.sequence - last_seq_ - 1;
    last_seq_ = frame_.sequence;
    // Exposed entirely before the switch (a backlog of a slow consumer): not counted.
    if (frame_.start_ns + period_ns_ <= t_switch_) {
      ++summary_->frames_discarded;
      return false;
    }
    // Position after the switch, counted by sequence number from the first frame seen:
    // the frame exposing during the switch is #1. Dropped frames still count — the
    // camera's latency is in frames of time, not in frames delivered.
    if (*base_seq == kUnset) {
      const int64_t pos = frame_.start_ns < t_switch_ ? 1 : 2 + (frame_.start_ns - t_switch_) / period_ns_;
      *base_seq = frame_.sequence - pos;
    }
    if (frame_.sequence - *base_seq <= options_.settle_frames || frame_.start_ns < t_switch_ ||
        frame_.start_ns < t_switch_ + static_cast<int64_t>(options_.settle_ms * 1e6)) {
      ++summary_->frames_discarded;
      return false;
    }
    return true;
  }

  void CaptureShot(std::size_t si, const std::atomic<bool>* abort) {
    const Shot& shot = shots_[si];
    const auto timeout = Timeout(shot);
    if (shot.bracket == 0) {
      meta_ = core::CaptureFrame();
      meta_.state = shot.state;
    }
    const bool last_bracket = si + 1 == shots_.size() || shots_[si + 1].state != shot.state;
    int kept = 0, timeouts = 0, restarts = 0, corrupt = 0;
    int64_t base_seq = kUnset;
    const std::size_t seq_mark = meta_.sequence.size();
    while (kept < shot.frames) {
      if (abort != nullptr && abort->load()) throw Aborted{};
      stage_->RethrowIfFailed();
      if (!camera_->Next(timeout, &frame_)) {
        if (!OnTimeout(shot, timeout, &timeouts, &restarts)) continue;
        base_seq = kUnset;
        if (kept > 0) {
          StageItem reset;
          reset.shot = static_cast<int>(si);
          reset.reset = true;
          stage_->Push(std::move(reset));
        }
        kept = 0;
        meta_.sequence.resize(seq_mark);
        SwitchTo(shot);
        continue;
      }
      if (!Keep(&base_seq)) continue;
      if (frame_.error) {
        ++summary_->corrupt;
        if (++corrupt > options_.max_corrupt) core::ThrowErrno("camera: too many corrupt buffers", EIO);
        continue;
      }
      ++kept;
      if (kept == 1 && shot.bracket == 0) meta_.timestamp_ns = frame_.timestamp_ns;
      meta_.sequence.push_back(frame_.sequence);
      ++summary_->frames_kept;
      StageItem item;
      item.shot = static_cast<int>(si);
      item.last_of_shot = kept == shot.frames;
      // Switch to the next shot at once, so that the next exposure starts lit; the
      // conversion happens on the stage, while the next frames expose.
      if (item.last_of_shot) {
        if (si + 1 < shots_.size()) {
          SwitchTo(shots_[si + 1]);
        } else {
          leds_->AllOff();
          summary_->capture_seconds = core::Since(t_begin_);
        }
        if (last_bracket) item.meta = meta_;
      }
      item.frame = std::move(frame_);
      frame_ = stage_->TakeBuffer();
      summary_->queue_wait_seconds += stage_->Push(std::move(item));
    }
  }

  static constexpr int64_t kUnset = std::numeric_limits<int64_t>::min();
  const std::vector<Shot>& shots_;
  const SequencerOptions& options_;
  LedDriver* leds_;
  FrameSource* camera_;
  ConvertStage* stage_;
  EventSink* events_;
  SequenceSummary* summary_;
  const std::chrono::steady_clock::time_point t_begin_;
  const double period_ms_;
  const int64_t period_ns_;
  RawFrame frame_;
  int64_t last_seq_ = -1;
  int64_t t_switch_ = 0;
  core::CaptureFrame meta_;  // of the state being captured
};

}  // namespace

SequenceSummary RunSequence(const std::vector<core::CaptureState>& states, const std::vector<int>& todo,
                            const SequencerOptions& options, LedDriver* leds, FrameSource* camera,
                            const std::function<void(StateResult&&)>& sink,
                            const std::function<void(const CaptureEvent&)>& progress, const std::atomic<bool>* abort) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  SequenceSummary summary;
  summary.states_total = static_cast<int>(todo.size());
  const auto t_begin = core::SteadyClock::now();
  EventSink events(states, summary.states_total, progress);
  const std::vector<Shot> shots = PlanShots(states, todo, options);

  LedOffGuard guard(leds);
  if (shots.empty()) return summary;
  // Threads started below (the conversion stage, the sink's) drop back to SCHED_OTHER.
  const RealtimeScope realtime(options.realtime_priority);
  summary.realtime = realtime.active();
  if (options.realtime_priority > 0 && !summary.realtime) {
    PHOTORIG_LOG(kInfo) << "capture thread at normal priority: SCHED_FIFO " << options.realtime_priority
                        << " not permitted (CAP_SYS_NICE or LimitRTPRIO); frames may be late when the CPU is busy";
  }
  ConvertStage stage(shots, options, [&](StateResult&& result) {
    const int state = result.state;
    sink(std::move(result));
    events.StateDone(state);
  });
  try {
    CaptureLoop(shots, options, leds, camera, &stage, &events, &summary, t_begin).Run(abort);
  } catch (...) {
    RecordFailure(std::current_exception(), &summary);
  }
  try {
    leds->AllOff();
  } catch (const std::exception& e) {
    if (summary.error.empty()) summary.error = std::string("LEDs: ") + e.what();
  }
  if (summary.capture_seconds == 0) summary.capture_seconds = core::Since(t_begin);
  try {
    camera->Stop();
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kWarning) << e.what();
  }
  // What was captured is converted and handed over, whatever ended the run.
  stage.Finish();
  if (const std::exception_ptr e = stage.error(); e && summary.error.empty()) RecordFailure(e, &summary);
  summary.states_done = events.done();
  summary.seconds = core::Since(t_begin);
  return summary;
}

}  // namespace photorig::capture
