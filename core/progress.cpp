#include "core/progress.h"

#include <unistd.h>

#include <cstdio>

namespace photorig::core {

Progress::Progress(std::string label, int64_t total, ProgressOptions options)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      options_(std::move(options)),
      terminal_(!options_.plain && !options_.sink && isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_) {
  if (!options_.sink) {
    options_.sink = [](const std::string& s) {
      std::fwrite(s.data(), 1, s.size(), stderr);
      std::fflush(stderr);
    };
  }
}

Progress::~Progress() { Finish(); }

void Progress::Advance(int64_t n) {
  const int64_t now = done_.fetch_add(n) + n;
  Report(now, false);
}

void Progress::Finish() {
  std::lock_guard lock(mutex_);
  if (finished_) return;
  finished_ = true;
  if (options_.quiet) return;
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  char line[256];
  std::snprintf(line, sizeof(line), "%s%s: done (%lld/%lld) in %.2f s\n", terminal_ ? "\r\033[K" : "", label_.c_str(),
                static_cast<long long>(done_.load()), static_cast<long long>(total_), seconds);
  options_.sink(line);
}

void Progress::Report(int64_t done, bool final) {
  if (options_.quiet) return;
  std::lock_guard lock(mutex_);
  if (finished_) return;
  const int percent = static_cast<int>(100 * std::min(done, total_) / total_);
  const auto now = std::chrono::steady_clock::now();
  if (terminal_) {
    if (!final && percent == last_percent_ && now - last_draw_ < std::chrono::milliseconds(100)) return;
    constexpr int kWidth = 30;
    const int filled = percent * kWidth / 100;
    std::string bar(filled, '#');
    bar.resize(kWidth, '.');
    char line[256];
    std::snprintf(line, sizeof(line), "\r\033[K%s [%s] %3d%% (%lld/%lld)", label_.c_str(), bar.c_str(), percent,
                  static_cast<long long>(done), static_cast<long long>(total_));
    options_.sink(line);
  } else {
    const int step = options_.plain_step_percent > 0 ? options_.plain_step_percent : 10;
    if (percent / step == last_percent_ / step && last_percent_ >= 0) return;
    char line[256];
    std::snprintf(line, sizeof(line), "%s: %d%% (%lld/%lld)\n", label_.c_str(), percent, static_cast<long long>(done),
                  static_cast<long long>(total_));
    options_.sink(line);
  }
  last_percent_ = percent;
  last_draw_ = now;
}

}  // namespace photorig::core
