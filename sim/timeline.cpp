#include "sim/timeline.h"

#include <algorithm>

#include "sim/sensor.h"

namespace photorig::sim {

bool TimingOptions::IsValid(std::string* why) const {
  if (!(frame_jitter_us >= 0) || !(delivery_delay_frames >= 0) || !(switch_delay_us >= 0) || !(led_latency_us >= 0)) {
    if (why) *why = "timing options must be >= 0";
    return false;
  }
  return true;
}

rigconfig::RecordingTiming TimingOptions::ForRecording() const {
  return {delivery_delay_frames, switch_delay_us, led_latency_us, frame_jitter_us};
}

Timeline::Timeline(const rigconfig::Rig& rig, const TimingOptions& options, uint64_t seed)
    : rig_(rig),
      options_(options),
      frame_interval_ns_(1e9 / rig.camera.fps),
      rng_(SplitMix(seed ^ 0x74696d65ULL)),
      lit_(rig.leds.size(), false),
      last_arrival_ns_(options.start_time_ns - static_cast<int64_t>(frame_interval_ns_)),
      last_recorded_arrival_ns_(last_arrival_ns_) {}

rigconfig::RecordingGpioEvent Timeline::Event(int index, bool on, int64_t t_ns) const {
  const rigconfig::Led& led = rig_.leds[index];
  return {t_ns, led.chip, led.line, on == led.active_high ? 1 : 0, led.id, on};
}

std::vector<rigconfig::RecordingGpioEvent> Timeline::Switch(const std::vector<int>& led_indices) {
  std::vector<bool> want(rig_.leds.size(), false);
  for (int i : led_indices) want[i] = true;
  std::vector<rigconfig::RecordingGpioEvent> events;
  int64_t t_event = last_arrival_ns_ + static_cast<int64_t>(options_.switch_delay_us * 1000);
  for (std::size_t i = 0; i < rig_.leds.size(); ++i) {
    if (want[i] == lit_[i] && !first_switch_) continue;
    events.push_back(Event(static_cast<int>(i), want[i], t_event));
    t_event += 1000;  // lines are written one after another, 1 µs apart
    lit_[i] = want[i];
  }
  // The first state is lit before the first frame: no frame sees a change.
  if (!first_switch_) light_change_ns_ = t_event + static_cast<int64_t>(options_.led_latency_us * 1000);
  first_switch_ = false;
  return events;
}

Timeline::Frame Timeline::NextFrame(double exposure_us, bool in_recording) {
  Frame f;
  f.sequence = sequence_++;
  f.start_ns = options_.start_time_ns + static_cast<int64_t>(f.sequence * frame_interval_ns_) +
               static_cast<int64_t>(options_.frame_jitter_us * 1000 * jitter_(rng_));
  const double exposure_ns = std::min(exposure_us * 1000, frame_interval_ns_);
  if (light_change_ns_ > f.start_ns)
    f.weight = std::clamp((f.start_ns + exposure_ns - light_change_ns_) / exposure_ns, 0.0, 1.0);
  last_arrival_ns_ = f.start_ns + static_cast<int64_t>(options_.delivery_delay_frames * frame_interval_ns_);
  if (in_recording) last_recorded_arrival_ns_ = last_arrival_ns_;
  return f;
}

std::vector<rigconfig::RecordingGpioEvent> Timeline::AllOff() {
  std::vector<rigconfig::RecordingGpioEvent> events;
  int64_t t_event = last_recorded_arrival_ns_ + static_cast<int64_t>(options_.switch_delay_us * 1000);
  for (std::size_t i = 0; i < rig_.leds.size(); ++i) {
    if (!lit_[i]) continue;
    events.push_back(Event(static_cast<int>(i), false, t_event));
    t_event += 1000;
    lit_[i] = false;
  }
  return events;
}

}  // namespace photorig::sim
