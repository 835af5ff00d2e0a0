#pragma once
// The simulated sensor: one exposure of the light that reached it — a blend of the states lit
// before and after a switch, reduced to the format's channels, with shot and read noise, a
// black level, and clamping at saturation (docs/simulator.md, "Sensor"). Deterministic: the
// noise of frame `sequence` depends on the seed and that number only, whatever the threads.

#include <cstdint>
#include <string>
#include <vector>

#include "core/image.h"

namespace photorig::sim {

struct SensorOptions {
  bool noise = true;           // false: no shot or read noise (black level and clamping stay)
  double full_well_e = 4000;   // electrons at saturation (shot noise), > 0
  double read_noise_e = 3.0;   // read noise, electrons rms, >= 0
  double black_level = 0.004;  // offset added to every value, sensor units, [0, 0.5)

  bool IsValid(std::string* why) const;
};

// SplitMix64: the simulator's seed mixer.
uint64_t SplitMix(uint64_t x);

class Sensor {
 public:
  Sensor(const SensorOptions& options, uint64_t seed);

  // The frame of sequence number `sequence`: gain_current · current + gain_previous ·
  // previous (linear RGB images of the same size, sensor units per unit gain), as `channels`
  // channels (3: RGB; 1: luminance 0.2126 R + 0.7152 G + 0.0722 B), with noise, + black
  // level, clamped to [0, 1]. `threads` as core/parallel.h.
  core::Image Expose(const core::Image& current, float gain_current, const core::Image& previous, float gain_previous,
                     int channels, int64_t sequence, int threads) const;

 private:
  // Inverse normal CDF on a 65536-interval table (Acklam's rational approximation), so that
  // one 64-bit draw of std::mt19937_64 gives two standard normal samples cheaply and
  // identically on every platform. Tails are cut at the table's ends (|z| < 4.6).
  class NormalTable {
   public:
    NormalTable();
    float operator()(uint32_t u) const {  // u: 32 random bits
      const uint32_t i = u >> 16;
      const float t = (u & 0xffff) * (1.0f / 65536.0f);
      return table_[i] + (table_[i + 1] - table_[i]) * t;
    }

   private:
    std::vector<float> table_;
  };

  SensorOptions options_;
  uint64_t seed_;
  NormalTable normal_;
};

}  // namespace photorig::sim
