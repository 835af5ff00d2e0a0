#include "capture/v4l2/v4l2_camera.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>

#include "capture/convert.h"
#include "core/error.h"
#include "core/log.h"

namespace photorig::capture {
namespace {

int64_t Ns(const timeval& tv) { return int64_t{tv.tv_sec} * 1000000000 + int64_t{tv.tv_usec} * 1000; }

}  // namespace

bool V4l2CameraOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (device.empty()) return fail("device: must not be empty");
  if (width < 1 || width > 16384) return fail("width: " + std::to_string(width) + " not in [1, 16384]");
  if (height < 1 || height > 16384) return fail("height: " + std::to_string(height) + " not in [1, 16384]");
  if (!(fps > 0 && fps <= 1000)) return fail("fps: " + std::to_string(fps) + " not in (0, 1000]");
  if (!(exposure_us >= 1 && exposure_us <= 1e7)) return fail("exposure_us: not in [1, 1e7]");
  if (buffer_count < 2 || buffer_count > 32) return fail("buffer_count: not in [2, 32]");
  if (FourccBytesPerPixel(fourcc) == 0 && fourcc != kFourccMjpeg)
    return fail("fourcc: unsupported " + FourccText(fourcc));
  return true;
}

V4l2Camera::V4l2Camera(V4l2CameraOptions options, std::shared_ptr<V4l2Io> io)
    : options_(std::move(options)), io_(std::move(io)) {
  std::string why;
  if (!options_.IsValid(&why)) throw core::InputError({"", 0, 0, "camera"}, why);
  fd_ = io_->Open(options_.device, O_RDWR | O_NONBLOCK);
  if (fd_ < 0) Fail("cannot open", errno);
  try {
    v4l2_capability cap{};
    if (Xioctl(VIDIOC_QUERYCAP, &cap) < 0) Fail("VIDIOC_QUERYCAP (is it a V4L2 device?)", errno);
    info_.driver = reinterpret_cast<const char*>(cap.driver);
    info_.card = reinterpret_cast<const char*>(cap.card);
    const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE)) Fail("is not a video capture device", ENOTTY);
    if (!(caps & V4L2_CAP_STREAMING)) Fail("does not support streaming I/O", ENOTTY);

    for (uint32_t i = 0;; ++i) {
      v4l2_fmtdesc desc{};
      desc.index = i;
      desc.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      if (Xioctl(VIDIOC_ENUM_FMT, &desc) < 0) {
        if (errno == EINVAL) break;
        Fail("VIDIOC_ENUM_FMT", errno);
      }
      info_.formats.push_back(desc.pixelformat);
    }
    if (std::find(info_.formats.begin(), info_.formats.end(), options_.fourcc) == info_.formats.end()) {
      std::string offered;
      for (uint32_t f : info_.formats) offered += (offered.empty() ? "" : ", ") + FourccText(f);
      Fail("does not offer pixel format " + FourccText(options_.fourcc) + " (it offers: " + offered + ")", EINVAL);
    }

    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    fmt.fmt.pix.width = options_.width;
    fmt.fmt.pix.height = options_.height;
    fmt.fmt.pix.pixelformat = options_.fourcc;
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (Xioctl(VIDIOC_S_FMT, &fmt) < 0) Fail("VIDIOC_S_FMT " + FourccText(options_.fourcc), errno);
    if (fmt.fmt.pix.pixelformat != options_.fourcc || int(fmt.fmt.pix.width) != options_.width ||
        int(fmt.fmt.pix.height) != options_.height) {
      Fail("set " + std::to_string(fmt.fmt.pix.width) + "x" + std::to_string(fmt.fmt.pix.height) + " " +
               FourccText(fmt.fmt.pix.pixelformat) + " when asked for " + std::to_string(options_.width) + "x" +
               std::to_string(options_.height) + " " + FourccText(options_.fourcc),
           EINVAL);
    }
    format_.fourcc = fmt.fmt.pix.pixelformat;
    format_.width = fmt.fmt.pix.width;
    format_.height = fmt.fmt.pix.height;
    format_.bytes_per_line = fmt.fmt.pix.bytesperline;
    format_.image_size = fmt.fmt.pix.sizeimage;

    v4l2_streamparm parm{};
    parm.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    parm.parm.capture.timeperframe.numerator = 1000;
    parm.parm.capture.timeperframe.denominator = static_cast<uint32_t>(std::lround(options_.fps * 1000));
    fps_ = options_.fps;
    if (Xioctl(VIDIOC_S_PARM, &parm) < 0) {
      PHOTORIG_LOG(kWarning) << options_.device << ": VIDIOC_S_PARM failed (" << std::strerror(errno)
                             << "); the frame rate is the driver's";
    } else if (parm.parm.capture.timeperframe.numerator > 0 && parm.parm.capture.timeperframe.denominator > 0) {
      fps_ = double(parm.parm.capture.timeperframe.denominator) / parm.parm.capture.timeperframe.numerator;
    }

    SetControl(V4L2_CID_EXPOSURE_AUTO, V4L2_EXPOSURE_MANUAL, "exposure_auto=manual");
    SetExposure(options_.exposure_us);
    if (options_.gain >= 0) SetControl(V4L2_CID_GAIN, static_cast<int32_t>(std::lround(options_.gain)), "gain");
    SetControl(V4L2_CID_AUTO_WHITE_BALANCE, options_.auto_white_balance ? 1 : 0, "white_balance_automatic");
    if (!options_.auto_white_balance) {
      const std::pair<uint32_t, double> balances[] = {{V4L2_CID_RED_BALANCE, options_.red_gain},
                                                      {V4L2_CID_BLUE_BALANCE, options_.blue_gain}};
      for (const auto& [id, g] : balances) {
        if (g <= 0) continue;
        v4l2_queryctrl q{};
        q.id = id;
        if (Xioctl(VIDIOC_QUERYCTRL, &q) < 0) continue;
        const int32_t v =
            std::clamp<int32_t>(static_cast<int32_t>(std::lround(q.default_value * g)), q.minimum, q.maximum);
        SetControl(id, v, id == V4L2_CID_RED_BALANCE ? "red_balance" : "blue_balance");
      }
    }

    v4l2_requestbuffers req{};
    req.count = options_.buffer_count;
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(VIDIOC_REQBUFS, &req) < 0) Fail("VIDIOC_REQBUFS", errno);
    if (req.count < 2) Fail("gave only " + std::to_string(req.count) + " buffer(s)", ENOMEM);
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer buf{};
      buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buf.memory = V4L2_MEMORY_MMAP;
      buf.index = i;
      if (Xioctl(VIDIOC_QUERYBUF, &buf) < 0) Fail("VIDIOC_QUERYBUF", errno);
      void* p = io_->Mmap(buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
      if (p == MAP_FAILED) Fail("mmap buffer " + std::to_string(i), errno);
      buffers_.push_back({p, buf.length});
    }
  } catch (...) {
    ReleaseBuffers();
    io_->Close(fd_);
    fd_ = -1;
    throw;
  }
}

V4l2Camera::~V4l2Camera() {
  try {
    Stop();
  } catch (const std::exception& e) {
    PHOTORIG_LOG(kWarning) << options_.device << ": " << e.what();
  }
  ReleaseBuffers();
  if (fd_ >= 0) io_->Close(fd_);
}

void V4l2Camera::ReleaseBuffers() {
  for (auto& b : buffers_) io_->Munmap(b.address, b.length);
  buffers_.clear();
}

int V4l2Camera::Xioctl(unsigned long request, void* arg) {
  int r;
  do {
    r = io_->Ioctl(fd_, request, arg);
  } while (r < 0 && errno == EINTR);
  return r;
}

void V4l2Camera::Fail(const std::string& what, int err) {
  if (err == ENODEV) core::ThrowErrno("camera " + options_.device + " unplugged (" + what + ")", err);
  core::ThrowErrno("camera " + options_.device + ": " + what, err);
}

bool V4l2Camera::SetControl(uint32_t id, int32_t value, const char* name) {
  v4l2_control c{};
  c.id = id;
  c.value = value;
  if (Xioctl(VIDIOC_S_CTRL, &c) < 0) {
    if (errno == ENODEV) Fail(std::string("set control ") + name, errno);
    PHOTORIG_LOG(kWarning) << options_.device << ": cannot set " << name << " = " << value << " ("
                           << std::strerror(errno) << ")";
    return false;
  }
  return true;
}

void V4l2Camera::SetExposure(double exposure_us) {
  // V4L2_CID_EXPOSURE_ABSOLUTE is in units of 100 µs.
  const int32_t v = std::max<int32_t>(1, static_cast<int32_t>(std::lround(exposure_us / 100.0)));
  SetControl(V4L2_CID_EXPOSURE_ABSOLUTE, v, "exposure_time_absolute");
  exposure_us_ = exposure_us;
}

void V4l2Camera::Start() {
  if (streaming_) return;
  for (std::size_t i = 0; i < buffers_.size(); ++i) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    buf.index = static_cast<uint32_t>(i);
    if (Xioctl(VIDIOC_QBUF, &buf) < 0) Fail("VIDIOC_QBUF", errno);
  }
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (Xioctl(VIDIOC_STREAMON, &type) < 0) Fail("VIDIOC_STREAMON", errno);
  streaming_ = true;
}

void V4l2Camera::Stop() {
  if (!streaming_) return;
  streaming_ = false;
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  if (Xioctl(VIDIOC_STREAMOFF, &type) < 0) Fail("VIDIOC_STREAMOFF", errno);
}

bool V4l2Camera::Next(std::chrono::milliseconds timeout, RawFrame* frame) {
  PHOTORIG_CHECK(streaming_);
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  bool poll_error = false;
  for (;;) {
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (Xioctl(VIDIOC_DQBUF, &buf) == 0) {
      PHOTORIG_CHECK_LT(buf.index, buffers_.size());
      const std::size_t used = std::min<std::size_t>(buf.bytesused, buffers_[buf.index].length);
      frame->format = format_;
      frame->bytes.resize(used);
      std::memcpy(frame->bytes.data(), buffers_[buf.index].address, used);
      frame->timestamp_ns = Ns(buf.timestamp);
      frame->sequence = buf.sequence;
      frame->error = (buf.flags & V4L2_BUF_FLAG_ERROR) != 0;
      const bool soe = (buf.flags & V4L2_BUF_FLAG_TSTAMP_SRC_MASK) == V4L2_BUF_FLAG_TSTAMP_SRC_SOE;
      info_.timestamps_at_start = soe;
      // An end-of-frame timestamp: the exposure began at most one frame period (or one
      // exposure, if longer) before it — the conservative estimate for a rolling shutter.
      const double back_us = std::max(exposure_us_, 1e6 / fps_);
      frame->start_ns = soe ? frame->timestamp_ns : frame->timestamp_ns - static_cast<int64_t>(back_us * 1000);
      if (Xioctl(VIDIOC_QBUF, &buf) < 0) Fail("VIDIOC_QBUF", errno);
      return true;
    }
    if (errno != EAGAIN) Fail("VIDIOC_DQBUF", errno);
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    pollfd p{fd_, POLLIN, 0};
    const int r = io_->Poll(&p, 1, static_cast<int>(left.count()) + 1);
    if (r < 0) {
      if (errno == EINTR) continue;
      Fail("poll", errno);
    }
    if (r == 0) continue;  // re-check the deadline (and DQBUF once more)
    // POLLERR: the next DQBUF tells why (ENODEV when unplugged); a second one in a row
    // with nothing to dequeue is an I/O error.
    if (p.revents & (POLLERR | POLLHUP | POLLNVAL)) {
      if (poll_error) Fail("poll reported an error", EIO);
      poll_error = true;
    } else {
      poll_error = false;
    }
  }
}

}  // namespace photorig::capture
