// The fake V4L2 device follows the kernel's rules, and the real V4L2 backend runs on it:
// formats, controls, buffers, streaming, EINTR/EAGAIN/ENODEV, drops, stalls, conversions.
#include <gtest/gtest.h>
#include <linux/videodev2.h>
#include <sys/mman.h>

#include <cerrno>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "capture/convert.h"
#include "capture/v4l2/fake_v4l2_device.h"
#include "capture/v4l2/v4l2_camera.h"
#include "core/error.h"
#include "core/pixel_format.h"
#include "tests/capture/capture_test_util.h"

namespace photorig::capture {
namespace {

FakeV4l2Options SmallFake(double fps = 500) {
  FakeV4l2Options o;
  o.formats = {{kFourccYuyv, 32, 24}, {kFourccGrey, 32, 24}};
  o.fps = fps;
  return o;
}

// Fills each frame with its sequence number (mod 256) so tests can see what was served.
std::size_t FillSeq(const FakeFrameRequest& r, uint8_t* dst, std::size_t cap) {
  const std::size_t n = std::min<std::size_t>(cap, std::size_t(r.format.bytes_per_line) * r.format.height);
  std::memset(dst, static_cast<int>(r.sequence % 256), n);
  return n;
}

V4l2CameraOptions SmallCamera() {
  V4l2CameraOptions o;
  o.width = 32;
  o.height = 24;
  o.fps = 500;
  o.exposure_us = 1000;
  return o;
}

TEST(FakeV4l2, EnforcesTheIoctlStateMachine) {
  FakeV4l2Device dev(SmallFake(), FillSeq);
  EXPECT_EQ(dev.Open("/dev/video9", O_RDWR), -1);
  EXPECT_EQ(errno, ENOENT);
  const int fd = dev.Open("/dev/video0", O_RDWR);
  ASSERT_GE(fd, 0);
  EXPECT_EQ(dev.Open("/dev/video0", O_RDWR), -1);
  EXPECT_EQ(errno, EBUSY);
  EXPECT_EQ(dev.Ioctl(fd + 1, VIDIOC_QUERYCAP, nullptr), -1);
  EXPECT_EQ(errno, EBADF);

  v4l2_buffer buf{};
  buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  buf.memory = V4L2_MEMORY_MMAP;
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_QBUF, &buf), -1) << "QBUF before REQBUFS must fail";
  EXPECT_EQ(errno, EINVAL);
  int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_STREAMON, &type), -1) << "STREAMON without buffers must fail";
  EXPECT_EQ(errno, EINVAL);
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_DQBUF, &buf), -1);
  EXPECT_EQ(errno, EINVAL);
  EXPECT_EQ(dev.Ioctl(fd, 0xdeadbeef, &buf), -1);
  EXPECT_EQ(errno, ENOTTY);

  v4l2_format fmt{};
  fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  fmt.fmt.pix.pixelformat = kFourccMjpeg;
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_S_FMT, &fmt), -1) << "a format not offered must fail";
  EXPECT_EQ(errno, EINVAL);
  fmt.fmt.pix.pixelformat = kFourccGrey;
  fmt.fmt.pix.width = 1000;
  ASSERT_EQ(dev.Ioctl(fd, VIDIOC_S_FMT, &fmt), 0);
  EXPECT_EQ(fmt.fmt.pix.width, 32u) << "the driver adjusts the size";

  v4l2_control c{V4L2_CID_EXPOSURE_ABSOLUTE, 10};
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_S_CTRL, &c), -1) << "manual exposure while auto exposure is on";
  EXPECT_EQ(errno, EACCES);
  c = {V4L2_CID_HUE, 1};
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_S_CTRL, &c), -1);
  EXPECT_EQ(errno, EINVAL);

  v4l2_requestbuffers req{};
  req.count = 2;
  req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
  req.memory = V4L2_MEMORY_USERPTR;
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_REQBUFS, &req), -1);
  req.memory = V4L2_MEMORY_MMAP;
  ASSERT_EQ(dev.Ioctl(fd, VIDIOC_REQBUFS, &req), 0);
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_S_FMT, &fmt), -1) << "S_FMT with buffers allocated";
  EXPECT_EQ(errno, EBUSY);
  buf.index = 0;
  ASSERT_EQ(dev.Ioctl(fd, VIDIOC_QUERYBUF, &buf), 0);
  EXPECT_EQ(dev.Mmap(buf.length, PROT_READ, MAP_SHARED, fd, buf.m.offset + 1), MAP_FAILED);
  void* p = dev.Mmap(buf.length, PROT_READ, MAP_SHARED, fd, buf.m.offset);
  ASSERT_NE(p, MAP_FAILED);
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_REQBUFS, &req), -1) << "REQBUFS while buffers are mapped";
  EXPECT_EQ(errno, EBUSY);
  buf.index = 5;
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_QBUF, &buf), -1);
  buf.index = 0;
  ASSERT_EQ(dev.Ioctl(fd, VIDIOC_QBUF, &buf), 0);
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_QBUF, &buf), -1) << "a buffer queued twice";
  EXPECT_EQ(errno, EINVAL);
  ASSERT_EQ(dev.Ioctl(fd, VIDIOC_STREAMON, &type), 0);
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_DQBUF, &buf), -1) << "nothing ready yet";
  EXPECT_EQ(errno, EAGAIN);
  pollfd pfd{fd, POLLIN, 0};
  ASSERT_EQ(dev.Poll(&pfd, 1, 1000), 1);
  ASSERT_EQ(dev.Ioctl(fd, VIDIOC_DQBUF, &buf), 0);
  EXPECT_EQ(buf.sequence, 0u);
  EXPECT_TRUE(buf.flags & V4L2_BUF_FLAG_TSTAMP_SRC_SOE);
  EXPECT_EQ(static_cast<uint8_t*>(p)[0], 0);
  dev.Unplug();
  EXPECT_EQ(dev.Ioctl(fd, VIDIOC_QBUF, &buf), -1);
  EXPECT_EQ(errno, ENODEV);
  ASSERT_EQ(dev.Poll(&pfd, 1, 100), 1);
  EXPECT_TRUE(pfd.revents & POLLERR);
  EXPECT_EQ(dev.Close(fd), 0);
}

TEST(V4l2Camera, StreamsFramesInOrderWithTimestamps) {
  auto dev = std::make_shared<FakeV4l2Device>(SmallFake(), FillSeq);
  V4l2Camera cam(SmallCamera(), dev);
  EXPECT_EQ(cam.info().driver, "photorig-fake");
  EXPECT_EQ(cam.format().width, 32);
  EXPECT_EQ(cam.format().bytes_per_line, 64);
  EXPECT_DOUBLE_EQ(dev->exposure_us(), 1000.0) << "manual exposure set through the control";
  cam.Start();
  RawFrame f;
  int64_t last_seq = -1, last_ts = 0;
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE(cam.Next(std::chrono::milliseconds(1000), &f));
    EXPECT_GT(f.sequence, last_seq);
    if (last_seq >= 0) {
      const double dt_ms = (f.timestamp_ns - last_ts) / 1e6;
      EXPECT_NEAR(dt_ms * (1.0 / (f.sequence - last_seq)), 2.0, 0.01) << "500 fps";
    }
    EXPECT_EQ(f.bytes.size(), 32u * 24 * 2);
    EXPECT_EQ(f.bytes[0], f.sequence % 256) << "the frame is the one the device filled";
    EXPECT_EQ(f.start_ns, f.timestamp_ns) << "SOE timestamps are the exposure start";
    last_seq = f.sequence;
    last_ts = f.timestamp_ns;
  }
  cam.Stop();
}

TEST(V4l2Camera, RefusesAFormatNotOffered) {
  auto dev = std::make_shared<FakeV4l2Device>(SmallFake(), FillSeq);
  V4l2CameraOptions o = SmallCamera();
  o.fourcc = kFourccY16;
  try {
    V4l2Camera cam(o, dev);
    FAIL() << "Y16 is not offered";
  } catch (const core::SystemError& e) {
    EXPECT_EQ(e.code(), EINVAL);
    EXPECT_NE(std::string(e.what()).find("YUYV"), std::string::npos) << "names what is offered: " << e.what();
  }
  // The device was closed on failure: a second camera can open it.
  EXPECT_NO_THROW(V4l2Camera(SmallCamera(), dev));
}

TEST(V4l2Camera, UnplugIsENODEVWithAClearMessage) {
  FakeV4l2Options fo = SmallFake();
  fo.unplug_at_sequence = 5;
  V4l2Camera cam(SmallCamera(), std::make_shared<FakeV4l2Device>(fo, FillSeq));
  cam.Start();
  RawFrame f;
  int got = 0;
  try {
    for (int i = 0; i < 100; ++i) {
      if (cam.Next(std::chrono::milliseconds(500), &f)) ++got;
    }
    FAIL() << "no error after unplug";
  } catch (const core::SystemError& e) {
    EXPECT_EQ(e.code(), ENODEV);
    EXPECT_NE(std::string(e.what()).find("unplugged"), std::string::npos) << e.what();
  }
  // Frames 0..4 precede the unplug. Like the kernel, the fake drops a frame when no buffer is
  // queued, so a consumer slowed by a loaded machine may see fewer — never more, never none.
  EXPECT_LE(got, 5);
  EXPECT_GE(got, 1);
}

TEST(V4l2Camera, StallTimesOutAndDropsShowAsGaps) {
  FakeV4l2Options fo = SmallFake();
  fo.stall_at_sequence = 3;
  fo.stall_ms = 300;
  fo.drop_sequences = {6, 7};
  auto dev = std::make_shared<FakeV4l2Device>(fo, FillSeq);
  V4l2Camera cam(SmallCamera(), dev);
  cam.Start();
  RawFrame f;
  std::vector<int64_t> seqs;
  int timeouts = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (seqs.size() < 8 && std::chrono::steady_clock::now() < deadline) {
    if (cam.Next(std::chrono::milliseconds(50), &f)) {
      seqs.push_back(f.sequence);
    } else {
      ++timeouts;
    }
  }
  EXPECT_GE(timeouts, 3) << "a 300 ms stall must time out 50 ms waits";
  ASSERT_EQ(seqs.size(), 8u);
  EXPECT_EQ(seqs, (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 8, 9}));
  EXPECT_EQ(dev->stats().dropped_injected, 2);
}

TEST(V4l2Camera, SlowConsumerLosesFramesAsTheKernelDoes) {
  auto dev = std::make_shared<FakeV4l2Device>(SmallFake(), FillSeq);
  V4l2CameraOptions o = SmallCamera();
  o.buffer_count = 2;
  V4l2Camera cam(o, dev);
  cam.Start();
  std::this_thread::sleep_for(std::chrono::milliseconds(40));  // 20 frame periods, 2 buffers
  RawFrame a, b, c;
  ASSERT_TRUE(cam.Next(std::chrono::milliseconds(500), &a));
  ASSERT_TRUE(cam.Next(std::chrono::milliseconds(500), &b));
  ASSERT_TRUE(cam.Next(std::chrono::milliseconds(500), &c));
  EXPECT_EQ(a.sequence, 0);
  EXPECT_EQ(b.sequence, 1);
  EXPECT_GT(c.sequence, 10) << "frames due while no buffer was queued are lost";
  EXPECT_GT(dev->stats().dropped_no_buffer, 10);
}

// EINTR on every other call: the backend retries.
class InterruptingIo : public V4l2Io {
 public:
  explicit InterruptingIo(std::shared_ptr<V4l2Io> inner) : inner_(std::move(inner)) {}
  int Open(const std::string& p, int f) override { return inner_->Open(p, f); }
  int Close(int fd) override { return inner_->Close(fd); }
  int Ioctl(int fd, unsigned long r, void* a) override {
    if (++n_ % 2 == 0) {
      errno = EINTR;
      return -1;
    }
    return inner_->Ioctl(fd, r, a);
  }
  void* Mmap(std::size_t l, int p, int f, int fd, off_t o) override { return inner_->Mmap(l, p, f, fd, o); }
  int Munmap(void* a, std::size_t l) override { return inner_->Munmap(a, l); }
  int Poll(pollfd* fds, nfds_t c, int t) override {
    if (++n_ % 2 == 0) {
      errno = EINTR;
      return -1;
    }
    return inner_->Poll(fds, c, t);
  }
  int n_ = 0;

 private:
  std::shared_ptr<V4l2Io> inner_;
};

TEST(V4l2Camera, RetriesEINTR) {
  auto io = std::make_shared<InterruptingIo>(std::make_shared<FakeV4l2Device>(SmallFake(), FillSeq));
  V4l2Camera cam(SmallCamera(), io);
  cam.Start();
  RawFrame f;
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(cam.Next(std::chrono::milliseconds(500), &f));
  EXPECT_GT(io->n_, 20);
}

RawFrame Frame(uint32_t fourcc, int w, int h, std::vector<uint8_t> bytes) {
  RawFrame f;
  f.format.fourcc = fourcc;
  f.format.width = w;
  f.format.height = h;
  f.format.bytes_per_line = w * FourccBytesPerPixel(fourcc);
  f.bytes = std::move(bytes);
  return f;
}

TEST(Convert, FormatsToLinear) {
  core::Image out;
  // YUYV grey (neutral chroma) → equal RGB = sRGB-decoded luma.
  ConvertToLinear(Frame(kFourccYuyv, 2, 1, {128, 128, 128, 128}), {}, &out);
  ASSERT_EQ(out.channels(), 3);
  EXPECT_NEAR(out.at(0, 0, 0), core::SrgbToLinear(128 / 255.0f), 0.01);
  EXPECT_NEAR(out.at(1, 0, 2), out.at(1, 0, 0), 1e-6);
  // GREY, sRGB and linear.
  ConvertToLinear(Frame(kFourccGrey, 2, 1, {0, 255}), {}, &out);
  EXPECT_EQ(out.channels(), 1);
  EXPECT_FLOAT_EQ(out.at(1, 0), 1.0f);
  ConvertToLinear(Frame(kFourccGrey, 2, 1, {51, 0}), {false}, &out);
  EXPECT_NEAR(out.at(0, 0), 0.2f, 1e-6);
  // Y16 little-endian, linear.
  ConvertToLinear(Frame(kFourccY16, 1, 1, {0xff, 0x7f}), {}, &out);
  EXPECT_NEAR(out.at(0, 0), 0x7fff / 65535.0, 1e-6);
  // RGB24 keeps channel order.
  ConvertToLinear(Frame(kFourccRgb24, 1, 1, {255, 0, 0}), {}, &out);
  EXPECT_FLOAT_EQ(out.at(0, 0, 0), 1.0f);
  EXPECT_FLOAT_EQ(out.at(0, 0, 2), 0.0f);
  // Raw Bayer RGGB: a red-only mosaic demosaics to red (linear).
  std::vector<uint8_t> bayer(8 * 8, 0);
  for (int y = 0; y < 8; y += 2)
    for (int x = 0; x < 8; x += 2) bayer[y * 8 + x] = 200;
  ConvertToLinear(Frame(kFourccBayerRggb8, 8, 8, bayer), {}, &out);
  EXPECT_NEAR(out.at(4, 4, 0), 200 / 255.0, 0.02);
  EXPECT_NEAR(out.at(4, 4, 1), 0.0, 0.02);
  EXPECT_NEAR(out.at(4, 4, 2), 0.0, 0.02);
  // A short frame is an error, not a crash.
  EXPECT_THROW(ConvertToLinear(Frame(kFourccYuyv, 4, 4, {1, 2, 3}), {}, &out), core::SystemError);
}

TEST(Convert, AccumulateMatchesConvert) {
  std::mt19937 rng(3);
  for (uint32_t fourcc : {kFourccYuyv, kFourccRgb24, kFourccGrey, kFourccY16}) {
    std::vector<uint8_t> bytes(std::size_t(16) * 8 * FourccBytesPerPixel(fourcc));
    for (auto& b : bytes) b = static_cast<uint8_t>(rng());
    const RawFrame f = Frame(fourcc, 16, 8, bytes);
    core::Image one, sum, scratch;
    ConvertToLinear(f, {}, &one);
    AccumulateLinear(f, {}, &sum, &scratch);
    AccumulateLinear(f, {}, &sum, &scratch);
    ASSERT_EQ(sum.size(), one.size()) << FourccText(fourcc);
    for (std::size_t i = 0; i < one.size(); ++i)
      ASSERT_NEAR(sum.data()[i], 2 * one.data()[i], 1e-6) << FourccText(fourcc);
  }
}

// core/pixel_format.h is the one YUYV definition (simulator encode, capture decode): every
// Y'CbCr triple decodes within one code of the BT.601 full-range formula, and a neutral
// grey pair survives encode → decode exactly.
TEST(Convert, SharedYuyvDefinition) {
  int worst = 0;
  std::vector<uint8_t> row(4 * 128), rgb(6 * 128);
  for (int cb = 0; cb < 256; ++cb) {
    for (int cr = 0; cr < 256; ++cr) {
      for (int y = 0; y < 256; y += 2) {
        uint8_t* p = row.data() + 2 * y;
        p[0] = static_cast<uint8_t>(y);
        p[1] = static_cast<uint8_t>(cb);
        p[2] = static_cast<uint8_t>(y + 1);
        p[3] = static_cast<uint8_t>(cr);
      }
      core::DecodeYuyvRow(row.data(), 256, rgb.data());
      for (int y = 0; y < 256; ++y) {
        const double want[3] = {y + 1.402 * (cr - 128.0), y - 0.344136 * (cb - 128.0) - 0.714136 * (cr - 128.0),
                                y + 1.772 * (cb - 128.0)};
        for (int c = 0; c < 3; ++c) {
          const int w = static_cast<int>(std::clamp<long>(std::lround(want[c]), 0, 255));
          worst = std::max(worst, std::abs(int(rgb[3 * y + c]) - w));
        }
      }
    }
  }
  EXPECT_LE(worst, 1);
  for (int g = 0; g < 256; ++g) {
    const uint8_t in[6] = {uint8_t(g), uint8_t(g), uint8_t(g), uint8_t(g), uint8_t(g), uint8_t(g)};
    uint8_t yuyv[4], out[6];
    core::EncodeYuyvPair(in, yuyv);
    core::DecodeYuyvRow(yuyv, 2, out);
    for (int k = 0; k < 6; ++k) ASSERT_EQ(out[k], g) << "grey " << g;
  }
  uint8_t y16[4] = {};
  core::WriteY16(0xBEEF, y16, 1);
  EXPECT_EQ(y16[2], 0xEF);
  EXPECT_EQ(core::ReadY16(y16, 1), 0xBEEF);
}

TEST(Convert, Mjpeg) {
  cv::Mat bgr(16, 16, CV_8UC3, cv::Scalar(0, 0, 255));  // pure red
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", bgr, jpeg, {cv::IMWRITE_JPEG_QUALITY, 100}));
  RawFrame f = Frame(kFourccMjpeg, 16, 16, jpeg);
  core::Image out;
  ConvertToLinear(f, {}, &out);
  EXPECT_GT(out.at(8, 8, 0), 0.9f);
  EXPECT_LT(out.at(8, 8, 2), 0.05f);
  f.bytes.resize(10);
  EXPECT_THROW(ConvertToLinear(f, {}, &out), core::SystemError);
}

}  // namespace
}  // namespace photorig::capture
