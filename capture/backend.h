#pragma once
// Backends: "hw" (libgpiod LEDs + V4L2 camera on the kernel) or "replay" (fake LEDs + the
// fake V4L2 device serving a recorded sequence). Both run the same V4l2Camera code.

#include <filesystem>
#include <functional>
#include <memory>
#include <set>
#include <string>

#include "capture/frame.h"
#include "capture/leds.h"
#include "capture/replay/recording.h"
#include "capture/v4l2/fake_v4l2_device.h"
#include "rig-config/rig.h"

namespace photorig::capture {

struct ReplayOptions {
  std::filesystem::path recording;  // recording folder; empty = SynthesizeRecording(rig)
  double fps = 0;                   // replay frame rate; 0 = the recording's (or the rig's)
  int latency_frames = 0;           // see FakeV4l2Options
  std::filesystem::path led_log;    // FakeLedDriver JSON-lines log; empty = none
  // Faults, applied to the first camera opened only (a reopen finds a healthy device, as
  // after replugging): see FakeV4l2Options.
  int drop_every = 0;
  std::set<int64_t> drop_sequences;
  std::set<int64_t> corrupt_sequences;
  int64_t stall_at_sequence = -1;
  double stall_ms = 0;
  int64_t unplug_at_sequence = -1;
  // Used when recording is empty; width, height, fps and fourcc 0 take the rig's camera.
  SynthRecordingOptions synth{0, 0, 0, 0, 1, true, 1};

  bool IsValid(std::string* why) const;
};

struct BackendOptions {
  enum class Kind {
    kHw,      // "hw": libgpiod + V4L2
    kReplay,  // "replay": the fakes, replaying a recording
  };
  Kind kind = Kind::kReplay;
  ReplayOptions replay;
  int buffer_count = 4;  // V4L2 mmap buffers
};

class Backend {
 public:
  Backend(const rigconfig::Rig& rig, BackendOptions options);
  ~Backend();

  // The LEDs (a SafeLedDriver: watchdog, all-off on destruction), held for the backend's life.
  SafeLedDriver* leds() { return leds_.get(); }
  // Opens the camera (a fresh V4l2Camera each time, so a replugged camera works again).
  std::unique_ptr<FrameSource> OpenCamera();
  // Replay only: the fake LEDs (history); null for hw.
  FakeLedDriver* fake_leds() { return fake_leds_; }
  const Recording* recording() const { return recording_.get(); }

 private:
  rigconfig::Rig rig_;
  BackendOptions options_;
  std::shared_ptr<const Recording> recording_;
  FakeLedDriver* fake_leds_ = nullptr;  // owned by leds_
  std::unique_ptr<SafeLedDriver> leds_;
  int cameras_opened_ = 0;
};

}  // namespace photorig::capture
