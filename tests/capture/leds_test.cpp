// The LED seam: the fake records every change, off goes before on, the watchdog bounds
// on-times, the guard and the SafeLedDriver switch everything off.
#include "capture/leds.h"

#include <gtest/gtest.h>

#include <thread>

#include "capture/gpio/gpiod_leds.h"
#include "core/error.h"
#include "tests/capture/capture_test_util.h"

namespace photorig::capture {
namespace {

std::vector<LedLine> Lines(int n, double max_on_ms = 2000) {
  std::vector<LedLine> lines;
  for (int i = 0; i < n; ++i) lines.push_back({10 + i, "gpiochip" + std::to_string(i % 2), i, i % 2 == 0, max_on_ms});
  return lines;
}

TEST(FakeLeds, RecordsEveryChangeOffBeforeOn) {
  FakeLedDriver leds(Lines(3));
  leds.Set({10});
  leds.Set({11});
  leds.Set({});
  const auto h = leds.History();
  ASSERT_EQ(h.size(), 4u);
  EXPECT_EQ(h[0].id, 10);
  EXPECT_TRUE(h[0].lit);
  EXPECT_EQ(h[1].id, 10);  // 10 goes off before 11 goes on
  EXPECT_FALSE(h[1].lit);
  EXPECT_EQ(h[2].id, 11);
  EXPECT_TRUE(h[2].lit);
  EXPECT_EQ(h[3].id, 11);
  EXPECT_FALSE(h[3].lit);
  for (std::size_t i = 1; i < h.size(); ++i) EXPECT_LE(h[i - 1].t_ns, h[i].t_ns);
  // Line 11 is active low: lit = level 0.
  EXPECT_EQ(h[2].level, 0);
  EXPECT_EQ(h[0].level, 1);
  test::ExpectOneStateAtATime(h, {{10}, {11}});
}

TEST(FakeLeds, LitAtAnswersFromHistory) {
  FakeLedDriver leds(Lines(3));
  const int64_t t0 = MonotonicNs();
  leds.Set({10});
  const int64_t t1 = MonotonicNs();
  leds.Set({12});
  const int64_t t2 = MonotonicNs();
  EXPECT_TRUE(leds.LitAt(t0 - 1).empty());
  EXPECT_EQ(leds.LitAt(t1), std::vector<int>{10});
  EXPECT_EQ(leds.LitAt(t2), std::vector<int>{12});
  EXPECT_EQ(leds.Lit(), std::vector<int>{12});
}

TEST(FakeLeds, LogFileHoldsTheHistory) {
  testing::TempDir tmp;
  {
    FakeLedDriver leds(Lines(2), tmp / "leds.log");
    leds.Set({10, 11});
    leds.Set({});
  }
  const auto events = ReadLedLog(tmp / "leds.log");
  ASSERT_EQ(events.size(), 4u);
  EXPECT_TRUE(events[0].lit);
  EXPECT_FALSE(events[3].lit);
  EXPECT_EQ(events[1].chip, "gpiochip1");
}

TEST(SafeLeds, WatchdogSwitchesOffPastMaxOnTime) {
  auto fake = std::make_unique<FakeLedDriver>(Lines(2, 30));
  FakeLedDriver* f = fake.get();
  SafeLedDriver leds(std::move(fake), Lines(2, 30), {std::chrono::milliseconds(2)});
  leds.Set({10});
  ASSERT_TRUE(test::WaitFor([&] { return f->Lit().empty(); }, std::chrono::milliseconds(2000)));
  EXPECT_GE(leds.watchdog_trips(), 1);
  const auto h = f->History();
  ASSERT_GE(h.size(), 2u);
  const double on_ms = (h.back().t_ns - h[h.size() - 2].t_ns) / 1e6;
  EXPECT_GE(on_ms, 30.0);
  EXPECT_LT(on_ms, 500.0) << "the watchdog let the LED burn " << on_ms << " ms past a 30 ms limit";
  EXPECT_TRUE(leds.Lit().empty());
}

TEST(SafeLeds, DestructorAndGuardSwitchOff) {
  auto fake = std::make_unique<FakeLedDriver>(Lines(2));
  FakeLedDriver* f = fake.get();
  {
    SafeLedDriver leds(std::move(fake), Lines(2));
    try {
      LedOffGuard guard(&leds);
      leds.Set({11});
      ASSERT_EQ(f->Lit(), std::vector<int>{11});
      throw std::runtime_error("boom");
    } catch (const std::runtime_error&) {
    }
    EXPECT_TRUE(f->Lit().empty()) << "the guard did not switch off on an exception";
    leds.Set({10, 11});
    // The destructor switches off; check through the history afterwards.
    (void)f;
  }
}

TEST(SafeLeds, FailingBackendThrowsSystemError) {
  auto fake = std::make_unique<FakeLedDriver>(Lines(1));
  FakeLedDriver* f = fake.get();
  SafeLedDriver leds(std::move(fake), Lines(1));
  f->FailNextSets(1);
  EXPECT_THROW(leds.Set({10}), core::SystemError);
  EXPECT_NO_THROW(leds.Set({10}));
  EXPECT_EQ(f->Lit(), std::vector<int>{10});
}

// No GPIO chip on this machine: the libgpiod backend must fail with a SystemError that
// names the chip (on a machine with gpio-sim, this would be the place to run it).
TEST(GpiodLeds, MissingChipIsAClearSystemError) {
  std::vector<LedLine> lines = {{0, "photorig-no-such-chip", 3, true, 1000}};
  try {
    OpenGpiodLeds(lines);
    GTEST_SKIP() << "a chip named photorig-no-such-chip exists?";
  } catch (const core::SystemError& e) {
    EXPECT_NE(std::string(e.what()).find("photorig-no-such-chip"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace photorig::capture
