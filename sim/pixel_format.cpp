#include "sim/pixel_format.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/image_io.h"

namespace photorig::sim {

using rigconfig::PixelFormat;
using rigconfig::Transfer;

int FormatChannels(PixelFormat format) { return rigconfig::IsColour(format) ? 3 : 1; }

namespace {

uint8_t Encode8(float linear, Transfer transfer) {
  const float v = std::clamp(linear, 0.0f, 1.0f);
  const float e = transfer == Transfer::kSrgb ? core::LinearToSrgb(v) : v;
  return static_cast<uint8_t>(std::lround(e * 255.0f));
}

uint8_t Clamp8(double v) { return static_cast<uint8_t>(std::clamp<long>(std::lround(v), 0, 255)); }

}  // namespace

std::vector<uint8_t> EncodeFrame(const core::ImageView<const float>& linear, PixelFormat format, Transfer transfer) {
  const int w = linear.width(), h = linear.height();
  PHOTORIG_CHECK_EQ(linear.channels(), FormatChannels(format));
  std::vector<uint8_t> out(std::size_t(w) * h * rigconfig::BytesPerPixel(format));
  for (int y = 0; y < h; ++y) {
    const float* row = linear.row(y);
    uint8_t* o = out.data() + std::size_t(y) * w * rigconfig::BytesPerPixel(format);
    switch (format) {
      case PixelFormat::kGrey:
        for (int x = 0; x < w; ++x) o[x] = Encode8(row[x], transfer);
        break;
      case PixelFormat::kY16:
        for (int x = 0; x < w; ++x) {
          float v = std::clamp(row[x], 0.0f, 1.0f);
          if (transfer == Transfer::kSrgb) v = core::LinearToSrgb(v);
          const auto q = static_cast<uint16_t>(std::lround(v * 65535.0f));
          o[2 * x] = static_cast<uint8_t>(q & 0xff);
          o[2 * x + 1] = static_cast<uint8_t>(q >> 8);
        }
        break;
      case PixelFormat::kRgb24:
        for (int x = 0; x < 3 * w; ++x) o[x] = Encode8(row[x], transfer);
        break;
      case PixelFormat::kYuyv: {
        PHOTORIG_CHECK_EQ(w % 2, 0);
        for (int x = 0; x < w; x += 2) {
          double yy[2], cb = 0, cr = 0;
          for (int k = 0; k < 2; ++k) {
            const float* p = row + 3 * (x + k);
            const double r = Encode8(p[0], transfer), g = Encode8(p[1], transfer), b = Encode8(p[2], transfer);
            yy[k] = 0.299 * r + 0.587 * g + 0.114 * b;
            cb += 128 - 0.168736 * r - 0.331264 * g + 0.5 * b;
            cr += 128 + 0.5 * r - 0.418688 * g - 0.081312 * b;
          }
          o[2 * x] = Clamp8(yy[0]);
          o[2 * x + 1] = Clamp8(cb / 2);
          o[2 * x + 2] = Clamp8(yy[1]);
          o[2 * x + 3] = Clamp8(cr / 2);
        }
        break;
      }
    }
  }
  return out;
}

std::vector<uint16_t> DecodeFrame(const std::vector<uint8_t>& bytes, int width, int height, PixelFormat format,
                                  Transfer transfer) {
  const std::size_t n = std::size_t(width) * height;
  PHOTORIG_CHECK_EQ(bytes.size(), n * rigconfig::BytesPerPixel(format));
  const int channels = FormatChannels(format);
  std::vector<uint16_t> out(n * channels);
  const uint16_t* srgb = core::SrgbToLinearU16Table();
  auto decode8 = [&](double code) -> uint16_t {
    const int c = static_cast<int>(std::clamp<long>(std::lround(code), 0, 255));
    return transfer == Transfer::kSrgb ? srgb[c] : static_cast<uint16_t>(c * 257);
  };
  switch (format) {
    case PixelFormat::kGrey:
      for (std::size_t i = 0; i < n; ++i) out[i] = decode8(bytes[i]);
      break;
    case PixelFormat::kY16:
      for (std::size_t i = 0; i < n; ++i) {
        const uint16_t q = static_cast<uint16_t>(bytes[2 * i] | (bytes[2 * i + 1] << 8));
        out[i] = transfer == Transfer::kSrgb
                     ? static_cast<uint16_t>(std::lround(core::SrgbToLinear(q / 65535.0f) * 65535.0f))
                     : q;
      }
      break;
    case PixelFormat::kRgb24:
      for (std::size_t i = 0; i < 3 * n; ++i) out[i] = decode8(bytes[i]);
      break;
    case PixelFormat::kYuyv:
      for (std::size_t i = 0; i < n; i += 2) {
        const uint8_t* p = bytes.data() + 2 * i;
        const double cb = p[1] - 128.0, cr = p[3] - 128.0;
        for (int k = 0; k < 2; ++k) {
          const double yv = p[2 * k];
          uint16_t* o = out.data() + 3 * (i + k);
          o[0] = decode8(yv + 1.402 * cr);
          o[1] = decode8(yv - 0.344136 * cb - 0.714136 * cr);
          o[2] = decode8(yv + 1.772 * cb);
        }
      }
      break;
  }
  return out;
}

}  // namespace photorig::sim
