#include "capture/convert.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <vector>

#include "core/error.h"
#include "core/image_io.h"
#include "core/parallel.h"
#include "core/pixel_format.h"

namespace photorig::capture {
namespace {

const std::array<float, 256>& SrgbTable() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = core::SrgbToLinear(i / 255.0f);
    return t;
  }();
  return table;
}
const std::array<float, 256>& LinearTable() {
  static const std::array<float, 256> table = [] {
    std::array<float, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = i / 255.0f;
    return t;
  }();
  return table;
}

void Short(const RawFrame& f, std::size_t need) {
  core::ThrowErrno("frame " + std::to_string(f.sequence) + " (" + FourccText(f.format.fourcc) + ") has " +
                       std::to_string(f.bytes.size()) + " bytes, expected " + std::to_string(need),
                   EBADMSG);
}

// fn(y0, y1) over the two halves of `rows`, on two workers (core/parallel.h): a frame's
// conversion uses at most two cores, beside the writer's encode threads, and its workers
// inherit the conversion stage's nice value.
template <typename Fn>
void RowHalves(int rows, const Fn& fn) {
  core::ParallelForRange(rows, 2, fn, (rows + 1) / 2);
}

// 8-bit interleaved Mat (rows contiguous) → float image through a table.
void FromU8(const cv::Mat& m, const std::array<float, 256>& table, core::Image* out) {
  const int c = m.channels();
  for (int y = 0; y < m.rows; ++y) {
    const uint8_t* src = m.ptr<uint8_t>(y);
    float* dst = out->data() + std::size_t(y) * m.cols * c;
    for (int i = 0; i < m.cols * c; ++i) dst[i] = table[src[i]];
  }
}

// BT.601 full range Y'CbCr 4:2:2 → 8-bit R'G'B' codes by core/pixel_format.h, the
// arithmetic the simulator encodes with, so replayed frames decode to the simulated values.
void YuyvFullRange(const uint8_t* data, int stride, int w, int h, cv::Mat* rgb) {
  rgb->create(h, w, CV_8UC3);
  RowHalves(h, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) core::DecodeYuyvRow(data + std::size_t(y) * stride, w, rgb->ptr<uint8_t>(y));
  });
}

void YuyvToRgb8(const RawFrame& frame, int stride, const ConvertOptions& options, cv::Mat* rgb) {
  uint8_t* data = const_cast<uint8_t*>(frame.bytes.data());  // cv::Mat wants non-const; never written
  if (options.yuv_full_range) {
    YuyvFullRange(data, stride, frame.format.width, frame.format.height, rgb);
  } else {
    cv::cvtColor(cv::Mat(frame.format.height, frame.format.width, CV_8UC2, data, stride), *rgb, cv::COLOR_YUV2RGB_YUYV);
  }
}

// sum[i] += table[src[i]] over a contiguous 8-bit Mat, rows split across threads.
void AddU8(const cv::Mat& m, const std::array<float, 256>& table, core::Image* sum) {
  const int row_elems = m.cols * m.channels();
  RowHalves(m.rows, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y) {
      const uint8_t* src = m.ptr<uint8_t>(y);
      float* dst = sum->data() + std::size_t(y) * row_elems;
      for (int i = 0; i < row_elems; ++i) dst[i] += table[src[i]];
    }
  });
}

}  // namespace

void AccumulateLinear(const RawFrame& frame, const ConvertOptions& options, core::Image* sum, core::Image* scratch) {
  const int w = frame.format.width, h = frame.format.height;
  const int channels = ChannelsOf(frame.format.fourcc);
  if (sum->empty()) *sum = core::Image(w, h, channels);
  PHOTORIG_CHECK(sum->width() == w && sum->height() == h && sum->channels() == channels);
  const auto& table8 = options.srgb_8bit ? SrgbTable() : LinearTable();
  const int stride =
      frame.format.bytes_per_line > 0 ? frame.format.bytes_per_line : w * FourccBytesPerPixel(frame.format.fourcc);
  uint8_t* data = const_cast<uint8_t*>(frame.bytes.data());  // cv::Mat wants non-const; never written
  const bool fast =
      frame.format.fourcc == kFourccYuyv || frame.format.fourcc == kFourccRgb24 || frame.format.fourcc == kFourccGrey;
  if (fast) {
    const int bpp = FourccBytesPerPixel(frame.format.fourcc);
    if (frame.bytes.size() < std::size_t(stride) * (h - 1) + std::size_t(w) * bpp)
      Short(frame, std::size_t(stride) * h);
    if (frame.format.fourcc == kFourccYuyv && options.yuv_full_range) {
      // Row by row through a small buffer: the 8-bit RGB never makes a round trip to memory.
      RowHalves(h, [&](int y0, int y1) {
        std::vector<uint8_t> rgb(3 * std::size_t(w));
        for (int y = y0; y < y1; ++y) {
          core::DecodeYuyvRow(data + std::size_t(y) * stride, w, rgb.data());
          float* dst = sum->data() + std::size_t(y) * w * 3;
          for (std::size_t i = 0; i < rgb.size(); ++i) dst[i] += table8[rgb[i]];
        }
      });
    } else if (frame.format.fourcc == kFourccYuyv) {
      thread_local cv::Mat rgb;
      YuyvToRgb8(frame, stride, options, &rgb);
      AddU8(rgb, table8, sum);
    } else {
      cv::Mat m(h, w, frame.format.fourcc == kFourccRgb24 ? CV_8UC3 : CV_8UC1, data, stride);
      AddU8(m.isContinuous() ? m : m.clone(), table8, sum);
    }
    return;
  }
  ConvertToLinear(frame, options, scratch);
  for (std::size_t i = 0; i < sum->size(); ++i) sum->data()[i] += scratch->data()[i];
}

std::string FourccText(uint32_t fourcc) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) s[i] = static_cast<char>((fourcc >> (8 * i)) & 0xff);
  return s;
}

std::optional<uint32_t> ParseFourcc(const std::string& text) {
  if (text == "YUYV") return kFourccYuyv;
  if (text == "MJPG" || text == "MJPEG") return kFourccMjpeg;
  if (text == "GREY") return kFourccGrey;
  if (text == "Y16" || text == "Y16 ") return kFourccY16;
  if (text == "RGB3" || text == "RGB24") return kFourccRgb24;
  if (text == "RGGB") return kFourccBayerRggb8;
  if (text == "GRBG") return kFourccBayerGrbg8;
  if (text == "GBRG") return kFourccBayerGbrg8;
  if (text == "BA81") return kFourccBayerBggr8;
  return std::nullopt;
}

int FourccBytesPerPixel(uint32_t fourcc) {
  switch (fourcc) {
    case kFourccYuyv:
    case kFourccY16:
      return 2;
    case kFourccRgb24:
      return 3;
    case kFourccGrey:
    case kFourccBayerRggb8:
    case kFourccBayerGrbg8:
    case kFourccBayerGbrg8:
    case kFourccBayerBggr8:
      return 1;
    default:
      return 0;
  }
}

int ChannelsOf(uint32_t fourcc) { return (fourcc == kFourccGrey || fourcc == kFourccY16) ? 1 : 3; }

void ConvertToLinear(const RawFrame& frame, const ConvertOptions& options, core::Image* out) {
  const int w = frame.format.width, h = frame.format.height;
  const int channels = ChannelsOf(frame.format.fourcc);
  if (out->width() != w || out->height() != h || out->channels() != channels) *out = core::Image(w, h, channels);
  const auto& table8 = options.srgb_8bit ? SrgbTable() : LinearTable();
  const int bpp = FourccBytesPerPixel(frame.format.fourcc);
  const int stride = frame.format.bytes_per_line > 0 ? frame.format.bytes_per_line : w * bpp;
  if (frame.format.fourcc != kFourccMjpeg &&
      frame.bytes.size() < std::size_t(stride) * (h - 1) + std::size_t(w) * bpp) {
    Short(frame, std::size_t(stride) * h);
  }
  uint8_t* data = const_cast<uint8_t*>(frame.bytes.data());  // cv::Mat wants non-const; never written
  switch (frame.format.fourcc) {
    case kFourccYuyv: {
      cv::Mat rgb;
      YuyvToRgb8(frame, stride, options, &rgb);
      FromU8(rgb, table8, out);
      break;
    }
    case kFourccRgb24: {
      cv::Mat rgb(h, w, CV_8UC3, data, stride);
      FromU8(rgb.isContinuous() ? rgb : rgb.clone(), table8, out);
      break;
    }
    case kFourccGrey: {
      cv::Mat g(h, w, CV_8UC1, data, stride);
      FromU8(g.isContinuous() ? g : g.clone(), table8, out);
      break;
    }
    case kFourccY16: {
      for (int y = 0; y < h; ++y) {
        const uint8_t* src = data + std::size_t(y) * stride;
        float* dst = out->data() + std::size_t(y) * w;
        for (int x = 0; x < w; ++x) dst[x] = core::ReadY16(src, x) * (1.0f / 65535.0f);
      }
      break;
    }
    case kFourccMjpeg: {
      cv::Mat buf(1, static_cast<int>(frame.bytes.size()), CV_8UC1, data);
      cv::Mat bgr = cv::imdecode(buf, cv::IMREAD_COLOR);
      if (bgr.empty() || bgr.cols != w || bgr.rows != h) {
        core::ThrowErrno("frame " + std::to_string(frame.sequence) + ": MJPEG data does not decode to " +
                             std::to_string(w) + "x" + std::to_string(h),
                         EBADMSG);
      }
      cv::Mat rgb;
      cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
      FromU8(rgb, table8, out);
      break;
    }
    case kFourccBayerRggb8:
    case kFourccBayerGrbg8:
    case kFourccBayerGbrg8:
    case kFourccBayerBggr8: {
      // OpenCV names Bayer patterns by the second row's first two pixels; for an RGGB
      // sensor that is COLOR_BayerBG2RGB.
      int code = cv::COLOR_BayerBG2RGB;
      if (frame.format.fourcc == kFourccBayerGrbg8) code = cv::COLOR_BayerGB2RGB;
      if (frame.format.fourcc == kFourccBayerGbrg8) code = cv::COLOR_BayerGR2RGB;
      if (frame.format.fourcc == kFourccBayerBggr8) code = cv::COLOR_BayerRG2RGB;
      cv::Mat raw(h, w, CV_8UC1, data, stride), rgb;
      cv::cvtColor(raw, rgb, code);
      FromU8(rgb, LinearTable(), out);  // raw sensor data is linear
      break;
    }
    default:
      core::ThrowErrno("unsupported pixel format " + FourccText(frame.format.fourcc), EINVAL);
  }
}

}  // namespace photorig::capture
