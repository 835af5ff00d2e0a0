#include "capture/leds.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <ctime>
#include <fstream>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/log.h"

namespace photorig::capture {

int64_t MonotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1000000000 + ts.tv_nsec;
}

std::vector<LedLine> LedLinesFromRig(const rigconfig::Rig& rig) {
  std::vector<LedLine> lines;
  for (const auto& led : rig.leds) {
    lines.push_back({led.id, led.chip, led.line, led.active_high, led.max_on_ms});
  }
  return lines;
}

LedOffGuard::~LedOffGuard() {
  if (driver_ == nullptr) return;
  try {
    driver_->AllOff();
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kError) << "could not switch the LEDs off: " << e.what();
  }
}

// ---------------------------------------------------------------------------------------
FakeLedDriver::FakeLedDriver(std::vector<LedLine> lines, const std::filesystem::path& log_file)
    : lines_(std::move(lines)), lit_(lines_.size(), false) {
  if (!log_file.empty()) {
    log_fd_ = ::open(log_file.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (log_fd_ < 0) core::ThrowErrno("cannot open LED log " + log_file.string());
  }
}

FakeLedDriver::~FakeLedDriver() {
  if (log_fd_ >= 0) ::close(log_fd_);
}

std::vector<bool> WantedLines(const std::vector<LedLine>& lines, const std::vector<int>& lit) {
  std::vector<bool> want(lines.size(), false);
  for (int id : lit) {
    bool found = false;
    for (std::size_t i = 0; i < lines.size(); ++i) {
      if (lines[i].id == id) want[i] = found = true;
    }
    PHOTORIG_CHECK(found);
  }
  return want;
}

void FakeLedDriver::Set(const std::vector<int>& lit) {
  if (fail_sets_.load() > 0) {
    --fail_sets_;
    core::ThrowErrno("fake GPIO: set lines", EIO);
  }
  const std::vector<bool> want = WantedLines(lines_, lit);
  std::lock_guard lock(mutex_);
  // Off before on: two states never overlap.
  for (int pass = 0; pass < 2; ++pass) {
    const bool target = pass == 1;
    for (std::size_t i = 0; i < lines_.size(); ++i) {
      if (want[i] != target || lit_[i] == target) continue;
      lit_[i] = target;
      LedEvent e;
      e.t_ns = MonotonicNs();
      e.id = lines_[i].id;
      e.chip = lines_[i].chip;
      e.line = lines_[i].line;
      e.lit = target;
      e.level = (target == lines_[i].active_high) ? 1 : 0;
      if (history_.size() >= 100000) history_.erase(history_.begin(), history_.begin() + 50000);
      history_.push_back(e);
      if (log_fd_ >= 0) {
        const nlohmann::json j = {{"t_ns", e.t_ns}, {"led", e.id},  {"chip", e.chip},
                                  {"line", e.line}, {"lit", e.lit}, {"level", e.level}};
        const std::string text = j.dump() + "\n";
        if (::write(log_fd_, text.data(), text.size()) != static_cast<ssize_t>(text.size())) {
          PHOTORIG_LOG(kWarning) << "LED log write failed";
        }
      }
    }
  }
}

std::vector<int> FakeLedDriver::Lit() const {
  std::lock_guard lock(mutex_);
  std::vector<int> ids;
  for (std::size_t i = 0; i < lines_.size(); ++i) {
    if (lit_[i]) ids.push_back(lines_[i].id);
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

std::vector<int> FakeLedDriver::LitAt(int64_t t_ns) const {
  std::lock_guard lock(mutex_);
  // Replay the history backwards from now: undo every change after t.
  std::vector<bool> lit = lit_;
  for (auto it = history_.rbegin(); it != history_.rend() && it->t_ns > t_ns; ++it) {
    for (std::size_t i = 0; i < lines_.size(); ++i) {
      if (lines_[i].id == it->id) lit[i] = !it->lit;
    }
  }
  std::vector<int> ids;
  for (std::size_t i = 0; i < lines_.size(); ++i) {
    if (lit[i]) ids.push_back(lines_[i].id);
  }
  std::sort(ids.begin(), ids.end());
  return ids;
}

std::vector<LedEvent> FakeLedDriver::History() const {
  std::lock_guard lock(mutex_);
  return history_;
}

std::vector<LedEvent> ReadLedLog(const std::filesystem::path& log_file) {
  std::ifstream in(log_file);
  std::vector<LedEvent> events;
  std::string line;
  while (std::getline(in, line)) {
    const auto j = nlohmann::json::parse(line, nullptr, false);
    if (j.is_discarded() || !j.is_object()) continue;  // a torn last line
    LedEvent e;
    e.t_ns = j.value("t_ns", int64_t{0});
    e.id = j.value("led", 0);
    e.chip = j.value("chip", "");
    e.line = j.value("line", 0);
    e.lit = j.value("lit", false);
    e.level = j.value("level", 0);
    events.push_back(e);
  }
  return events;
}

// ---------------------------------------------------------------------------------------
SafeLedDriver::SafeLedDriver(std::unique_ptr<LedDriver> backend, std::vector<LedLine> lines, SafeLedOptions options)
    : backend_(std::move(backend)), lines_(std::move(lines)), options_(options), on_since_(lines_.size()) {
  PHOTORIG_CHECK(backend_ != nullptr);
  backend_->AllOff();
  watchdog_ = std::thread([this] { Watchdog(); });
}

SafeLedDriver::~SafeLedDriver() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  watchdog_.join();
  try {
    backend_->AllOff();
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kError) << "could not switch the LEDs off: " << e.what();
  }
}

void SafeLedDriver::Set(const std::vector<int>& lit) {
  std::lock_guard lock(mutex_);
  std::vector<int> sorted = lit;
  std::sort(sorted.begin(), sorted.end());
  sorted.erase(std::unique(sorted.begin(), sorted.end()), sorted.end());
  backend_->Set(sorted);
  const auto now = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < lines_.size(); ++i) {
    const bool on = std::binary_search(sorted.begin(), sorted.end(), lines_[i].id);
    const bool was = std::binary_search(lit_.begin(), lit_.end(), lines_[i].id);
    if (on && !was) on_since_[i] = now;
  }
  lit_ = sorted;
}

std::vector<int> SafeLedDriver::Lit() const {
  std::lock_guard lock(mutex_);
  return lit_;
}

void SafeLedDriver::Watchdog() {
  std::unique_lock lock(mutex_);
  while (!stop_) {
    cv_.wait_for(lock, options_.watchdog_period);
    if (stop_) break;
    const auto now = std::chrono::steady_clock::now();
    std::vector<int> keep;
    bool tripped = false;
    for (int id : lit_) {
      std::size_t i = 0;
      while (i < lines_.size() && lines_[i].id != id) ++i;
      const double on_ms =
          i < lines_.size() ? std::chrono::duration<double, std::milli>(now - on_since_[i]).count() : 0.0;
      if (i < lines_.size() && on_ms > lines_[i].max_on_ms) {
        PHOTORIG_LOG(kWarning) << "watchdog: LED " << id << " lit for " << on_ms << " ms, past its max_on_ms "
                               << lines_[i].max_on_ms << "; switching it off";
        tripped = true;
      } else {
        keep.push_back(id);
      }
    }
    if (tripped) {
      ++trips_;
      try {
        backend_->Set(keep);
        lit_ = keep;
      } catch (const std::exception& e) {
        PHOTORIG_LOG(kError) << "watchdog could not switch LEDs off: " << e.what();
      }
    }
  }
}

}  // namespace photorig::capture
