#include "core/exif.h"

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/fs.h"

namespace photorig::core {
namespace {

struct Tiff {
  const uint8_t* p = nullptr;
  std::size_t n = 0;
  bool little = true;
  bool Ok(std::size_t off, std::size_t len) const { return off <= n && len <= n - off; }
  uint32_t U16(std::size_t off) const {
    return little ? uint32_t(p[off]) | uint32_t(p[off + 1]) << 8 : uint32_t(p[off]) << 8 | uint32_t(p[off + 1]);
  }
  uint32_t U32(std::size_t off) const { return little ? U16(off) | U16(off + 2) << 16 : U16(off) << 16 | U16(off + 2); }
};

// Value of a SHORT, LONG or RATIONAL entry at `entry` (12-byte IFD entry); 0 when unreadable.
double EntryValue(const Tiff& t, std::size_t entry) {
  const uint32_t type = t.U16(entry + 2);
  if (type == 3) return t.U16(entry + 8);
  if (type == 4) return t.U32(entry + 8);
  if (type == 5 || type == 10) {
    const uint32_t off = t.U32(entry + 8);
    if (!t.Ok(off, 8)) return 0;
    const double num = type == 5 ? double(t.U32(off)) : double(int32_t(t.U32(off)));
    const double den = type == 5 ? double(t.U32(off + 4)) : double(int32_t(t.U32(off + 4)));
    return den != 0 ? num / den : 0;
  }
  return 0;
}

void ReadIfd(const Tiff& t, uint32_t off, ExifFocal* f, uint32_t* exif_ifd, int depth) {
  if (depth > 2 || !t.Ok(off, 2)) return;
  const uint32_t count = t.U16(off);
  for (uint32_t i = 0; i < count; ++i) {
    const std::size_t e = off + 2 + 12 * std::size_t(i);
    if (!t.Ok(e, 12)) return;
    const uint32_t tag = t.U16(e);
    switch (tag) {
      case 0x8769:
        if (exif_ifd) *exif_ifd = t.U32(e + 8);
        break;
      case 0x920A:
        f->focal_mm = EntryValue(t, e);
        break;
      case 0xA405:
        f->focal_35mm = EntryValue(t, e);
        break;
      case 0xA20E:
        f->focal_plane_x_res = EntryValue(t, e);
        break;
      case 0xA210:
        f->focal_plane_unit = static_cast<int>(EntryValue(t, e));
        break;
      case 0xA002:
        f->pixel_x_dimension = static_cast<int>(EntryValue(t, e));
        break;
      default:
        break;
    }
  }
}

void Put16(std::string* s, uint32_t v) {
  s->push_back(char(v >> 8));
  s->push_back(char(v & 0xff));
}
void Put32(std::string* s, uint32_t v) {
  Put16(s, v >> 16);
  Put16(s, v & 0xffff);
}

}  // namespace

double ExifFocal::FocalPixels(int width) const {
  if (focal_mm > 0 && focal_plane_x_res > 0) {
    const double unit_mm = focal_plane_unit == 3 ? 10.0 : focal_plane_unit == 4 ? 1.0 : 25.4;
    double px_per_mm = focal_plane_x_res / unit_mm;
    // The resolution refers to the sensor's full width; a resized image scales it.
    if (pixel_x_dimension > 0 && width > 0 && pixel_x_dimension != width)
      px_per_mm *= double(width) / pixel_x_dimension;
    return focal_mm * px_per_mm;
  }
  if (focal_35mm > 0 && width > 0) return focal_35mm / 36.0 * width;
  return 0;
}

std::optional<ExifFocal> ReadExifFocal(const std::filesystem::path& jpeg) {
  std::string data;
  try {
    data = ReadFile(jpeg);
  } catch (const std::exception&) {
    return std::nullopt;
  }
  const auto* p = reinterpret_cast<const uint8_t*>(data.data());
  const std::size_t n = data.size();
  if (n < 4 || p[0] != 0xFF || p[1] != 0xD8) return std::nullopt;
  std::size_t pos = 2;
  while (pos + 4 <= n && p[pos] == 0xFF) {
    const uint8_t marker = p[pos + 1];
    if (marker == 0xDA || marker == 0xD9) break;  // image data: no EXIF after it
    const std::size_t len = std::size_t(p[pos + 2]) << 8 | p[pos + 3];
    if (len < 2 || pos + 2 + len > n) return std::nullopt;
    if (marker == 0xE1 && len >= 16 && std::memcmp(p + pos + 4, "Exif\0\0", 6) == 0) {
      Tiff t{p + pos + 10, len - 8, true};
      if (t.n < 8) return std::nullopt;
      if (t.p[0] == 'M' && t.p[1] == 'M')
        t.little = false;
      else if (!(t.p[0] == 'I' && t.p[1] == 'I'))
        return std::nullopt;
      ExifFocal f;
      uint32_t exif_ifd = 0;
      ReadIfd(t, t.U32(4), &f, &exif_ifd, 0);
      if (exif_ifd) ReadIfd(t, exif_ifd, &f, nullptr, 1);
      return f;
    }
    pos += 2 + len;
  }
  return std::nullopt;
}

void WriteExifFocal(const std::filesystem::path& jpeg, double focal_mm, double pixels_per_mm, int width) {
  const std::string data = ReadFile(jpeg);
  if (data.size() < 4 || uint8_t(data[0]) != 0xFF || uint8_t(data[1]) != 0xD8)
    ThrowInput(jpeg, 0, "not a JPEG file (expected the SOI marker FF D8)");
  // Big-endian TIFF: IFD0 with one entry (the Exif IFD pointer), then the Exif IFD with four.
  std::string tiff = "MM";
  Put16(&tiff, 42);
  Put32(&tiff, 8);
  const uint32_t ifd0 = 8, exif = ifd0 + 2 + 12 + 4;
  const uint32_t values = exif + 2 + 5 * 12 + 4;
  Put16(&tiff, 1);
  Put16(&tiff, 0x8769), Put16(&tiff, 4), Put32(&tiff, 1), Put32(&tiff, exif);
  Put32(&tiff, 0);
  Put16(&tiff, 5);
  auto rational = [&](uint32_t tag, uint32_t offset) {
    Put16(&tiff, tag), Put16(&tiff, 5), Put32(&tiff, 1), Put32(&tiff, offset);
  };
  Put16(&tiff, 0xA002), Put16(&tiff, 4), Put32(&tiff, 1), Put32(&tiff, static_cast<uint32_t>(width));
  rational(0x920A, values);
  rational(0xA20E, values + 8);
  rational(0xA20F, values + 8);
  Put16(&tiff, 0xA210), Put16(&tiff, 3), Put32(&tiff, 1), Put16(&tiff, 4), Put16(&tiff, 0);
  Put32(&tiff, 0);
  const uint32_t den = 10000;
  Put32(&tiff, static_cast<uint32_t>(focal_mm * den + 0.5)), Put32(&tiff, den);
  Put32(&tiff, static_cast<uint32_t>(pixels_per_mm * den + 0.5)), Put32(&tiff, den);
  std::string app1 = "\xFF\xE1";
  Put16(&app1, static_cast<uint32_t>(2 + 6 + tiff.size()));
  app1.append("Exif\0\0", 6);
  app1 += tiff;
  WriteFileAtomic(jpeg, data.substr(0, 2) + app1 + data.substr(2));
}

}  // namespace photorig::core
