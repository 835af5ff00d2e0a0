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
#include "core/log.h"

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
      const auto t0 = std::chrono::steady_clock::now();
      cv_.wait(lock, [&] { return error_ || static_cast<int>(queue_.size()) < options_.queue_frames; });
      waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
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
      result.image = MergeHdr(brackets_, bracket_exposures_, reference, options_.hdr_saturation);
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

std::vector<core::CaptureState> PlanStates(const rigconfig::Rig& rig) {
  std::vector<core::CaptureState> states;
  const std::vector<double> exposures = rig.Exposures();
  if (rig.sequence.dark_frames > 0) states.push_back({"dark-start", "dark", {}, exposures});
  for (int index : rig.CaptureOrder())
    states.push_back({rigconfig::LedStateName(rig.leds[index].id), "light", {rig.leds[index].id}, exposures});
  if (rig.targets.board) {
    // Every LED at once: the board evenly lit for AprilTag detection.
    core::CaptureState board{"board", "board", {}, {rig.BoardExposureUs()}};
    for (const auto& led : rig.leds) board.leds.push_back(led.id);
    states.push_back(board);
  }
  if (rig.sequence.dark_frames > 0) states.push_back({"dark-end", "dark", {}, exposures});
  return states;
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

core::Image MergeHdr(const std::vector<core::Image>& brackets, const std::vector<double>& exposures_us, int reference,
                     double saturation) {
  PHOTORIG_CHECK(!brackets.empty());
  PHOTORIG_CHECK_EQ(brackets.size(), exposures_us.size());
  const std::size_t n = brackets[0].size();
  for (const auto& b : brackets) PHOTORIG_CHECK_EQ(b.size(), n);
  const int shortest =
      static_cast<int>(std::min_element(exposures_us.begin(), exposures_us.end()) - exposures_us.begin());
  const double ref = exposures_us[reference];
  core::Image out(brackets[0].width(), brackets[0].height(), brackets[0].channels());
  for (std::size_t i = 0; i < n; ++i) {
    double sum = 0, wsum = 0;
    for (std::size_t b = 0; b < brackets.size(); ++b) {
      const double v = brackets[b].data()[i];
      if (v >= saturation) continue;
      // Hat weight, small but non-zero at black so that a dark pixel still gets a value.
      const double w = std::max(1e-3, std::min(v, 1.0 - v));
      sum += w * v / exposures_us[b];
      wsum += w;
    }
    const double value = wsum > 0 ? sum / wsum * ref : brackets[shortest].data()[i] * ref / exposures_us[shortest];
    out.data()[i] = static_cast<float>(value);
  }
  return out;
}

SequenceSummary RunSequence(const std::vector<core::CaptureState>& states, const std::vector<int>& todo,
                            const SequencerOptions& options, LedDriver* leds, FrameSource* camera,
                            const std::function<void(StateResult&&)>& sink,
                            const std::function<void(const CaptureEvent&)>& progress, const std::atomic<bool>* abort) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  SequenceSummary summary;
  summary.states_total = static_cast<int>(todo.size());
  const auto t_begin = std::chrono::steady_clock::now();
  auto since_begin = [&] { return std::chrono::duration<double>(std::chrono::steady_clock::now() - t_begin).count(); };
  // Events come from the capture thread ("switch", "warning") and the conversion stage
  // ("state_done"): one at a time.
  std::mutex emit_mutex;
  std::atomic<int> states_done{0};
  auto emit = [&](const std::string& phase, int state, const std::string& message) {
    if (!progress) return;
    CaptureEvent e;
    e.phase = phase;
    e.state = state;
    e.state_name = state >= 0 ? states[state].name : "";
    e.total = summary.states_total;
    e.message = message;
    std::lock_guard lock(emit_mutex);
    e.done = states_done.load();
    progress(e);
  };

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
      shot.frames = (st.kind == "dark" && options.dark_frames > 0) ? options.dark_frames : options.frames_per_state;
      shots.push_back(shot);
    }
  }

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
    ++states_done;
    emit("state_done", state, "");
  });
  auto fail = [&](const std::exception_ptr& e) {
    try {
      std::rethrow_exception(e);
    } catch (const Aborted&) {
      summary.aborted = true;
    } catch (const core::SystemError& x) {
      summary.error = x.what();
      summary.error_code = x.code();
    } catch (const std::exception& x) {
      summary.error = x.what();
      summary.error_code = EIO;
    } catch (...) {
      summary.error = "unknown error";
      summary.error_code = EIO;
    }
  };
  try {
    const double period_ms = 1000.0 / std::max(1e-3, camera->fps());
    const int64_t period_ns = std::max<int64_t>(1, static_cast<int64_t>(period_ms * 1e6));
    RawFrame frame;
    int64_t last_seq = -1;
    int64_t t_switch = 0;
    auto switch_to = [&](const Shot& shot) {
      if (std::abs(camera->exposure_us() - shot.exposure_us) > 0.5) camera->SetExposure(shot.exposure_us);
      leds->Set(shot.leds);
      t_switch = MonotonicNs();
      emit("switch", shot.state, "");
    };
    camera->Start();
    switch_to(shots[0]);

    core::CaptureFrame meta;
    for (std::size_t si = 0; si < shots.size(); ++si) {
      const Shot& shot = shots[si];
      const auto timeout = options.frame_timeout.count() > 0
                               ? options.frame_timeout
                               : std::chrono::milliseconds(static_cast<int64_t>(
                                     std::max(1000.0, 5 * period_ms + 2 * shot.exposure_us / 1000.0)));
      if (shot.bracket == 0) {
        meta = core::CaptureFrame();
        meta.state = shot.state;
      }
      const bool last_bracket = si + 1 == shots.size() || shots[si + 1].state != shot.state;
      int kept = 0, timeouts = 0, restarts = 0, corrupt = 0;
      constexpr int64_t kUnset = std::numeric_limits<int64_t>::min();
      int64_t base_seq = kUnset;
      const std::size_t seq_mark = meta.sequence.size();
      while (kept < shot.frames) {
        if (abort != nullptr && abort->load()) throw Aborted{};
        stage.RethrowIfFailed();
        if (!camera->Next(timeout, &frame)) {
          ++summary.timeouts;
          emit("warning", shot.state, "no frame within " + std::to_string(timeout.count()) + " ms");
          if (++timeouts <= options.max_timeouts) continue;
          if (++restarts > options.max_restarts) {
            core::ThrowErrno("camera: no frame after " + std::to_string(timeouts) + " timeouts of " +
                                 std::to_string(timeout.count()) + " ms and " + std::to_string(restarts - 1) +
                                 " stream restart(s)",
                             ETIMEDOUT);
          }
          ++summary.restarts;
          camera->Stop();
          camera->Start();
          last_seq = -1;
          timeouts = 0;
          base_seq = kUnset;
          if (kept > 0) {
            StageItem reset;
            reset.shot = static_cast<int>(si);
            reset.reset = true;
            stage.Push(std::move(reset));
          }
          kept = 0;
          meta.sequence.resize(seq_mark);
          switch_to(shot);
          continue;
        }
        summary.max_dequeue_lag_ms =
            std::max(summary.max_dequeue_lag_ms, (MonotonicNs() - frame.start_ns - period_ns) / 1e6);
        if (frame.sequence <= last_seq) {  // queued before the switch
          ++summary.frames_discarded;
          continue;
        }
        if (last_seq >= 0 && frame.sequence > last_seq + 1) summary.frames_dropped += frame.sequence - last_seq - 1;
        last_seq = frame.sequence;
        // Exposed entirely before the switch (a backlog of a slow consumer): not counted.
        if (frame.start_ns + period_ns <= t_switch) {
          ++summary.frames_discarded;
          continue;
        }
        // Position after the switch, counted by sequence number from the first frame seen:
        // the frame exposing during the switch is #1. Dropped frames still count — the
        // camera's latency is in frames of time, not in frames delivered.
        if (base_seq == kUnset) {
          const int64_t pos = frame.start_ns < t_switch ? 1 : 2 + (frame.start_ns - t_switch) / period_ns;
          base_seq = frame.sequence - pos;
        }
        if (frame.sequence - base_seq <= options.settle_frames || frame.start_ns < t_switch ||
            frame.start_ns < t_switch + static_cast<int64_t>(options.settle_ms * 1e6)) {
          ++summary.frames_discarded;
          continue;
        }
        if (frame.error) {
          ++summary.corrupt;
          if (++corrupt > options.max_corrupt) core::ThrowErrno("camera: too many corrupt buffers", EIO);
          continue;
        }
        ++kept;
        if (kept == 1 && shot.bracket == 0) meta.timestamp_ns = frame.timestamp_ns;
        meta.sequence.push_back(frame.sequence);
        ++summary.frames_kept;
        StageItem item;
        item.shot = static_cast<int>(si);
        item.last_of_shot = kept == shot.frames;
        // Switch to the next shot at once, so that the next exposure starts lit; the
        // conversion happens on the stage, while the next frames expose.
        if (item.last_of_shot) {
          if (si + 1 < shots.size()) {
            switch_to(shots[si + 1]);
          } else {
            leds->AllOff();
            summary.capture_seconds = since_begin();
          }
          if (last_bracket) item.meta = meta;
        }
        item.frame = std::move(frame);
        frame = stage.TakeBuffer();
        summary.queue_wait_seconds += stage.Push(std::move(item));
      }
    }
  } catch (...) {
    fail(std::current_exception());
  }
  try {
    leds->AllOff();
  } catch (const std::exception& e) {
    if (summary.error.empty()) summary.error = std::string("LEDs: ") + e.what();
  }
  if (summary.capture_seconds == 0) summary.capture_seconds = since_begin();
  try {
    camera->Stop();
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kWarning) << e.what();
  }
  // What was captured is converted and handed over, whatever ended the run.
  stage.Finish();
  if (const std::exception_ptr e = stage.error(); e && summary.error.empty()) fail(e);
  summary.states_done = states_done.load();
  summary.seconds = since_begin();
  return summary;
}

}  // namespace photorig::capture
