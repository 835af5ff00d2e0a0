#include "sim/sensor.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.h"
#include "core/parallel.h"

namespace photorig::sim {
namespace {

constexpr int kNormalTableSize = 65536;

double InverseNormalCdf(double p) {
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,  -2.759285104469687e+02,
                             1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01, -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  const double lo = 0.02425, hi = 1 - lo;
  if (p < lo) {
    const double q = std::sqrt(-2 * std::log(p));
    return (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
           ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  if (p > hi) {
    const double q = std::sqrt(-2 * std::log(1 - p));
    return -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
           ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  const double q = p - 0.5, r = q * q;
  return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
         (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
}

}  // namespace

bool SensorOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(full_well_e > 0)) return fail("full_well_e must be > 0");
  if (!(read_noise_e >= 0)) return fail("read_noise_e must be >= 0");
  if (!(black_level >= 0 && black_level < 0.5)) return fail("black_level must be in [0, 0.5)");
  return true;
}

uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

Sensor::NormalTable::NormalTable() {
  table_.resize(kNormalTableSize + 1);
  for (int i = 0; i <= kNormalTableSize; ++i) {
    const double p = std::clamp((i + 0.0) / kNormalTableSize, 0.5 / kNormalTableSize, 1 - 0.5 / kNormalTableSize);
    table_[i] = static_cast<float>(InverseNormalCdf(p));
  }
}

Sensor::Sensor(const SensorOptions& options, uint64_t seed) : options_(options), seed_(seed) {
  std::string why;
  PHOTORIG_CHECK(options_.IsValid(&why));
}

core::Image Sensor::Expose(const core::Image& current, float gain_current, const core::Image& previous,
                           float gain_previous, int channels, int64_t sequence, int threads) const {
  PHOTORIG_CHECK(channels == 1 || channels == 3);
  PHOTORIG_CHECK(current.channels() == 3 && previous.channels() == 3);
  PHOTORIG_CHECK(current.width() == previous.width() && current.height() == previous.height());
  const int w = current.width(), h = current.height();
  core::Image frame(w, h, channels);
  const uint64_t frame_seed = SplitMix(seed_ * 0x100000001b3ULL + uint64_t(sequence));
  core::ParallelForRange(h, threads, [&](int j0, int j1) {
    for (int j = j0; j < j1; ++j) {
      // One generator per row: the same values whatever the thread count.
      std::mt19937_64 rng(SplitMix(frame_seed ^ (uint64_t(j) << 32)));
      uint64_t bits = 0;
      int have = 0;
      float* out = &frame.at(0, j, 0);
      const float* a = current.data() + std::size_t(j) * w * 3;
      const float* b = previous.data() + std::size_t(j) * w * 3;
      for (int i = 0; i < w; ++i) {
        float px[3];
        for (int c = 0; c < 3; ++c) px[c] = gain_current * a[3 * i + c] + gain_previous * b[3 * i + c];
        if (channels == 1) px[0] = 0.2126f * px[0] + 0.7152f * px[1] + 0.0722f * px[2];
        for (int c = 0; c < channels; ++c) {
          double v = std::max(0.0f, px[c]);
          if (options_.noise) {
            if (have == 0) {
              bits = rng();
              have = 2;
            }
            const float z = normal_(static_cast<uint32_t>(bits >> (32 * --have)));
            const double e = v * options_.full_well_e;
            v += z * std::sqrt(e + options_.read_noise_e * options_.read_noise_e) / options_.full_well_e;
          }
          out[channels * i + c] = static_cast<float>(std::clamp(v + options_.black_level, 0.0, 1.0));
        }
      }
    }
  });
  return frame;
}

}  // namespace photorig::sim
