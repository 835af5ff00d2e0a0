#pragma once
// Internal to core (image_io.cpp; not part of its API): the hand-written PNG chunk parser and
// unfilter of the stack's hot path, in its own file so that it has its own fuzz target
// (tests/fuzz, FuzzPngInflate). Why it exists at all: see the class comment (measured speed).

#include <libdeflate.h>
#include <png.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <vector>

namespace photorig::core {

// A whole-file PNG decoder for the stack's hot path (ReadImageRowsInto): the file read at
// once, its IDAT stream inflated by libdeflate in one call (about 2.5× zlib's speed, so even
// inflating the rows after the last one wanted costs less than zlib's streamed inflate up to
// it) and the rows up to the last one wanted unfiltered in place. Takes the same files as
// PngRows (8/16-bit grey or RGB, not interlaced, no tRNS); Decode() returns false for any
// other file (the caller falls back to PngRows/OIIO, which report errors) and throws for a
// corrupt one. Buffers are per thread and reused.
class PngInflate {
 public:
  // Reads the file and parses its chunks; false when it is not one this path takes.
  bool Open(const std::filesystem::path& path) {
    std::FILE* f = std::fopen(path.c_str(), "rb");
    if (!f) return false;
    Buffers& b = buffers();
    b.file.clear();
    unsigned char chunk[1 << 16];
    for (std::size_t n; (n = std::fread(chunk, 1, sizeof chunk, f)) > 0;) b.file.insert(b.file.end(), chunk, chunk + n);
    const bool read_error = std::ferror(f) != 0;
    std::fclose(f);
    return !read_error && ParseChunks();
  }

  // The same for a file's bytes in memory (copied; the fuzz target's entry).
  bool OpenMemory(const unsigned char* data, std::size_t size) {
    buffers().file.assign(data, data + size);
    return ParseChunks();
  }

  int width() const { return width_; }
  int height() const { return height_; }
  int bits() const { return bits_; }
  int channels() const { return channels_; }
  std::size_t row_bytes() const { return std::size_t(width_) * channels_ * (bits_ / 8); }

  // Inflates the image and unfilters rows [0, row_end); false on corrupt data. Row y (after
  // Decode) is at row(y), big-endian for 16 bits.
  bool Decode(int row_end);
  const unsigned char* row(int y) const { return buffers().raw.data() + std::size_t(y) * (row_bytes() + 1) + 1; }

 private:
  bool ParseChunks() {
    Buffers& b = buffers();
    if (b.file.size() < 8 || png_sig_cmp(b.file.data(), 0, 8) != 0) return false;
    b.idat.clear();
    bool header = false, end = false;
    for (std::size_t at = 8; at + 12 <= b.file.size();) {
      const unsigned char* c = b.file.data() + at;
      const uint32_t len = Be32(c);
      if (len > b.file.size() - at - 12) return false;  // truncated: let libpng say so
      const uint32_t crc = Be32(c + 8 + len);
      if (uint32_t(libdeflate_crc32(0, c + 4, len + 4)) != crc) return false;
      if (std::memcmp(c + 4, "IHDR", 4) == 0 && len == 13) {
        width_ = static_cast<int>(Be32(c + 8));
        height_ = static_cast<int>(Be32(c + 12));
        bits_ = c[16];
        const int type = c[17];
        if (c[18] != 0 || c[19] != 0 || c[20] != 0) return false;  // compression, filter method, interlace
        if (bits_ != 8 && bits_ != 16) return false;
        if (type != PNG_COLOR_TYPE_GRAY && type != PNG_COLOR_TYPE_RGB) return false;
        channels_ = type == PNG_COLOR_TYPE_RGB ? 3 : 1;
        if (width_ <= 0 || height_ <= 0 || width_ > (1 << 24) || height_ > (1 << 24)) return false;
        header = true;
      } else if (std::memcmp(c + 4, "tRNS", 4) == 0) {
        return false;  // alpha: OIIO associates it
      } else if (std::memcmp(c + 4, "IDAT", 4) == 0) {
        b.idat.insert(b.idat.end(), c + 8, c + 8 + len);
      } else if (std::memcmp(c + 4, "IEND", 4) == 0) {
        end = true;
        break;
      } else if (!(c[4] & 0x20)) {
        return false;  // any other critical chunk (a suggested PLTE, say): left to libpng
      }
      at += 12 + std::size_t(len);
    }
    return header && end && !b.idat.empty();
  }

 private:
  struct FreeDecompressor {
    void operator()(libdeflate_decompressor* d) const { libdeflate_free_decompressor(d); }
  };
  struct Buffers {
    std::vector<unsigned char> file, idat, raw, zeros;
    std::unique_ptr<libdeflate_decompressor, FreeDecompressor> decompressor;
  };
  static Buffers& buffers() {
    thread_local Buffers b;
    return b;
  }
  static uint32_t Be32(const unsigned char* p) {
    return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
  }
  int width_ = 0, height_ = 0, bits_ = 0, channels_ = 0;
};

inline bool PngInflate::Decode(int row_end) {
  Buffers& b = buffers();
  const std::size_t stride = row_bytes() + 1;
  // Deflate expands at most ~1032:1: a header claiming more than that is corrupt (and would
  // make us allocate a huge buffer for nothing).
  if (stride * std::size_t(height_) > b.idat.size() * 1100 + 4096) return false;
  b.raw.resize(stride * std::size_t(height_));
  if (!b.decompressor) b.decompressor.reset(libdeflate_alloc_decompressor());
  if (!b.decompressor) return false;
  std::size_t got = 0;
  if (libdeflate_zlib_decompress(b.decompressor.get(), b.idat.data(), b.idat.size(), b.raw.data(), b.raw.size(),
                                 &got) != LIBDEFLATE_SUCCESS ||
      got != b.raw.size())
    return false;
  const std::size_t n = row_bytes();
  const int bpp = channels_ * (bits_ / 8);
  b.zeros.assign(n, 0);  // the row "above" the first
  const std::size_t k = std::size_t(bpp);
  for (int y = 0; y < row_end; ++y) {
    unsigned char* line = b.raw.data() + std::size_t(y) * stride;
    const unsigned char filter = line[0];
    unsigned char* cur = line + 1;
    const unsigned char* up = y > 0 ? cur - stride : b.zeros.data();
    // The first bpp bytes have no left neighbour (0); the loops after them have no branch.
    switch (filter) {
      case 0:
        break;
      case 1:
        for (std::size_t i = k; i < n; ++i) cur[i] = static_cast<unsigned char>(cur[i] + cur[i - k]);
        break;
      case 2:
        for (std::size_t i = 0; i < n; ++i) cur[i] = static_cast<unsigned char>(cur[i] + up[i]);
        break;
      case 3:
        for (std::size_t i = 0; i < k; ++i) cur[i] = static_cast<unsigned char>(cur[i] + (up[i] >> 1));
        for (std::size_t i = k; i < n; ++i)
          cur[i] = static_cast<unsigned char>(cur[i] + ((unsigned(cur[i - k]) + up[i]) >> 1));
        break;
      case 4:
        for (std::size_t i = 0; i < k; ++i) cur[i] = static_cast<unsigned char>(cur[i] + up[i]);  // Paeth(0, b, 0) = b
        for (std::size_t i = k; i < n; ++i) {
          const int a = cur[i - k], bb = up[i], c = up[i - k];
          const int pa = std::abs(bb - c), pb = std::abs(a - c), pc = std::abs(a + bb - 2 * c);
          const int pred = pa <= pb && pa <= pc ? a : (pb <= pc ? bb : c);
          cur[i] = static_cast<unsigned char>(cur[i] + pred);
        }
        break;
      default:
        return false;
    }
  }
  return true;
}

}  // namespace photorig::core
