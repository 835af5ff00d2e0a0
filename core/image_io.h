#pragma once
// Image I/O through OpenImageIO: 8/16-bit PNG, JPEG, TIFF, float EXR (anything OIIO reads).
//
// Radiometry: everything photorig computes on is linear. 8-bit files are sRGB-decoded
// unless ReadOptions says otherwise; 16-bit and float files are taken as linear.
// Writes are atomic: the file appears complete under its name, or not at all.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

#include "core/image.h"

namespace photorig::core {

enum class Transfer { kLinear, kSrgb };
const char* ToString(Transfer transfer);

struct ImageInfo {
  int width = 0;
  int height = 0;
  int channels = 0;
  int bits_per_sample = 0;  // 8, 16 or 32 (float)
  bool is_float = false;
  std::string format;                           // OIIO format name: "png", "jpeg", "tiff", "openexr", ...
  Transfer transfer = Transfer::kLinear;        // how ReadImage will decode it (see ReadOptions)
  std::map<std::string, std::string> metadata;  // string-valued header attributes
};

struct ReadOptions {
  enum class Decode { kAuto, kLinear, kSrgb };
  // kAuto: 8-bit → sRGB decoding, deeper → linear. kLinear / kSrgb force one.
  Decode decode = Decode::kAuto;
  // Output channels: 0 keeps the file's; 1 averages to grey; 3 expands grey to RGB and drops
  // alpha. Anything else is an error.
  int channels = 0;
};

// Throws InputError naming the file when it is missing, unreadable or not an image.
ImageInfo ReadImageInfo(const std::filesystem::path& path, const ReadOptions& options = {});

// The whole image as linear float.
Image ReadImage(const std::filesystem::path& path, const ReadOptions& options = {}, ImageInfo* info = nullptr);

// Reads into a caller-owned 16-bit view of exactly the image's size and the requested channel
// count, as normalised linear values ×65535 (sRGB-decoded through a table for 8-bit files).
// Float files are clamped to [0, 1]. Used to fill ImageStacks without a float copy.
void ReadImageInto(const std::filesystem::path& path, const ReadOptions& options, const ImageView<uint16_t>& out,
                   ImageInfo* info = nullptr);

// As ReadImageInto, but only rows [row_begin, row_end) of the file are decoded into the same
// rows of `out` (its other rows are not written; the range is clamped to the image). PNGs are
// decoded sequentially and reading stops after row_end - 1, so a mask's bounding rows cost
// only the rows up to its last one (8/16-bit grey or RGB PNGs go through libpng directly).
void ReadImageRowsInto(const std::filesystem::path& path, const ReadOptions& options, const ImageView<uint16_t>& out,
                       int row_begin, int row_end, ImageInfo* info = nullptr);

struct WriteOptions {
  // 8 or 16 for integer formats (PNG, TIFF, JPEG), 16 (half) or 32 (float) for EXR.
  int bits = 16;
  // Encoding of integer outputs. kAuto picks sRGB for 8 bits and linear otherwise.
  enum class Encode { kAuto, kLinear, kSrgb } encode = Encode::kAuto;
  std::map<std::string, std::string> metadata;
};

// Writes `image` (linear float) to `path`; the format comes from the extension.
// Non-finite samples are a bug (CHECK); values are clamped to [0,1] for integer formats.
void WriteImage(const std::filesystem::path& path, const ImageView<const float>& image,
                const WriteOptions& options = {});

// IEC 61966-2-1 sRGB transfer.
float SrgbToLinear(float v);
float LinearToSrgb(float v);
// 256-entry table: sRGB 8-bit code → linear ×65535, rounded.
const uint16_t* SrgbToLinearU16Table();

}  // namespace photorig::core
