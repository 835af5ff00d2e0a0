#pragma once
// Shared by the capture tests: small rigs, expected images from a recording, the LED
// history checks, and a photorigd process runner.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "capture/convert.h"
#include "capture/leds.h"
#include "capture/replay/recording.h"
#include "core/capture_set.h"
#include "core/image.h"
#include "core/image_io.h"
#include "rig-config/rig.h"
#include "tests/testing/testing.h"

extern char** environ;

namespace photorig::capture::test {

struct TestRigOptions {
  int leds = 4;
  std::string pixel_format = "YUYV";
  int width = 32;
  int height = 24;
  double fps = 100;
  int settle_frames = 2;
  int frames_per_state = 1;
  int dark_frames = 1;
  std::vector<double> brackets;  // empty: one exposure
  double max_on_ms = 2000;
};

inline std::string TestRigYaml(const TestRigOptions& o) {
  std::ostringstream y;
  y << "format: photorig.rig/1\nname: test-rig\ncamera:\n  device: /dev/video0\n"
    << "  width: " << o.width << "\n  height: " << o.height << "\n  pixel_format: " << o.pixel_format << "\n"
    << "  fps: " << o.fps << "\n  exposure_us: 4000\n  gain: 1.0\nleds:\n";
  for (int i = 0; i < o.leds; ++i) {
    y << "  - {id: " << i << ", chip: gpiochip" << (i % 2) << ", line: " << (4 + i)
      << ", active: " << (i % 3 == 2 ? "low" : "high") << ", max_on_ms: " << o.max_on_ms << ", position_mm: ["
      << 100 * std::cos(i) << ", " << 100 * std::sin(i) << ", 80]}\n";
  }
  y << "sequence:\n  settle_frames: " << o.settle_frames << "\n  frames_per_state: " << o.frames_per_state
    << "\n  dark_frames: " << o.dark_frames << "\n";
  if (!o.brackets.empty()) {
    y << "  exposure_brackets_us: [";
    for (std::size_t i = 0; i < o.brackets.size(); ++i) y << (i ? ", " : "") << o.brackets[i];
    y << "]\n";
  }
  return y.str();
}

inline rigconfig::Rig TestRig(const TestRigOptions& o = {}) {
  return rigconfig::ParseRig(TestRigYaml(o), "test-rig.yaml");
}

// The linear image the capture of `leds` at `exposure_us` must produce from `rec`
// (one recorded frame per state: the average of N copies is the frame itself).
inline core::Image ExpectedImage(const Recording& rec, const std::vector<int>& leds, double exposure_us,
                                 bool srgb = true) {
  const RecordedState* st = rec.Find(leds, exposure_us);
  EXPECT_NE(st, nullptr);
  RawFrame f;
  f.format = rec.format;
  f.bytes = st->frames[0].bytes;
  core::Image out;
  ConvertOptions co;
  co.srgb_8bit = srgb;
  ConvertToLinear(f, co, &out);
  return out;
}

// Largest absolute difference between two images of one size (inf when sizes differ).
inline double MaxDiff(const core::Image& a, const core::Image& b) {
  if (a.width() != b.width() || a.height() != b.height() || a.channels() != b.channels()) return INFINITY;
  double m = 0;
  for (std::size_t i = 0; i < a.size(); ++i) m = std::max(m, double(std::abs(a.data()[i] - b.data()[i])));
  return m;
}

// Every frame in the capture set is the recorded frame of its state (16-bit PNG
// quantisation: 1/65535 ≈ 1.5e-5).
inline void ExpectFramesMatchRecording(const std::filesystem::path& dir, const Recording& rec) {
  const core::CaptureSet set = core::ReadCaptureSet(dir);
  for (const auto& f : set.frames) {
    const auto& st = set.states[f.state];
    const core::Image got = core::ReadImage(dir / f.file);
    const core::Image want = ExpectedImage(rec, st.leds, f.exposure_us);
    EXPECT_LT(MaxDiff(got, want), 2e-5) << "frame " << f.file << " of state " << st.name
                                        << " is not the recorded frame";
  }
}

// The LED history: at most one LED state at a time (the lit set is always empty or one of
// `allowed`), and everything off at the end.
inline void ExpectOneStateAtATime(const std::vector<LedEvent>& events, const std::vector<std::vector<int>>& allowed,
                                  bool all_off_at_end = true) {
  std::vector<int> lit;
  for (const auto& e : events) {
    if (e.lit) {
      lit.push_back(e.id);
    } else {
      lit.erase(std::remove(lit.begin(), lit.end(), e.id), lit.end());
    }
    std::vector<int> sorted = lit;
    std::sort(sorted.begin(), sorted.end());
    if (sorted.empty()) continue;
    EXPECT_NE(std::find(allowed.begin(), allowed.end(), sorted), allowed.end())
        << "LEDs lit together outside any planned state, at t=" << e.t_ns << " ns (" << sorted.size() << " lit)";
  }
  if (all_off_at_end) {
    EXPECT_TRUE(lit.empty()) << lit.size() << " LED(s) still lit at the end";
  }
}

// Waits (bounded) until `pred` holds; false on timeout.
template <typename Pred>
bool WaitFor(Pred pred, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return pred();
}

// A photorigd child process.
class DaemonProcess {
 public:
  DaemonProcess(const std::vector<std::string>& args, const std::filesystem::path& socket,
                const std::filesystem::path& log)
      : socket_(socket) {
    std::vector<std::string> argv = {(testing::BinDir() / "photorigd").string()};
    argv.insert(argv.end(), args.begin(), args.end());
    std::vector<char*> cargv;
    for (auto& a : argv) cargv.push_back(a.data());
    cargv.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    const int rc = posix_spawn(&pid_, cargv[0], &fa, nullptr, cargv.data(), environ);
    posix_spawn_file_actions_destroy(&fa);
    if (rc != 0) {
      pid_ = -1;
      ADD_FAILURE() << "cannot start " << argv[0] << ": " << std::strerror(rc);
    }
  }
  ~DaemonProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      int st;
      ::waitpid(pid_, &st, 0);
    }
  }
  // Waits until the socket accepts connections (or the process died).
  bool WaitReady(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000)) {
    return WaitFor(
               [&] {
                 if (pid_ <= 0 || Exited()) return true;
                 const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
                 sockaddr_un a{};
                 a.sun_family = AF_UNIX;
                 std::snprintf(a.sun_path, sizeof(a.sun_path), "%s", socket_.c_str());
                 const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) == 0;
                 ::close(fd);
                 return ok;
               },
               timeout) &&
           !Exited();
  }
  bool Exited() {
    if (pid_ <= 0) return true;
    if (exited_) return true;
    int st;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      exited_ = true;
      status_ = st;
    }
    return exited_;
  }
  // Sends `sig` and waits (bounded) for the exit; returns the wait status or -1.
  int Stop(int sig, std::chrono::milliseconds timeout = std::chrono::milliseconds(10000)) {
    if (pid_ <= 0) return -1;
    if (!Exited()) ::kill(pid_, sig);
    if (!WaitFor([&] { return Exited(); }, timeout)) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status_, 0);
      pid_ = -1;
      return -1;
    }
    pid_ = -1;
    return status_;
  }
  pid_t pid() const { return pid_; }

 private:
  std::filesystem::path socket_;
  pid_t pid_ = -1;
  bool exited_ = false;
  int status_ = 0;
};

}  // namespace photorig::capture::test
