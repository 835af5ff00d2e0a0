// The simulator's stages on their own: the sensor's noise model and determinism, and the
// daemon timeline's switches and blends (docs/simulator.md, "Sensor", "The sequence and its
// timing").

#include <gtest/gtest.h>

#include <cmath>

#include "rig-config/rig.h"
#include "sim/sensor.h"
#include "sim/timeline.h"

namespace photorig::sim {
namespace {

core::Image Flat(int w, int h, float v) { return core::Image(w, h, 3, v); }

TEST(SimSensor, NoiseHasTheShotAndReadVarianceAndDoesNotDependOnThreads) {
  SensorOptions o;
  o.black_level = 0;
  const Sensor sensor(o, 5);
  const core::Image lit = Flat(128, 64, 0.25f), dark = Flat(128, 64, 0.0f);
  const core::Image a = sensor.Expose(lit, 1.0f, dark, 1.0f, 3, 7, 1);
  const core::Image b = sensor.Expose(lit, 1.0f, dark, 1.0f, 3, 7, 4);
  ASSERT_EQ(a.size(), b.size());
  EXPECT_TRUE(std::equal(a.data(), a.data() + a.size(), b.data()));
  double mean = 0, var = 0;
  for (std::size_t i = 0; i < a.size(); ++i) mean += a.data()[i];
  mean /= a.size();
  for (std::size_t i = 0; i < a.size(); ++i) var += std::pow(a.data()[i] - mean, 2);
  var /= a.size() - 1;
  const double expected = (0.25 * o.full_well_e + o.read_noise_e * o.read_noise_e) / (o.full_well_e * o.full_well_e);
  EXPECT_NEAR(mean, 0.25, 1e-3);
  EXPECT_NEAR(var, expected, 0.05 * expected);
  // Another frame number, other noise; no noise, the blend exactly, clamped, as luminance.
  const core::Image c = sensor.Expose(lit, 1.0f, dark, 1.0f, 3, 8, 1);
  EXPECT_FALSE(std::equal(a.data(), a.data() + a.size(), c.data()));
  o.noise = false;
  o.black_level = 0.01;
  const core::Image d = Sensor(o, 5).Expose(lit, 0.5f, Flat(128, 64, 4.0f), 0.25f, 1, 7, 2);
  EXPECT_FLOAT_EQ(d.at(3, 3, 0), 1.0f);
  const core::Image e = Sensor(o, 5).Expose(lit, 0.5f, dark, 0.5f, 1, 7, 2);
  EXPECT_NEAR(e.at(3, 3, 0), 0.135f, 1e-6);
}

rigconfig::Rig TwoLeds() {
  return rigconfig::ParseRig(
      "camera: {width: 64, height: 48, fps: 50}\n"
      "leds:\n"
      "  - {id: 0, line: 4, position_mm: [100, 0, 50]}\n"
      "  - {id: 1, line: 5, active: low, position_mm: [-100, 0, 50]}\n",
      "two.yaml");
}

TEST(SimTimeline, TheFrameAcrossASwitchIsBlendedAndTheLinesChangeOnce) {
  const rigconfig::Rig rig = TwoLeds();
  TimingOptions o;
  o.frame_jitter_us = 0;
  Timeline t(rig, o, 1);
  // The first switch writes every line; no frame sees it happen.
  const auto first = t.Switch({0});
  ASSERT_EQ(first.size(), 2u);
  EXPECT_TRUE(first[0].on);
  EXPECT_EQ(first[0].value, 1);
  EXPECT_FALSE(first[1].on);
  EXPECT_EQ(first[1].value, 1);  // active low: off is high
  EXPECT_EQ(first[1].timestamp_ns, first[0].timestamp_ns + 1000);
  const Timeline::Frame f0 = t.NextFrame(10000, true);
  EXPECT_EQ(f0.sequence, 0);
  EXPECT_EQ(f0.start_ns, o.start_time_ns);
  EXPECT_EQ(f0.weight, 1);
  // The next switch, after f0 arrived (one interval later): only the two lines that change;
  // the light changes led_latency_us after the last, inside frame 1's exposure.
  const auto second = t.Switch({1});
  ASSERT_EQ(second.size(), 2u);
  EXPECT_EQ(second[0].timestamp_ns, o.start_time_ns + 20000000 + 300000);
  const Timeline::Frame f1 = t.NextFrame(10000, true);
  EXPECT_EQ(f1.start_ns, o.start_time_ns + 20000000);
  const double change_ns = 300000 + 2000 + 800000;  // after f1's start: two lines, 1 µs apart
  EXPECT_NEAR(f1.weight, (10000000 - change_ns) / 10000000, 1e-12);
  EXPECT_EQ(t.NextFrame(10000, true).weight, 1);
  // All off at the end: the one lit line.
  const auto off = t.AllOff();
  ASSERT_EQ(off.size(), 1u);
  EXPECT_EQ(off[0].led, 1);
  EXPECT_FALSE(off[0].on);
  EXPECT_EQ(off[0].value, 1);
}

}  // namespace
}  // namespace photorig::sim
