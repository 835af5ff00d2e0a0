#include "capture/v4l2/fake_v4l2_device.h"

#include <linux/videodev2.h>
#include <sys/mman.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <thread>

#include "capture/leds.h"
#include "core/error.h"

namespace photorig::capture {
namespace {

constexpr int kFakeFd = 4242;
constexpr std::size_t kPage = 4096;

std::size_t ImageSize(const FakeV4l2Options::Offer& o) {
  const int bpp = FourccBytesPerPixel(o.fourcc);
  return std::size_t(o.width) * o.height * (bpp > 0 ? bpp : 2);  // MJPEG: a generous bound
}

}  // namespace

FakeV4l2Device::FakeV4l2Device(FakeV4l2Options options, FakeFrameFill fill)
    : options_(std::move(options)), fill_(std::move(fill)) {
  PHOTORIG_CHECK(!options_.formats.empty());
  PHOTORIG_CHECK(options_.fps > 0);
  stats_.exposure_changes.emplace_back(0, exposure_100us_ * 100.0);
}

int FakeV4l2Device::Fail(int err) {
  errno = err;
  return -1;
}

int FakeV4l2Device::Open(const std::string& path, int /*flags*/) {
  std::lock_guard lock(mutex_);
  if (path != options_.device) return Fail(ENOENT);
  if (unplugged_) return Fail(ENODEV);
  if (fd_ >= 0) return Fail(EBUSY);
  fd_ = kFakeFd;
  return fd_;
}

int FakeV4l2Device::Close(int fd) {
  std::lock_guard lock(mutex_);
  if (fd != fd_ || fd_ < 0) return Fail(EBADF);
  fd_ = -1;
  streaming_ = false;
  buffers_.clear();
  queued_.clear();
  done_.clear();
  return 0;
}

void FakeV4l2Device::Unplug() {
  std::lock_guard lock(mutex_);
  unplugged_ = true;
}

FakeV4l2Stats FakeV4l2Device::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

double FakeV4l2Device::exposure_us() const {
  std::lock_guard lock(mutex_);
  return exposure_100us_ * 100.0;
}

int64_t FakeV4l2Device::FrameEndNs(int64_t k) const {
  const double period_ns = 1e9 / options_.fps;
  int64_t end = t0_ns_ + static_cast<int64_t>(std::llround((k + 1) * period_ns));
  if (options_.stall_at_sequence >= 0 && k >= options_.stall_at_sequence) {
    end += static_cast<int64_t>(options_.stall_ms * 1e6);
  }
  return end;
}

double FakeV4l2Device::ExposureAt(int64_t t_ns) const {
  double e = stats_.exposure_changes.front().second;
  for (const auto& [t, us] : stats_.exposure_changes) {
    if (t <= t_ns) e = us;
  }
  return e;
}

void FakeV4l2Device::Advance(int64_t now_ns) {
  if (!streaming_ || unplugged_) return;
  const double period_ns = 1e9 / options_.fps;
  while (FrameEndNs(next_k_) <= now_ns) {
    const int64_t k = next_k_++;
    if (options_.unplug_at_sequence >= 0 && k >= options_.unplug_at_sequence) {
      unplugged_ = true;
      return;
    }
    const bool injected = options_.drop_sequences.count(k) > 0 ||
                          (options_.drop_every > 0 && k % options_.drop_every == options_.drop_every - 1);
    if (injected) {
      ++stats_.dropped_injected;
      continue;
    }
    if (queued_.empty()) {
      ++stats_.dropped_no_buffer;
      continue;
    }
    const int index = queued_.front();
    queued_.pop_front();
    Buffer& b = buffers_[index];
    const int64_t end = FrameEndNs(k);
    FakeFrameRequest req;
    req.sequence = k;
    req.start_ns = end - static_cast<int64_t>(period_ns);
    req.content_ns = req.start_ns - static_cast<int64_t>(options_.latency_frames * period_ns);
    req.exposure_us = ExposureAt(req.content_ns);
    const auto& offer = options_.formats[format_index_];
    req.format.fourcc = offer.fourcc;
    req.format.width = offer.width;
    req.format.height = offer.height;
    req.format.bytes_per_line = offer.width * FourccBytesPerPixel(offer.fourcc);
    req.format.image_size = static_cast<int>(ImageSize(offer));
    b.bytesused = static_cast<uint32_t>(fill_ ? fill_(req, b.data.data(), b.data.size()) : 0);
    b.sequence = k;
    b.timestamp_ns = options_.timestamps_at_start ? req.start_ns : end;
    b.error = options_.corrupt_sequences.count(k) > 0;
    b.state = Buffer::kDone;
    done_.push_back(index);
    ++stats_.delivered;
  }
}

int FakeV4l2Device::Poll(pollfd* fds, nfds_t count, int timeout_ms) {
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms < 0 ? 1 << 30 : timeout_ms);
  for (;;) {
    int64_t wait_ns = 0;
    {
      std::lock_guard lock(mutex_);
      int ready = 0;
      for (nfds_t i = 0; i < count; ++i) {
        fds[i].revents = 0;
        if (fds[i].fd != fd_ || fd_ < 0) {
          fds[i].revents = POLLNVAL;
          ++ready;
          continue;
        }
        const int64_t now = MonotonicNs();
        Advance(now);
        if (unplugged_ || !streaming_) {
          fds[i].revents = POLLERR;
          ++ready;
        } else if (!done_.empty()) {
          fds[i].revents = fds[i].events & (POLLIN | POLLRDNORM);
          ++ready;
        } else {
          wait_ns = std::max<int64_t>(FrameEndNs(next_k_) - now, 100000);
        }
      }
      if (ready > 0) return ready;
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) return 0;
    const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - now).count();
    std::this_thread::sleep_for(std::chrono::nanoseconds(std::min<int64_t>(wait_ns, left)));
  }
}

void* FakeV4l2Device::Mmap(std::size_t length, int /*prot*/, int /*flags*/, int fd, off_t offset) {
  std::lock_guard lock(mutex_);
  if (fd != fd_ || fd_ < 0) {
    errno = EBADF;
    return MAP_FAILED;
  }
  if (unplugged_) {
    errno = ENODEV;
    return MAP_FAILED;
  }
  for (std::size_t i = 0; i < buffers_.size(); ++i) {
    const std::size_t stride = (buffers_[0].data.size() + kPage - 1) / kPage * kPage;
    if (std::size_t(offset) == i * stride) {
      if (length == 0 || length > buffers_[i].data.size()) break;
      buffers_[i].mapped = true;
      return buffers_[i].data.data();
    }
  }
  errno = EINVAL;
  return MAP_FAILED;
}

int FakeV4l2Device::Munmap(void* address, std::size_t /*length*/) {
  std::lock_guard lock(mutex_);
  for (auto& b : buffers_) {
    if (b.data.data() == address) {
      b.mapped = false;
      return 0;
    }
  }
  return 0;  // buffers freed by close: nothing left to unmap
}

int FakeV4l2Device::Ioctl(int fd, unsigned long request, void* arg) {
  std::lock_guard lock(mutex_);
  if (fd != fd_ || fd_ < 0) return Fail(EBADF);
  if (unplugged_) return Fail(ENODEV);
  Advance(MonotonicNs());
  if (unplugged_) return Fail(ENODEV);
  return DoIoctl(request, arg);
}

int FakeV4l2Device::DoIoctl(unsigned long request, void* arg) {
  auto find_format = [&](uint32_t fourcc) -> int {
    for (std::size_t i = 0; i < options_.formats.size(); ++i) {
      if (options_.formats[i].fourcc == fourcc) return static_cast<int>(i);
    }
    return -1;
  };
  auto fill_pix = [&](std::size_t index, v4l2_pix_format* pix) {
    const auto& o = options_.formats[index];
    pix->width = o.width;
    pix->height = o.height;
    pix->pixelformat = o.fourcc;
    pix->field = V4L2_FIELD_NONE;
    pix->bytesperline = o.width * FourccBytesPerPixel(o.fourcc);
    pix->sizeimage = static_cast<uint32_t>(ImageSize(o));
    pix->colorspace = V4L2_COLORSPACE_SRGB;
  };
  switch (request) {
    case VIDIOC_QUERYCAP: {
      auto* cap = static_cast<v4l2_capability*>(arg);
      std::memset(cap, 0, sizeof(*cap));
      std::snprintf(reinterpret_cast<char*>(cap->driver), sizeof(cap->driver), "photorig-fake");
      std::snprintf(reinterpret_cast<char*>(cap->card), sizeof(cap->card), "photorig replay camera");
      std::snprintf(reinterpret_cast<char*>(cap->bus_info), sizeof(cap->bus_info), "platform:fake");
      cap->device_caps = V4L2_CAP_VIDEO_CAPTURE | V4L2_CAP_STREAMING;
      cap->capabilities = cap->device_caps | V4L2_CAP_DEVICE_CAPS;
      return 0;
    }
    case VIDIOC_ENUM_FMT: {
      auto* desc = static_cast<v4l2_fmtdesc*>(arg);
      if (desc->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || desc->index >= options_.formats.size()) return Fail(EINVAL);
      desc->pixelformat = options_.formats[desc->index].fourcc;
      desc->flags = desc->pixelformat == kFourccMjpeg ? V4L2_FMT_FLAG_COMPRESSED : 0;
      std::snprintf(reinterpret_cast<char*>(desc->description), sizeof(desc->description), "%s",
                    FourccText(desc->pixelformat).c_str());
      return 0;
    }
    case VIDIOC_G_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      fill_pix(format_index_, &f->fmt.pix);
      return 0;
    }
    case VIDIOC_TRY_FMT:
    case VIDIOC_S_FMT: {
      auto* f = static_cast<v4l2_format*>(arg);
      if (f->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      const int index = find_format(f->fmt.pix.pixelformat);
      if (index < 0) return Fail(EINVAL);
      if (request == VIDIOC_S_FMT) {
        if (streaming_ || !buffers_.empty()) return Fail(EBUSY);
        format_index_ = index;
      }
      fill_pix(index, &f->fmt.pix);  // the size is the offered one, whatever was asked
      return 0;
    }
    case VIDIOC_G_PARM:
    case VIDIOC_S_PARM: {
      auto* p = static_cast<v4l2_streamparm*>(arg);
      if (p->type != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      p->parm.capture.capability = V4L2_CAP_TIMEPERFRAME;
      p->parm.capture.timeperframe.numerator = 1000;
      p->parm.capture.timeperframe.denominator = static_cast<uint32_t>(std::lround(options_.fps * 1000));
      return 0;
    }
    case VIDIOC_QUERYCTRL: {
      auto* q = static_cast<v4l2_queryctrl*>(arg);
      const uint32_t id = q->id;
      std::memset(q, 0, sizeof(*q));
      q->id = id;
      q->type = V4L2_CTRL_TYPE_INTEGER;
      q->step = 1;
      switch (id) {
        case V4L2_CID_EXPOSURE_AUTO:
          q->type = V4L2_CTRL_TYPE_MENU;
          q->maximum = 3;
          q->default_value = 3;
          return 0;
        case V4L2_CID_EXPOSURE_ABSOLUTE:
          q->minimum = 1;
          q->maximum = 100000;
          q->default_value = 100;
          return 0;
        case V4L2_CID_GAIN:
          q->maximum = 1000;
          q->default_value = 1;
          return 0;
        case V4L2_CID_AUTO_WHITE_BALANCE:
          q->type = V4L2_CTRL_TYPE_BOOLEAN;
          q->maximum = 1;
          q->default_value = 1;
          return 0;
        case V4L2_CID_RED_BALANCE:
        case V4L2_CID_BLUE_BALANCE:
          q->maximum = 4095;
          q->default_value = 1024;
          return 0;
        default:
          return Fail(EINVAL);
      }
    }
    case VIDIOC_G_CTRL:
    case VIDIOC_S_CTRL: {
      auto* c = static_cast<v4l2_control*>(arg);
      int32_t* slot = nullptr;
      int32_t lo = 0, hi = 0;
      switch (c->id) {
        case V4L2_CID_EXPOSURE_AUTO:
          slot = &exposure_auto_;
          lo = 0;
          hi = 3;
          break;
        case V4L2_CID_EXPOSURE_ABSOLUTE:
          slot = &exposure_100us_;
          lo = 1;
          hi = 100000;
          break;
        case V4L2_CID_GAIN:
          slot = &gain_;
          lo = 0;
          hi = 1000;
          break;
        case V4L2_CID_AUTO_WHITE_BALANCE:
          slot = &awb_;
          lo = 0;
          hi = 1;
          break;
        case V4L2_CID_RED_BALANCE:
          slot = &red_balance_;
          lo = 0;
          hi = 4095;
          break;
        case V4L2_CID_BLUE_BALANCE:
          slot = &blue_balance_;
          lo = 0;
          hi = 4095;
          break;
        default:
          return Fail(EINVAL);
      }
      if (request == VIDIOC_G_CTRL) {
        c->value = *slot;
        return 0;
      }
      if (c->value < lo || c->value > hi) return Fail(ERANGE);
      // Manual exposure is refused while auto exposure is on, as UVC drivers do (EACCES).
      if (c->id == V4L2_CID_EXPOSURE_ABSOLUTE && exposure_auto_ != V4L2_EXPOSURE_MANUAL) return Fail(EACCES);
      *slot = c->value;
      if (c->id == V4L2_CID_EXPOSURE_ABSOLUTE) stats_.exposure_changes.emplace_back(MonotonicNs(), c->value * 100.0);
      return 0;
    }
    case VIDIOC_REQBUFS: {
      auto* r = static_cast<v4l2_requestbuffers*>(arg);
      if (r->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || r->memory != V4L2_MEMORY_MMAP) return Fail(EINVAL);
      if (streaming_) return Fail(EBUSY);
      for (const auto& b : buffers_) {
        if (b.mapped) return Fail(EBUSY);
      }
      buffers_.clear();
      queued_.clear();
      done_.clear();
      const uint32_t count = std::min<uint32_t>(r->count, 32);
      buffers_.resize(count);
      for (auto& b : buffers_) b.data.assign(ImageSize(options_.formats[format_index_]), 0);
      r->count = count;
      return 0;
    }
    case VIDIOC_QUERYBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->index >= buffers_.size()) return Fail(EINVAL);
      const std::size_t stride = (buffers_[0].data.size() + kPage - 1) / kPage * kPage;
      b->memory = V4L2_MEMORY_MMAP;
      b->length = static_cast<uint32_t>(buffers_[b->index].data.size());
      b->m.offset = static_cast<uint32_t>(b->index * stride);
      b->flags = buffers_[b->index].state == Buffer::kQueued ? V4L2_BUF_FLAG_QUEUED : 0;
      return 0;
    }
    case VIDIOC_QBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP) return Fail(EINVAL);
      if (b->index >= buffers_.size()) return Fail(EINVAL);  // also: QBUF before REQBUFS
      Buffer& buf = buffers_[b->index];
      if (buf.state != Buffer::kUser) return Fail(EINVAL);
      buf.state = Buffer::kQueued;
      queued_.push_back(static_cast<int>(b->index));
      return 0;
    }
    case VIDIOC_DQBUF: {
      auto* b = static_cast<v4l2_buffer*>(arg);
      if (b->type != V4L2_BUF_TYPE_VIDEO_CAPTURE || b->memory != V4L2_MEMORY_MMAP) return Fail(EINVAL);
      if (!streaming_) return Fail(EINVAL);
      if (done_.empty()) return Fail(EAGAIN);
      const int index = done_.front();
      done_.pop_front();
      Buffer& buf = buffers_[index];
      buf.state = Buffer::kUser;
      b->index = index;
      b->bytesused = buf.bytesused;
      b->sequence = static_cast<uint32_t>(buf.sequence);
      b->timestamp.tv_sec = buf.timestamp_ns / 1000000000;
      b->timestamp.tv_usec = (buf.timestamp_ns % 1000000000) / 1000;
      b->field = V4L2_FIELD_NONE;
      b->flags = V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC | V4L2_BUF_FLAG_MAPPED |
                 (options_.timestamps_at_start ? V4L2_BUF_FLAG_TSTAMP_SRC_SOE : V4L2_BUF_FLAG_TSTAMP_SRC_EOF) |
                 (buf.error ? V4L2_BUF_FLAG_ERROR : 0);
      return 0;
    }
    case VIDIOC_STREAMON: {
      if (*static_cast<int*>(arg) != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      if (buffers_.empty()) return Fail(EINVAL);
      if (streaming_) return 0;
      streaming_ = true;
      t0_ns_ = MonotonicNs();
      next_k_ = 0;
      return 0;
    }
    case VIDIOC_STREAMOFF: {
      if (*static_cast<int*>(arg) != V4L2_BUF_TYPE_VIDEO_CAPTURE) return Fail(EINVAL);
      streaming_ = false;
      // A stall that was reached is over after a restart (the camera recovered).
      if (options_.stall_at_sequence >= 0 && next_k_ >= options_.stall_at_sequence) options_.stall_at_sequence = -1;
      queued_.clear();
      done_.clear();
      for (auto& b : buffers_) b.state = Buffer::kUser;  // every buffer returns to the application
      return 0;
    }
    default:
      return Fail(ENOTTY);
  }
}

}  // namespace photorig::capture
