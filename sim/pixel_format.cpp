#include "sim/pixel_format.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/image_io.h"
#include "core/pixel_format.h"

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
        for (int i = 0; i < 65536; ++i)
          t[i] = static_cast<uint8_t>(std::lround(core::LinearToSrgb(i / 65535.0f) * 255.0f));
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

}  // namespace

std::vector<uint8_t> EncodeFrame(const core::ImageView<const float>& linear, PixelFormat format, Transfer transfer) {
  std::vector<uint8_t> out(std::size_t(linear.width()) * linear.height() * rigconfig::BytesPerPixel(format));
  EncodeFrameInto(linear, format, transfer, out.data());
  return out;
}

void EncodeFrameInto(const core::ImageView<const float>& linear, PixelFormat format, Transfer transfer,
                     uint8_t* bytes) {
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
          core::WriteY16(static_cast<uint16_t>(std::lround(v * 65535.0f)), o, x);
        }
        break;
      case PixelFormat::kRgb24:
        for (int x = 0; x < 3 * w; ++x) o[x] = Encode8(row[x], table);
        break;
      case PixelFormat::kYuyv: {
        PHOTORIG_CHECK_EQ(w % 2, 0);
        for (int x = 0; x < w; x += 2) {
          uint8_t rgb[6];
          for (int k = 0; k < 6; ++k) rgb[k] = Encode8(row[3 * x + k], table);
          core::EncodeYuyvPair(rgb, o + 2 * x);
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
        const uint16_t q = core::ReadY16(bytes, static_cast<int>(i));
        out[i] = transfer == Transfer::kSrgb
                     ? static_cast<uint16_t>(std::lround(core::SrgbToLinear(q / 65535.0f) * 65535.0f))
                     : q;
      }
      break;
    case PixelFormat::kRgb24:
      for (std::size_t i = 0; i < 3 * n; ++i) out[i] = decode8(bytes[i]);
      break;
    case PixelFormat::kYuyv: {
      PHOTORIG_CHECK_EQ(width % 2, 0);
      std::vector<uint8_t> rgb(3 * std::size_t(width));
      for (int y = 0; y < rows; ++y) {
        core::DecodeYuyvRow(bytes + 2 * std::size_t(width) * y, width, rgb.data());
        uint16_t* o = out + 3 * std::size_t(width) * y;
        for (std::size_t i = 0; i < rgb.size(); ++i) o[i] = decode8(rgb[i]);
      }
      break;
    }
  }
}

}  // namespace photorig::sim
