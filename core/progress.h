#pragma once
// A progress reporter for long work: a redrawn bar when stderr is a terminal, plain
// lines ("fit: residual 40% (12/30)") otherwise, so logs and CI stay readable.
// Thread-safe: Advance() may be called from worker threads.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

namespace photorig::core {

struct ProgressOptions {
  // Where lines go; defaults to stderr. Tests replace it to capture output.
  std::function<void(const std::string&)> sink;
  // Force the plain-line mode even on a terminal.
  bool plain = false;
  // Plain mode prints a line each time progress crosses this many percent.
  int plain_step_percent = 10;
  // Nothing is printed at all (library users that report otherwise).
  bool quiet = false;
};

class Progress {
 public:
  Progress(std::string label, int64_t total, ProgressOptions options = {});
  ~Progress();  // calls Finish() if not yet done
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void Advance(int64_t n = 1);
  void Finish();
  int64_t done() const { return done_.load(); }
  int64_t total() const { return total_; }

 private:
  void Report(int64_t done, bool final);

  std::string label_;
  int64_t total_;
  ProgressOptions options_;
  bool terminal_;
  std::atomic<int64_t> done_{0};
  std::mutex mutex_;
  int last_percent_ = -1;
  bool finished_ = false;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
};

}  // namespace photorig::core
