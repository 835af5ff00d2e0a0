#pragma once
// The V4L2 backend of FrameSource, written against the V4l2Io seam so the same code runs on
// a real /dev/videoN and on FakeV4l2Device in tests.
//
// Open: QUERYCAP (capture + streaming required), ENUM_FMT (the requested format must be
// offered), S_FMT (the driver may not change the size), S_PARM (frame rate), manual
// exposure, gain and white-balance controls (a control the driver lacks is a warning), then
// REQBUFS/QUERYBUF/mmap/QBUF. Start: STREAMON. Next: poll with a timeout, DQBUF, copy, QBUF.
// EINTR is retried, EAGAIN waits again, ENODEV throws SystemError "camera ... unplugged".

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "capture/frame.h"
#include "capture/v4l2/v4l2_io.h"

namespace photorig::capture {

struct V4l2CameraOptions {
  std::string device = "/dev/video0";
  uint32_t fourcc = kFourccYuyv;
  int width = 640;             // pixels
  int height = 480;            // pixels
  double fps = 30;             // requested through S_PARM, (0, 1000]
  double exposure_us = 10000;  // manual exposure, µs (V4L2 units are 100 µs)
  double gain = 1.0;           // V4L2_CID_GAIN value, driver units; < 0 leaves it alone
  bool auto_white_balance = false;
  // Relative to the driver's default red/blue balance control value; ≤ 0 leaves it alone.
  double red_gain = 1.0;
  double blue_gain = 1.0;
  int buffer_count = 4;  // mmap buffers requested, [2, 32]

  bool IsValid(std::string* why) const;
};

// Fills `info` (may be null) with what QUERYCAP and ENUM_FMT told.
struct V4l2DeviceInfo {
  std::string driver;
  std::string card;
  std::vector<uint32_t> formats;
  bool timestamps_at_start = false;  // V4L2_BUF_FLAG_TSTAMP_SRC_SOE seen
};

class V4l2Camera : public FrameSource {
 public:
  // Opens and configures the device; throws core::SystemError (with the device path and
  // what was asked) on failure, and core::InputError when the options are invalid.
  V4l2Camera(V4l2CameraOptions options, std::shared_ptr<V4l2Io> io);
  ~V4l2Camera() override;
  V4l2Camera(const V4l2Camera&) = delete;
  V4l2Camera& operator=(const V4l2Camera&) = delete;

  void Start() override;
  bool Next(std::chrono::milliseconds timeout, RawFrame* frame) override;
  void Stop() override;
  void SetExposure(double exposure_us) override;
  double exposure_us() const override { return exposure_us_; }
  FrameFormat format() const override { return format_; }
  double fps() const override { return fps_; }
  const V4l2DeviceInfo& info() const { return info_; }

 private:
  struct Buffer {
    void* address = nullptr;
    std::size_t length = 0;
  };
  int Xioctl(unsigned long request, void* arg);  // retries EINTR
  [[noreturn]] void Fail(const std::string& what, int err);
  bool SetControl(uint32_t id, int32_t value, const char* name);
  void ReleaseBuffers();

  V4l2CameraOptions options_;
  std::shared_ptr<V4l2Io> io_;
  int fd_ = -1;
  V4l2DeviceInfo info_;
  FrameFormat format_;
  double fps_ = 0;
  double exposure_us_ = 0;
  std::vector<Buffer> buffers_;
  bool streaming_ = false;
};

}  // namespace photorig::capture
