#pragma once
// Streaming image reads for data sets too large to hold decoded: a sequential row reader
// (bands of rows, top to bottom, without decoding the whole image first) and a reduced-size
// decode. Both give the samples core::LoadStack would give (normalised linear, 3 channels,
// the same 16-bit or float storage and exposure rule), so a fit over bands sees what the
// in-memory fit sees.
//
// JPEG files are decoded by libjpeg(-turbo) directly (OIIO's scanline path costs ~3x the
// decoder's own time for large JPEGs); the reduced decode of a JPEG uses the decoder's DCT
// scaling (scale_denom 2, 4 or 8: each output pixel is the mean of its block in sRGB code
// space, computed from the DCT coefficients). Other formats go through OIIO's scanline reads
// and are box-averaged in linear space. Progressive JPEGs hold their whole coefficient buffer
// while open (about 3 bytes a pixel).

#include <cstdint>
#include <filesystem>
#include <memory>

#include "core/image.h"
#include "core/image_io.h"

namespace photorig::core {

// Reads one image's rows in order. Not thread-safe; one reader per thread at a time.
class ImageRowReader {
 public:
  virtual ~ImageRowReader() = default;

  // Opens `path` (InputError when missing, unreadable or not of width × height). Samples are
  // decoded as ReadImageInto does (8-bit: sRGB table unless read.decode says linear; grey →
  // RGB; alpha dropped) for kUInt16 storage, or as ReadImage does, times `exposure_scale`, for
  // kFloat storage.
  static std::unique_ptr<ImageRowReader> Open(const std::filesystem::path& path, const ReadOptions& read, int width,
                                              int height, StackStorage storage, float exposure_scale = 1.0f);

  int width() const { return width_; }
  int height() const { return height_; }
  int next_row() const { return next_row_; }

  // Decodes the next `rows` rows into out (rows × width × 3, packed; the type of the storage
  // given to Open). InputError on a truncated or corrupt file.
  virtual void Read(int rows, uint16_t* out) = 0;
  virtual void Read(int rows, float* out) = 0;
  // Advances past `rows` rows without returning them.
  virtual void Skip(int rows) = 0;

 protected:
  int width_ = 0;
  int height_ = 0;
  int next_row_ = 0;
};

// The image reduced by `factor` (1, 2, 4 or 8) to ceil(width / factor) × ceil(height / factor)
// pixels, 3 channels, written into `out` (that size, storage as for ImageRowReader). JPEG: DCT
// scaling; others: mean of each factor × factor block in linear space (edge blocks: the
// pixels that exist). Returns true when the JPEG DCT path was used.
// `jpeg_dct` false: JPEGs too are decoded fully and box-averaged (exact linear means, about
// twice the time of the DCT path).
bool ReadImageReduced(const std::filesystem::path& path, const ReadOptions& read, int width, int height, int factor,
                      StackStorage storage, float exposure_scale, uint16_t* out_u16, float* out_f32,
                      bool jpeg_dct = true);

// Whether the file is a JPEG (by its first bytes).
bool IsJpegFile(const std::filesystem::path& path);

// A JPEG's size and component count (1 grey, 3 colour) from its header, by libjpeg; false
// when the file is not a JPEG libjpeg turns into grey or RGB (CMYK/YCCK, corrupt header).
// ReadImageInfo's direct path for JPEGs (without loading OpenImageIO).
bool ReadJpegHeader(const std::filesystem::path& path, int* width, int* height, int* channels);

}  // namespace photorig::core
