#pragma once
// The LED seam: a LedDriver lights a set of LEDs (by rig LED id) and switches every other
// one off. Backends: gpio/ (libgpiod, real lines) and FakeLedDriver (records every line
// change with a timestamp; the replay camera asks it what is lit). SafeLedDriver wraps any
// backend with the safety rules: one state at a time (off before on), a watchdog that
// switches off an LED lit past its maximum on-time, and all-off on destruction.
//
// Ownership: drivers are move-free, owned through unique_ptr; LedOffGuard borrows one.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "rig-config/rig.h"

namespace photorig::capture {

// CLOCK_MONOTONIC in ns: the clock of V4L2 buffer timestamps and of every LED event.
int64_t MonotonicNs();

// One GPIO line driving one LED.
struct LedLine {
  int id = 0;               // rig LED id
  std::string chip;         // chip name ("gpiochip0") or path ("/dev/gpiochip0")
  int line = 0;             // offset on the chip
  bool active_high = true;  // false: the LED lights when the line is driven low
  double max_on_ms = 2000;  // the watchdog switches the LED off after this long lit
};
std::vector<LedLine> LedLinesFromRig(const rigconfig::Rig& rig);
// Which of `lines` a Set(lit) lights: want[i] for lines[i]. Every id in `lit` must be one of
// the lines' (CHECK: the callers pass the rig's ids).
std::vector<bool> WantedLines(const std::vector<LedLine>& lines, const std::vector<int>& lit);

class LedDriver {
 public:
  virtual ~LedDriver() = default;
  // Lights exactly the LEDs whose ids are in `lit` and switches the others off: lines that
  // go off are changed before lines that go on, so two states never overlap. Unknown ids
  // are a bug (CHECK). OS failures throw core::SystemError.
  virtual void Set(const std::vector<int>& lit) = 0;
  // Ids lit now, ascending.
  virtual std::vector<int> Lit() const = 0;
  void AllOff() { Set({}); }
};

// Switches every LED off when it goes out of scope (normal return, exception, abort path).
class LedOffGuard {
 public:
  explicit LedOffGuard(LedDriver* driver) : driver_(driver) {}
  ~LedOffGuard();
  LedOffGuard(const LedOffGuard&) = delete;
  LedOffGuard& operator=(const LedOffGuard&) = delete;

 private:
  LedDriver* driver_;
};

// One line change, as the fake recorded it.
struct LedEvent {
  int64_t t_ns = 0;  // MonotonicNs() when the line changed
  int id = 0;        // LED id
  std::string chip;
  int line = 0;
  bool lit = false;  // LED state after the change
  int level = 0;     // physical line level after the change (0/1, active_low applied)
};

// A fake GPIO backend: keeps the line levels in memory, records every change with its
// timestamp, optionally appends each change as a JSON line to a log file (written with one
// write() per event, so a SIGKILLed process leaves a complete history up to that moment):
//   {"t_ns":123,"led":3,"chip":"gpiochip0","line":7,"lit":true,"level":1}
// Thread-safe. LitAt() answers "what was lit at time t" for the replay camera.
class FakeLedDriver : public LedDriver {
 public:
  explicit FakeLedDriver(std::vector<LedLine> lines, const std::filesystem::path& log_file = {});
  ~FakeLedDriver() override;

  void Set(const std::vector<int>& lit) override;
  std::vector<int> Lit() const override;
  // Ids lit at MonotonicNs() time t (the history keeps the last 100000 changes).
  std::vector<int> LitAt(int64_t t_ns) const;
  std::vector<LedEvent> History() const;

  // Makes the next `count` Set() calls fail with SystemError(EIO) (fault injection).
  void FailNextSets(int count) { fail_sets_ = count; }

 private:
  std::vector<LedLine> lines_;
  std::vector<bool> lit_;
  std::vector<LedEvent> history_;
  int log_fd_ = -1;
  std::atomic<int> fail_sets_{0};
  mutable std::mutex mutex_;
};

// Reads a FakeLedDriver log file (JSON lines); a truncated last line is ignored.
std::vector<LedEvent> ReadLedLog(const std::filesystem::path& log_file);

struct SafeLedOptions {
  // How often the watchdog looks at on-times.
  std::chrono::milliseconds watchdog_period{5};
};

// The safety wrapper every caller uses: forwards Set() to the backend, runs a watchdog
// thread that switches off any LED lit longer than its max_on_ms, and switches every LED
// off in its destructor.
class SafeLedDriver : public LedDriver {
 public:
  SafeLedDriver(std::unique_ptr<LedDriver> backend, std::vector<LedLine> lines, SafeLedOptions options = {});
  ~SafeLedDriver() override;

  void Set(const std::vector<int>& lit) override;
  std::vector<int> Lit() const override;
  // Times the watchdog had to switch an LED off.
  int watchdog_trips() const { return trips_.load(); }
  LedDriver* backend() { return backend_.get(); }

 private:
  void Watchdog();

  std::unique_ptr<LedDriver> backend_;
  std::vector<LedLine> lines_;
  SafeLedOptions options_;
  mutable std::mutex mutex_;
  std::vector<int> lit_;
  std::vector<std::chrono::steady_clock::time_point> on_since_;  // per line
  std::condition_variable cv_;
  bool stop_ = false;
  std::atomic<int> trips_{0};
  std::thread watchdog_;
};

}  // namespace photorig::capture
