#pragma once
// The one definition of the camera pixel encodings the rig schema names (docs/rig-config.md):
// the simulator encodes with it (sim/pixel_format.cpp) and the capture decoder decodes with it
// (capture/convert.cpp), so a replayed recording decodes to exactly the values simulated.
// Header-only: small row kernels that the callers run inside their own loops and threads.
//
//  - YUYV: BT.601 full range (JFIF) Y'CbCr 4:2:2 of 8-bit R'G'B' codes — Y' = 0.299 R' +
//    0.587 G' + 0.114 B', Cb/Cr centred on 128; a pair of pixels shares Cb and Cr (their
//    mean); bytes Y0 Cb Y1 Cr; width even.
//  - GREY: one byte of encoded luma (decode with an 8-bit table, e.g. SrgbToLinearU16Table);
//  - Y16: little-endian 16-bit luma.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <vector>

namespace photorig::core {

// Two pixels' R'G'B' codes (rgb[0..5]) → Y0 Cb Y1 Cr (out[0..3]), rounded and clamped.
inline void EncodeYuyvPair(const uint8_t* rgb, uint8_t* out) {
  auto clamp8 = [](double v) { return static_cast<uint8_t>(std::clamp<long>(std::lround(v), 0, 255)); };
  double yy[2], cb = 0, cr = 0;
  for (int k = 0; k < 2; ++k) {
    const double r = rgb[3 * k], g = rgb[3 * k + 1], b = rgb[3 * k + 2];
    yy[k] = 0.299 * r + 0.587 * g + 0.114 * b;
    cb += 128 - 0.168736 * r - 0.331264 * g + 0.5 * b;
    cr += 128 + 0.5 * r - 0.418688 * g - 0.081312 * b;
  }
  out[0] = clamp8(yy[0]);
  out[1] = clamp8(cb / 2);
  out[2] = clamp8(yy[1]);
  out[3] = clamp8(cr / 2);
}

namespace internal {
// R' = round(Y' + 1.402 (Cr − 128)), G' = round(Y' − 0.344136 (Cb − 128) − 0.714136 (Cr − 128)),
// B' = round(Y' + 1.772 (Cb − 128)), clamped to [0, 255]. For an integer Y' ≥ 0, round(Y' + c)
// is Y' + floor(c) + (frac(c) ≥ 0.5) wherever positive: integer offsets per chroma value give
// the codes without floating point per pixel.
struct YuyvDecodeTables {
  std::array<int16_t, 256> r{}, b{};
  std::vector<int16_t> g;             // [cb * 256 + cr]
  std::array<uint8_t, 1024> clamp{};  // index value + 384
};
inline const YuyvDecodeTables& YuyvTables() {
  static const YuyvDecodeTables t = [] {
    YuyvDecodeTables x;
    auto offset = [](double c) {
      const double f = std::floor(c);
      return static_cast<int16_t>(f + (c - f >= 0.5 ? 1 : 0));
    };
    x.g.resize(256 * 256);
    for (int i = 0; i < 256; ++i) {
      x.r[i] = offset(1.402 * (i - 128.0));
      x.b[i] = offset(1.772 * (i - 128.0));
      for (int k = 0; k < 256; ++k) x.g[i * 256 + k] = offset(-0.344136 * (i - 128.0) - 0.714136 * (k - 128.0));
    }
    for (int i = 0; i < 1024; ++i) x.clamp[i] = static_cast<uint8_t>(std::clamp(i - 384, 0, 255));
    return x;
  }();
  return t;
}
}  // namespace internal

// One YUYV row of `width` pixels (even) → 3 × width R'G'B' codes.
inline void DecodeYuyvRow(const uint8_t* yuyv, int width, uint8_t* rgb) {
  const internal::YuyvDecodeTables& t = internal::YuyvTables();
  const uint8_t* clamp = t.clamp.data() + 384;
  const uint8_t* p = yuyv;
  uint8_t* o = rgb;
  for (int x = 0; x + 1 < width; x += 2, p += 4, o += 6) {
    const int cb = p[1], cr = p[3];
    const int dr = t.r[cr], dg = t.g[cb * 256 + cr], db = t.b[cb];
    const int y0 = p[0], y1 = p[2];
    o[0] = clamp[y0 + dr];
    o[1] = clamp[y0 + dg];
    o[2] = clamp[y0 + db];
    o[3] = clamp[y1 + dr];
    o[4] = clamp[y1 + dg];
    o[5] = clamp[y1 + db];
  }
}

// Y16 sample i of a row (little-endian, as V4L2 defines it).
inline uint16_t ReadY16(const uint8_t* row, int i) { return static_cast<uint16_t>(row[2 * i] | (row[2 * i + 1] << 8)); }
// Writes a Y16 sample.
inline void WriteY16(uint16_t v, uint8_t* row, int i) {
  row[2 * i] = static_cast<uint8_t>(v & 0xff);
  row[2 * i + 1] = static_cast<uint8_t>(v >> 8);
}

}  // namespace photorig::core
