#pragma once
// The simulated daemon's clock (docs/simulator.md, "The sequence and its timing"): frame
// timestamps at the rig's fps with jitter, the GPIO line events of each switch, and what
// each exposure saw of the switch. The simulated CLOCK_MONOTONIC starts at start_time_ns.

#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "rig-config/recording.h"
#include "rig-config/rig.h"

namespace photorig::sim {

struct TimingOptions {
  int64_t start_time_ns = 1000000000;  // the first frame's exposure start (before jitter)
  double frame_jitter_us = 50;         // timestamp jitter, 1σ, µs
  double delivery_delay_frames = 1.0;  // a frame reaches the daemon this many intervals after
                                       // its exposure starts (readout + driver queue), >= 0
  double switch_delay_us = 300;        // daemon: frame received → GPIO lines written, µs
  double led_latency_us = 800;         // GPIO written → LED light changes, µs

  bool IsValid(std::string* why) const;
  rigconfig::RecordingTiming ForRecording() const;
};

class Timeline {
 public:
  Timeline(const rigconfig::Rig& rig, const TimingOptions& options, uint64_t seed);

  // The daemon lights exactly `led_indices` (into rig.leds) after the last frame arrived:
  // the line events, 1 µs apart, in rig order (every line at the first switch, then the lines
  // that change); the light follows led_latency_us after the last line.
  std::vector<rigconfig::RecordingGpioEvent> Switch(const std::vector<int>& led_indices);

  struct Frame {
    int64_t sequence = 0;
    int64_t start_ns = 0;  // start of exposure
    double weight = 1;     // fraction of the exposure after the light changed to the new state
  };
  // The next frame at this exposure (µs; at most one frame interval is exposed). `in_recording`:
  // the recording (and so its last switch-off) ends with the frames marked so.
  Frame NextFrame(double exposure_us, bool in_recording);

  // Every lit LED off, after the last recorded frame arrived.
  std::vector<rigconfig::RecordingGpioEvent> AllOff();

  double frame_interval_ns() const { return frame_interval_ns_; }

 private:
  rigconfig::RecordingGpioEvent Event(int index, bool on, int64_t t_ns) const;

  const rigconfig::Rig& rig_;
  TimingOptions options_;
  double frame_interval_ns_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> jitter_{0.0, 1.0};
  std::vector<bool> lit_;
  bool first_switch_ = true;
  int64_t light_change_ns_ = std::numeric_limits<int64_t>::min();
  int64_t last_arrival_ns_;
  int64_t last_recorded_arrival_ns_;
  int64_t sequence_ = 0;
};

}  // namespace photorig::sim
