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

// Linear [0, 1] → 8-bit code through a 16-bit table (the sRGB curve's pow() per sample would
// dominate a frame's cost). Index = round(linear × 65535).
const uint8_t* EncodeTable(Transfer transfer) {
  static const std::vector<uint8_t> tables[2] = {
      [] {
        std::vector<uint8_t> t(65536);
        for (int i = 0; i < 65536; ++i) t[i] = static_cast<uint8_t>(std::lround(core::LinearToSrgb(i / 65535.0f) * 255.0f));
        return t;
      }(),
      [] {
        std::vector<uint8_t> t(65536);
        for (int i = 0; i < 65536; ++i) t[i] = static_cast<uint8_t>(std::lround(i / 65535.0f * 255.0f));
        return t;
      }()};
  return tables[transfer == Transfer::kSrgb ? 0 : 1].data();
}

inline uint8_t Encode8(float linear, const uint8_t* table) {
  return table[static_cast<int>(std::clamp(linear, 0.0f, 1.0f) * 65535.0f + 0.5f)];
}

uint8_t Clamp8(double v) { return static_cast<uint8_t>(std::clamp<long>(std::lround(v), 0, 255)); }

}  // namespace

std::vector<uint8_t> EncodeFrame(const core::ImageView<const float>& linear, PixelFormat format, Transfer transfer) {
  std::vector<uint8_t> out(std::size_t(linear.width()) * linear.height() * rigconfig::BytesPerPixel(format));
  EncodeFrameInto(linear, format, transfer, out.data());
  return out;
}

void EncodeFrameInto(const core::ImageView<const float>& linear, PixelFormat format, Transfer transfer, uint8_t* bytes) {
  const int w = linear.width(), h = linear.height();
  PHOTORIG_CHECK_EQ(linear.channels(), FormatChannels(format));
  const uint8_t* table = EncodeTable(transfer);
  for (int y = 0; y < h; ++y) {
    const float* row = linear.row(y);
    uint8_t* o = bytes + std::size_t(y) * w * rigconfig::BytesPerPixel(format);
    switch (format) {
      case PixelFormat::kGrey:
        for (int x = 0; x < w; ++x) o[x] = Encode8(row[x], table);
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
        for (int x = 0; x < 3 * w; ++x) o[x] = Encode8(row[x], table);
        break;
      case PixelFormat::kYuyv: {
        PHOTORIG_CHECK_EQ(w % 2, 0);
        for (int x = 0; x < w; x += 2) {
          double yy[2], cb = 0, cr = 0;
          for (int k = 0; k < 2; ++k) {
            const float* p = row + 3 * (x + k);
            const double r = Encode8(p[0], table), g = Encode8(p[1], table), b = Encode8(p[2], table);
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
}

std::vector<uint16_t> DecodeFrame(const std::vector<uint8_t>& bytes, int width, int height, PixelFormat format,
                                  Transfer transfer) {
  PHOTORIG_CHECK_EQ(bytes.size(), std::size_t(width) * height * rigconfig::BytesPerPixel(format));
  std::vector<uint16_t> out(std::size_t(width) * height * FormatChannels(format));
  DecodeRowsInto(bytes.data(), width, height, format, transfer, out.data());
  return out;
}

void DecodeRowsInto(const uint8_t* bytes, int width, int rows, PixelFormat format, Transfer transfer, uint16_t* out) {
  const std::size_t n = std::size_t(width) * rows;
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
      PHOTORIG_CHECK_EQ(width % 2, 0);
      for (std::size_t i = 0; i < n; i += 2) {
        const uint8_t* p = bytes + 2 * i;
        const double cb = p[1] - 128.0, cr = p[3] - 128.0;
        for (int k = 0; k < 2; ++k) {
          const double yv = p[2 * k];
          uint16_t* o = out + 3 * (i + k);
          o[0] = decode8(yv + 1.402 * cr);
          o[1] = decode8(yv - 0.344136 * cb - 0.714136 * cr);
          o[2] = decode8(yv + 1.772 * cb);
        }
      }
      break;
  }
}

}  // namespace photorig::sim
