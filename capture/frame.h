#pragma once
// The camera seam: a FrameSource streams raw frames as the driver delivers them, each with
// its exposure-start timestamp (CLOCK_MONOTONIC) and driver sequence number. The V4L2
// backend (v4l2/) implements it over the V4l2Io seam; conversion to linear RGB is
// ConvertToLinear() (convert.h), done only for the frames a sequencer keeps.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace photorig::capture {

// V4L2 fourcc codes (linux/videodev2.h values, repeated so headers stay kernel-free).
constexpr uint32_t Fourcc(char a, char b, char c, char d) {
  return uint32_t(uint8_t(a)) | (uint32_t(uint8_t(b)) << 8) | (uint32_t(uint8_t(c)) << 16) |
         (uint32_t(uint8_t(d)) << 24);
}
inline constexpr uint32_t kFourccYuyv = Fourcc('Y', 'U', 'Y', 'V');
inline constexpr uint32_t kFourccMjpeg = Fourcc('M', 'J', 'P', 'G');
inline constexpr uint32_t kFourccGrey = Fourcc('G', 'R', 'E', 'Y');
inline constexpr uint32_t kFourccY16 = Fourcc('Y', '1', '6', ' ');
inline constexpr uint32_t kFourccRgb24 = Fourcc('R', 'G', 'B', '3');
inline constexpr uint32_t kFourccBayerRggb8 = Fourcc('R', 'G', 'G', 'B');
inline constexpr uint32_t kFourccBayerGrbg8 = Fourcc('G', 'R', 'B', 'G');
inline constexpr uint32_t kFourccBayerGbrg8 = Fourcc('G', 'B', 'R', 'G');
inline constexpr uint32_t kFourccBayerBggr8 = Fourcc('B', 'A', '8', '1');

// "YUYV", "MJPG", "GREY", "Y16 ", ... as the four characters.
std::string FourccText(uint32_t fourcc);
// Accepts the four characters and the rig's names ("Y16", "RGB24", "MJPEG").
std::optional<uint32_t> ParseFourcc(const std::string& text);
// Bytes per pixel of an uncompressed format (0 for MJPEG).
int FourccBytesPerPixel(uint32_t fourcc);

struct FrameFormat {
  uint32_t fourcc = kFourccYuyv;
  int width = 0;
  int height = 0;
  int bytes_per_line = 0;  // as the driver set it
  int image_size = 0;      // bytes of one full frame (upper bound for MJPEG)
};

struct RawFrame {
  FrameFormat format;
  std::vector<uint8_t> bytes;  // bytesused bytes as dequeued
  int64_t start_ns = 0;        // start of exposure, CLOCK_MONOTONIC ns
  int64_t timestamp_ns = 0;    // the driver's buffer timestamp as delivered
  int64_t sequence = 0;        // driver sequence number (gaps = dropped frames)
  bool error = false;          // V4L2_BUF_FLAG_ERROR: the data may be corrupt
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual void Start() = 0;
  // Waits at most `timeout` for the next frame and copies it into *frame (buffers are
  // requeued at once, so a slow consumer never starves the driver). Returns false on
  // timeout. Throws core::SystemError on device failure (ENODEV: unplugged).
  virtual bool Next(std::chrono::milliseconds timeout, RawFrame* frame) = 0;
  virtual void Stop() = 0;
  // Manual exposure, µs. Takes effect for frames exposed after the call returns (plus the
  // camera's own latency, which the sequencer's settle frames cover).
  virtual void SetExposure(double exposure_us) = 0;
  virtual double exposure_us() const = 0;
  virtual FrameFormat format() const = 0;
  virtual double fps() const = 0;
};

}  // namespace photorig::capture
