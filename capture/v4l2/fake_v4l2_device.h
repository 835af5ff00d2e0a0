#pragma once
// A fake V4L2 capture device behind the V4l2Io seam. It follows the kernel's rules, so the
// real backend's code runs in tests and in `photorigd --backend replay`:
//  - one open at a time (EBUSY), unknown fds give EBADF, unknown ioctls ENOTTY;
//  - ENUM_FMT lists the offered formats; S_FMT/TRY_FMT with a pixel format not offered is
//    EINVAL; the size is adjusted to the offered one (as drivers do); S_FMT or REQBUFS
//    while streaming is EBUSY;
//  - REQBUFS needs V4L2_MEMORY_MMAP; QUERYBUF/QBUF before REQBUFS or with a bad index is
//    EINVAL; queueing a buffer twice is EINVAL; mmap needs a QUERYBUF offset; REQBUFS
//    while buffers are mapped is EBUSY; STREAMON without buffers is EINVAL; DQBUF when not
//    streaming is EINVAL, with nothing ready EAGAIN (the device is always non-blocking);
//  - controls: exposure (auto menu, absolute in 100 µs), gain, white balance; others EINVAL;
//  - after unplug every call but close fails with ENODEV and poll reports POLLERR.
//
// Frames come at a fixed rate from STREAMON (frame k ends at t0 + (k+1)/fps, its
// exposure starts one period earlier; timestamps are start-of-exposure, CLOCK_MONOTONIC).
// A frame due while no buffer is queued is dropped (its sequence number is skipped), as a
// real driver does. Content comes from a fill callback (the replay backend serves the
// recorded frame of whatever LEDs were lit `latency_frames` periods before the frame's
// exposure started). Faults: dropped sequences, stalls (timeouts), corrupt buffers, unplug.

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "capture/frame.h"
#include "capture/v4l2/v4l2_io.h"

namespace photorig::capture {

struct FakeFrameRequest {
  int64_t sequence = 0;
  int64_t start_ns = 0;    // exposure start, CLOCK_MONOTONIC
  int64_t content_ns = 0;  // the instant whose lighting the frame shows (start − latency)
  double exposure_us = 0;  // exposure in effect at content_ns
  FrameFormat format;
};
// Writes one frame into dst (capacity bytes) and returns the bytes used.
using FakeFrameFill = std::function<std::size_t(const FakeFrameRequest& request, uint8_t* dst, std::size_t capacity)>;

struct FakeV4l2Options {
  std::string device = "/dev/video0";
  struct Offer {
    uint32_t fourcc = kFourccYuyv;
    int width = 640;
    int height = 480;
  };
  std::vector<Offer> formats{Offer{}};  // the first is the default format
  double fps = 30;                      // the replay rate, (0, 10000]; S_PARM reports it back
  int latency_frames = 0;               // content lags the exposure start by this many periods
  std::set<int64_t> drop_sequences;     // these frames are never delivered
  int drop_every = 0;                   // > 0: every Nth frame (sequence % N == N-1) is dropped
  std::set<int64_t> corrupt_sequences;  // delivered with V4L2_BUF_FLAG_ERROR
  int64_t stall_at_sequence = -1;       // ≥ 0: no frame for stall_ms before this one (once: a
                                        // STREAMOFF after it was reached ends it)
  double stall_ms = 0;
  int64_t unplug_at_sequence = -1;  // ≥ 0: the device vanishes when this frame is due
  bool timestamps_at_start = true;  // SOE timestamps (false: end of frame)
};

struct FakeV4l2Stats {
  int64_t delivered = 0;                                     // frames that reached a buffer
  int64_t dropped_no_buffer = 0;                             // frames lost because the application had no buffer queued
  int64_t dropped_injected = 0;                              // drop_sequences / drop_every
  std::vector<std::pair<int64_t, double>> exposure_changes;  // (t_ns, µs)
};

class FakeV4l2Device : public V4l2Io {
 public:
  FakeV4l2Device(FakeV4l2Options options, FakeFrameFill fill);

  int Open(const std::string& path, int flags) override;
  int Close(int fd) override;
  int Ioctl(int fd, unsigned long request, void* arg) override;
  void* Mmap(std::size_t length, int prot, int flags, int fd, off_t offset) override;
  int Munmap(void* address, std::size_t length) override;
  int Poll(pollfd* fds, nfds_t count, int timeout_ms) override;

  // Pulls the plug now (in addition to unplug_at_sequence).
  void Unplug();
  FakeV4l2Stats stats() const;
  double exposure_us() const;

 private:
  struct Buffer {
    std::vector<uint8_t> data;
    enum State { kUser, kQueued, kDone } state = kUser;
    uint32_t bytesused = 0;
    int64_t sequence = 0;
    int64_t timestamp_ns = 0;
    bool error = false;
    bool mapped = false;
  };
  int Fail(int err);
  void Advance(int64_t now_ns);  // produces every frame due by now
  int64_t FrameEndNs(int64_t k) const;
  double ExposureAt(int64_t t_ns) const;
  int DoIoctl(unsigned long request, void* arg);

  FakeV4l2Options options_;
  FakeFrameFill fill_;
  mutable std::mutex mutex_;
  int fd_ = -1;
  bool unplugged_ = false;
  std::size_t format_index_ = 0;
  std::vector<Buffer> buffers_;
  std::deque<int> queued_, done_;
  bool streaming_ = false;
  int64_t t0_ns_ = 0;
  int64_t next_k_ = 0;
  // Controls.
  int32_t exposure_auto_ = 3;  // V4L2_EXPOSURE_APERTURE_PRIORITY, like most UVC cameras
  int32_t exposure_100us_ = 100;
  int32_t gain_ = 1;
  int32_t awb_ = 1;
  int32_t red_balance_ = 1024, blue_balance_ = 1024;
  FakeV4l2Stats stats_;
};

}  // namespace photorig::capture
