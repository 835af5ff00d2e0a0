#include "core/image_io.h"

#include <libdeflate.h>
#include <png.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include "core/exr_check.h"
#include "core/fs.h"
#include "core/image_stream.h"
#include "core/oiio_module.h"
#include "core/png_inflate.h"

namespace photorig::core {

namespace {

// OpenImageIO, for everything the direct paths below do not take (core/oiio_module.h).
std::unique_ptr<oiio::Input> Open(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) ThrowInput(path, 0, "image file not found");
  CheckExrHeader(path);
  std::string err;
  auto in = oiio::Get().Open(path.string(), &err);
  if (!in) ThrowInput(path, 0, "not a readable image (expected PNG, JPEG, TIFF or EXR): " + err);
  return in;
}

// kAuto decodes 8-bit files as sRGB, deeper ones as linear.
Transfer DecideTransfer(bool eight_bit, ReadOptions::Decode decode) {
  switch (decode) {
    case ReadOptions::Decode::kLinear:
      return Transfer::kLinear;
    case ReadOptions::Decode::kSrgb:
      return Transfer::kSrgb;
    case ReadOptions::Decode::kAuto:
      break;
  }
  return eight_bit ? Transfer::kSrgb : Transfer::kLinear;
}

ImageInfo MakeInfo(const oiio::Spec& spec, const ReadOptions& options) {
  ImageInfo info;
  info.width = spec.width;
  info.height = spec.height;
  info.channels = spec.channels;
  info.bits_per_sample = spec.bits_per_sample;
  info.is_float = spec.is_float;
  info.format = spec.format;
  info.transfer = DecideTransfer(spec.storage_bytes == 1, options.decode);
  info.metadata = spec.attributes;
  return info;
}

int OutputChannels(const std::filesystem::path& path, int file_channels, int requested) {
  if (requested == 0) return file_channels;
  if (requested != 1 && requested != 3) ThrowInput(path, 0, "internal: channels must be 0, 1 or 3");
  return requested;
}

// Maps file channels to output channels: grey→RGB by copy, RGB(A)→grey by mean, alpha dropped.
template <typename T, typename Acc>
void Remap(const T* in, int in_channels, T* out, int out_channels, std::size_t pixels) {
  const int colour = in_channels >= 3 ? 3 : 1;
  for (std::size_t i = 0; i < pixels; ++i) {
    const T* p = in + i * in_channels;
    T* q = out + i * out_channels;
    if (out_channels == 1) {
      if (colour == 1) {
        q[0] = p[0];
      } else {
        q[0] = static_cast<T>((Acc(p[0]) + Acc(p[1]) + Acc(p[2])) / 3);
      }
    } else {
      for (int c = 0; c < out_channels; ++c) q[c] = colour == 1 ? p[0] : p[std::min(c, in_channels - 1)];
    }
  }
}

// libpng directly, for the common case of LoadStack (8/16-bit grey or RGB PNG, no alpha, not
// interlaced): OIIO's PNG path decodes the whole image into its own buffer and converts it
// again (about twice libpng's own time, measured on diligent_ball), and cannot stop after the
// last row wanted. libpng reports errors by longjmp: every libpng call sits in a method whose
// only locals are trivial, and C++ objects live outside them.
// libpng's error and warning callbacks, shared by the reader and the writer: the message is
// kept for the caller (libpng's error pointer is the sink), then longjmp back to the setjmp.
struct PngErrorSink {
  explicit PngErrorSink(const char* initial) { std::snprintf(message, sizeof(message), "%s", initial); }
  static void OnError(png_structp png, png_const_charp text) {
    auto* self = static_cast<PngErrorSink*>(png_get_error_ptr(png));
    std::snprintf(self->message, sizeof(self->message), "%s", text);
    longjmp(png_jmpbuf(png), 1);
  }
  static void OnWarning(png_structp, png_const_charp) {}
  char message[256];
};

class PngRows {
 public:
  PngRows() = default;
  PngRows(const PngRows&) = delete;
  PngRows& operator=(const PngRows&) = delete;
  ~PngRows() {
    if (png_) png_destroy_read_struct(&png_, info_ ? &info_ : nullptr, nullptr);
    if (file_) std::fclose(file_);
  }

  // Opens the file and reads its header. False when it is not a PNG this path takes (the
  // caller falls back to OIIO, which reports any error).
  bool Open(const char* path) {
    file_ = std::fopen(path, "rb");
    if (!file_) return false;
    std::setvbuf(file_, nullptr, _IOFBF, 1 << 16);
    unsigned char sig[8];
    if (std::fread(sig, 1, 8, file_) != 8 || png_sig_cmp(sig, 0, 8) != 0) return false;
    png_ = png_create_read_struct(PNG_LIBPNG_VER_STRING, &error_, &PngErrorSink::OnError, &PngErrorSink::OnWarning);
    if (!png_) return false;
    info_ = png_create_info_struct(png_);
    if (!info_) return false;
    if (setjmp(png_jmpbuf(png_))) return false;
    png_init_io(png_, file_);
    png_set_sig_bytes(png_, 8);
    png_read_info(png_, info_);
    width_ = static_cast<int>(png_get_image_width(png_, info_));
    height_ = static_cast<int>(png_get_image_height(png_, info_));
    bits_ = png_get_bit_depth(png_, info_);
    const int type = png_get_color_type(png_, info_);
    if (png_get_interlace_type(png_, info_) != PNG_INTERLACE_NONE) return false;
    if (bits_ != 8 && bits_ != 16) return false;
    if (type != PNG_COLOR_TYPE_GRAY && type != PNG_COLOR_TYPE_RGB) return false;
    if (png_get_valid(png_, info_, PNG_INFO_tRNS)) return false;  // alpha: OIIO associates it
    channels_ = type == PNG_COLOR_TYPE_RGB ? 3 : 1;
    png_textp text = nullptr;
    int texts = 0;
    if (png_get_text(png_, info_, &text, &texts) > 0)
      for (int i = 0; i < texts; ++i)
        if (text[i].key && text[i].text) text_.emplace_back(text[i].key, text[i].text);
    if (bits_ == 16) png_set_swap(png_);  // PNG is big-endian
    png_read_update_info(png_, info_);
    return png_get_rowbytes(png_, info_) == std::size_t(width_) * channels_ * (bits_ / 8);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  int bits() const { return bits_; }
  int channels() const { return channels_; }
  const char* error() const { return error_.message; }
  // The text chunks before the image data (key, text), as OIIO reports them as metadata.
  const std::vector<std::pair<std::string, std::string>>& text() const { return text_; }

  // Decodes the next row into `row` (rowbytes); false on a corrupt or truncated file.
  bool ReadRow(unsigned char* row) {
    if (setjmp(png_jmpbuf(png_))) return false;
    png_read_row(png_, row, nullptr);
    return true;
  }

 private:
  std::FILE* file_ = nullptr;
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
  int width_ = 0, height_ = 0, bits_ = 0, channels_ = 0;
  std::vector<std::pair<std::string, std::string>> text_;
  PngErrorSink error_{"unknown libpng error"};
};

Transfer PngTransfer(const PngRows& png, ReadOptions::Decode decode) { return DecideTransfer(png.bits() == 8, decode); }

ImageInfo PngInfo(const PngRows& png, const ReadOptions& options) {
  ImageInfo info;
  info.width = png.width();
  info.height = png.height();
  info.channels = png.channels();
  info.bits_per_sample = png.bits();
  info.format = "png";
  info.transfer = PngTransfer(png, options.decode);
  for (const auto& [k, v] : png.text()) info.metadata[k] = v;
  // OIIO names the PNG colour space (from the gAMA/sRGB chunks; we do not decode by them).
  if (!info.metadata.count("oiio:ColorSpace")) info.metadata["oiio:ColorSpace"] = png.bits() == 8 ? "sRGB" : "linear";
  return info;
}

// libpng writer for 8/16-bit grey or RGB PNGs (WriteImage), with the chunks OIIO writes:
// gAMA + sRGB + cHRM for sRGB-encoded data, gAMA 1.0 for linear, the metadata as tEXt.
// Errors by longjmp, as in PngRows: libpng calls sit in methods with trivial locals only.
class PngWriter {
 public:
  PngWriter() = default;
  PngWriter(const PngWriter&) = delete;
  PngWriter& operator=(const PngWriter&) = delete;
  ~PngWriter() {
    if (png_) png_destroy_write_struct(&png_, info_ ? &info_ : nullptr);
    if (file_) std::fclose(file_);
  }

  // `texts`: key/value pairs (kept alive by the caller until Finish).
  bool Begin(const char* path, int width, int height, int channels, int bits, bool srgb, int level, int filter,
             png_text* texts, int text_count) {
    file_ = std::fopen(path, "wb");
    if (!file_) return false;
    png_ = png_create_write_struct(PNG_LIBPNG_VER_STRING, &error_, &PngErrorSink::OnError, &PngErrorSink::OnWarning);
    if (!png_) return false;
    info_ = png_create_info_struct(png_);
    if (!info_) return false;
    if (setjmp(png_jmpbuf(png_))) return false;
    png_init_io(png_, file_);
    png_set_compression_level(png_, level);
    if (filter >= 0) png_set_filter(png_, 0, filter);
    png_set_IHDR(png_, info_, png_uint_32(width), png_uint_32(height), bits,
                 channels == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (srgb)
      png_set_sRGB_gAMA_and_cHRM(png_, info_, PNG_sRGB_INTENT_ABSOLUTE);
    else
      png_set_gAMA_fixed(png_, info_, PNG_FP_1);
    if (text_count > 0) png_set_text(png_, info_, texts, text_count);
    png_write_info(png_, info_);
    if (bits == 16) png_set_swap(png_);
    return true;
  }
  bool WriteRow(const unsigned char* row) {
    if (setjmp(png_jmpbuf(png_))) return false;
    png_write_row(png_, row);
    return true;
  }
  bool Finish() {
    if (setjmp(png_jmpbuf(png_))) return false;
    png_write_end(png_, info_);
    const bool ok = std::fflush(file_) == 0 && !std::ferror(file_);
    const bool closed = std::fclose(file_) == 0;
    file_ = nullptr;
    return ok && closed;
  }
  const char* error() const { return error_.message; }

 private:
  std::FILE* file_ = nullptr;
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
  PngErrorSink error_{"write error"};
};

}  // namespace

const char* ToString(Transfer transfer) { return transfer == Transfer::kSrgb ? "sRGB" : "linear"; }

float SrgbToLinear(float v) { return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f); }

float LinearToSrgb(float v) {
  if (v <= 0.0f) return 0.0f;
  return v <= 0.0031308f ? v * 12.92f : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

const uint16_t* SrgbToLinearU16Table() {
  static const std::array<uint16_t, 256> table = [] {
    std::array<uint16_t, 256> t{};
    for (int i = 0; i < 256; ++i) t[i] = static_cast<uint16_t>(std::lround(SrgbToLinear(i / 255.0f) * 65535.0f));
    return t;
  }();
  return table.data();
}

ImageInfo ReadImageInfo(const std::filesystem::path& path, const ReadOptions& options) {
  {
    PngRows png;
    if (png.Open(path.string().c_str())) return PngInfo(png, options);
  }
  // JPEGs by their header (the streaming fit reads their rows by libjpeg too); no metadata
  // but the colour space, where OIIO would also list EXIF strings.
  if (ImageInfo info; IsJpegFile(path) && ReadJpegHeader(path, &info.width, &info.height, &info.channels)) {
    info.bits_per_sample = 8;
    info.format = "jpeg";
    info.transfer = DecideTransfer(true, options.decode);
    info.metadata["oiio:ColorSpace"] = "sRGB";
    return info;
  }
  auto in = Open(path);
  return MakeInfo(in->spec(), options);
}

Image ReadImage(const std::filesystem::path& path, const ReadOptions& options, ImageInfo* info_out) {
  ImageInfo info;
  int file_channels = 0;
  std::vector<float> raw;
  {
    PngRows png;
    if (png.Open(path.string().c_str())) {
      // libpng directly; samples become floats as OIIO converts them (v · (1 / max)), so both
      // paths give the same floats (tests/core/image_io_test.cpp checks every code).
      info = PngInfo(png, options);
      file_channels = png.channels();
      const std::size_t n = std::size_t(png.width()) * file_channels;
      raw.resize(n * png.height());
      std::vector<unsigned char> row(n * (png.bits() / 8));
      const float scale = png.bits() == 8 ? 1.0f / 255.0f : 1.0f / 65535.0f;
      for (int y = 0; y < png.height(); ++y) {
        if (!png.ReadRow(row.data())) ThrowInput(path, 0, std::string("truncated or corrupt image: ") + png.error());
        float* out = raw.data() + std::size_t(y) * n;
        if (png.bits() == 8) {
          for (std::size_t i = 0; i < n; ++i) out[i] = float(row[i]) * scale;
        } else {
          const uint16_t* r16 = reinterpret_cast<const uint16_t*>(row.data());
          for (std::size_t i = 0; i < n; ++i) out[i] = float(r16[i]) * scale;
        }
      }
    }
  }
  if (file_channels == 0) {
    auto in = Open(path);
    const oiio::Spec& spec = in->spec();
    info = MakeInfo(spec, options);
    file_channels = spec.channels;
    raw.resize(std::size_t(spec.width) * spec.height * spec.channels);
    if (!in->ReadImage(oiio::PixelType::kFloat, raw.data()))
      ThrowInput(path, 0, "truncated or corrupt image: " + in->error());
  }
  const int out_channels = OutputChannels(path, file_channels, options.channels);
  Image image(info.width, info.height, out_channels);
  Remap<float, float>(raw.data(), file_channels, image.data(), out_channels, std::size_t(info.width) * info.height);
  if (info.transfer == Transfer::kSrgb) {
    for (std::size_t i = 0; i < image.size(); ++i) image.data()[i] = SrgbToLinear(image.data()[i]);
  }
  for (std::size_t i = 0; i < image.size(); ++i) {
    if (!std::isfinite(image.data()[i])) ThrowInput(path, 0, "image holds non-finite samples (NaN or Inf)");
  }
  if (info_out) *info_out = std::move(info);
  return image;
}

void ReadImageInto(const std::filesystem::path& path, const ReadOptions& options, const ImageView<uint16_t>& out,
                   ImageInfo* info_out) {
  ReadImageRowsInto(path, options, out, 0, out.height(), info_out);
}

void ReadImageRowsInto(const std::filesystem::path& path, const ReadOptions& options, const ImageView<uint16_t>& out,
                       int row_begin, int row_end, ImageInfo* info_out) {
  const auto size_error = [&](int width, int height, int channels) {
    ThrowInput(path, 0,
               "image is " + std::to_string(width) + "x" + std::to_string(height) + " with " +
                   std::to_string(channels) + " channels; expected " + std::to_string(out.width()) + "x" +
                   std::to_string(out.height()) + " with " + std::to_string(out.channels()) +
                   " (all images of a set must have one size)");
  };
  row_begin = std::clamp(row_begin, 0, out.height());
  row_end = std::clamp(row_end, row_begin, out.height());
  const int rows = row_end - row_begin;
  const uint16_t* table = SrgbToLinearU16Table();
  // Stores `rows` decoded rows (file channels `in_channels`, 8 or 16 bits) from `src` into out
  // rows [y0, y0 + n): channel mapping, then the 8-bit table or the 16-bit transfer.
  std::vector<uint16_t> mapped;
  std::vector<uint8_t> mapped8;
  auto store = [&](const void* src, int bits, int in_channels, int y0, int n, Transfer transfer) {
    const int out_channels = out.channels();
    const std::size_t pixels = std::size_t(out.width()) * n;
    const bool srgb = transfer == Transfer::kSrgb;
    if (bits == 8) {
      const uint8_t* s8 = static_cast<const uint8_t*>(src);
      if (out_channels != in_channels) {
        mapped8.resize(pixels * out_channels);
        Remap<uint8_t, int>(s8, in_channels, mapped8.data(), out_channels, pixels);
        s8 = mapped8.data();
      }
      for (int y = 0; y < n; ++y) {
        uint16_t* row = out.row(y0 + y);
        const uint8_t* r = s8 + std::size_t(y) * out.width() * out_channels;
        for (int i = 0; i < out.width() * out_channels; ++i) row[i] = srgb ? table[r[i]] : uint16_t(r[i] * 257);
      }
      return;
    }
    const uint16_t* s16 = static_cast<const uint16_t*>(src);
    if (out_channels != in_channels) {
      mapped.resize(pixels * out_channels);
      Remap<uint16_t, uint32_t>(s16, in_channels, mapped.data(), out_channels, pixels);
      s16 = mapped.data();
    }
    for (int y = 0; y < n; ++y) {
      uint16_t* row = out.row(y0 + y);
      const uint16_t* r = s16 + std::size_t(y) * out.width() * out_channels;
      if (r != row) std::copy_n(r, out.width() * out_channels, row);
      if (srgb)
        for (int i = 0; i < out.width() * out_channels; ++i)
          row[i] = static_cast<uint16_t>(std::lround(SrgbToLinear(row[i] / 65535.0f) * 65535.0f));
    }
  };

  if (!info_out) {
    PngInflate whole;
    if (whole.Open(path)) {
      const int out_channels = OutputChannels(path, whole.channels(), options.channels);
      if (whole.width() != out.width() || whole.height() != out.height() || out_channels != out.channels())
        size_error(whole.width(), whole.height(), out_channels);
      const Transfer transfer = DecideTransfer(whole.bits() == 8, options.decode);
      if (!whole.Decode(row_end)) ThrowInput(path, 0, "truncated or corrupt image: bad PNG image data");
      const std::size_t n = whole.row_bytes();
      std::vector<unsigned char> swapped(whole.bits() == 16 ? n : 0);
      for (int y = row_begin; y < row_end; ++y) {
        const unsigned char* src = whole.row(y);
        if (whole.bits() == 16) {
          const bool direct = whole.channels() == out.channels();
          unsigned char* dst = direct ? reinterpret_cast<unsigned char*>(out.row(y)) : swapped.data();
          for (std::size_t i = 0; i < n; i += 2) dst[i] = src[i + 1], dst[i + 1] = src[i];  // PNG is big-endian
          store(dst, 16, whole.channels(), y, 1, transfer);
        } else {
          store(src, 8, whole.channels(), y, 1, transfer);
        }
      }
      return;
    }
    PngRows png;
    if (png.Open(path.string().c_str())) {
      const int out_channels = OutputChannels(path, png.channels(), options.channels);
      if (png.width() != out.width() || png.height() != out.height() || out_channels != out.channels())
        size_error(png.width(), png.height(), out_channels);
      const Transfer transfer = PngTransfer(png, options.decode);
      const std::size_t row_bytes = std::size_t(png.width()) * png.channels() * (png.bits() / 8);
      // 16-bit rows with the output's layout go straight into the output.
      const bool direct = png.bits() == 16 && png.channels() == out.channels();
      std::vector<unsigned char> row(row_bytes);
      for (int y = 0; y < row_end; ++y) {
        unsigned char* target = direct && y >= row_begin ? reinterpret_cast<unsigned char*>(out.row(y)) : row.data();
        if (!png.ReadRow(target)) ThrowInput(path, 0, std::string("truncated or corrupt image: ") + png.error());
        if (y >= row_begin) store(target, png.bits(), png.channels(), y, 1, transfer);
      }
      return;  // rows after row_end are not read (nor their checksums checked)
    }
  }

  auto in = Open(path);
  const oiio::Spec& spec = in->spec();
  ImageInfo info = MakeInfo(spec, options);
  const int out_channels = OutputChannels(path, spec.channels, options.channels);
  if (spec.width != out.width() || spec.height != out.height() || out_channels != out.channels())
    size_error(spec.width, spec.height, out_channels);
  if (rows > 0) {
    const std::size_t pixels = std::size_t(spec.width) * rows;
    const bool eight = spec.storage_bytes == 1;
    // OIIO converts float → uint16 with clamping to [0,1].
    std::vector<uint16_t> raw16(eight ? 0 : pixels * spec.channels);
    std::vector<uint8_t> raw8(eight ? pixels * spec.channels : 0);
    void* target = eight ? static_cast<void*>(raw8.data()) : static_cast<void*>(raw16.data());
    if (!in->ReadRows(row_begin, row_end, eight ? oiio::PixelType::kUInt8 : oiio::PixelType::kUInt16, target))
      ThrowInput(path, 0, "truncated or corrupt image: " + in->error());
    store(target, eight ? 8 : 16, spec.channels, row_begin, rows, info.transfer);
  }
  if (info_out) *info_out = std::move(info);
}

void WriteImage(const std::filesystem::path& path, const ImageView<const float>& image, const WriteOptions& options) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  const bool exr = ext == ".exr";
  oiio::PixelType type;
  if (exr) {
    type = options.bits == 16 ? oiio::PixelType::kHalf : oiio::PixelType::kFloat;
  } else if (options.bits == 8) {
    type = oiio::PixelType::kUInt8;
  } else if (options.bits == 16) {
    type = oiio::PixelType::kUInt16;
  } else {
    type = oiio::PixelType::kFloat;  // TIFF float
  }
  const bool srgb = !exr && (options.encode == WriteOptions::Encode::kSrgb ||
                             (options.encode == WriteOptions::Encode::kAuto && options.bits == 8));
  const int row_floats = image.width() * image.channels();
  // The samples as written (clamped and encoded), row by row.
  const auto encode_row = [&](int y, float* dst) {
    const float* row = image.row(y);
    for (int i = 0; i < row_floats; ++i) {
      float v = row[i];
      PHOTORIG_CHECK(std::isfinite(v));
      if (!exr && type != oiio::PixelType::kFloat) v = std::clamp(v, 0.0f, 1.0f);
      if (srgb) v = LinearToSrgb(v);
      dst[i] = v;
    }
  };

  // 8/16-bit grey or RGB PNGs: libpng directly (no OpenImageIO), with OIIO's rounding of
  // floats to integers (round half up of v · max) and the chunks it writes.
  if (ext == ".png" && (options.bits == 8 || options.bits == 16) && (image.channels() == 1 || image.channels() == 3)) {
    int level = 6, filter = -1;
    std::vector<std::pair<std::string, std::string>> kv;
    for (const auto& [k, v] : options.metadata) {
      if (k == "png:compressionLevel")
        level = std::clamp(std::atoi(v.c_str()), 0, 9);
      else if (k == "png:filter")
        filter = std::atoi(v.c_str());
      else if (k != "oiio:ColorSpace")
        kv.emplace_back(k, v);
    }
    kv.emplace_back("oiio:ColorSpace", srgb ? "sRGB" : "linear");
    std::vector<png_text> texts(kv.size());
    for (std::size_t i = 0; i < kv.size(); ++i) {
      texts[i] = png_text{};
      texts[i].compression = PNG_TEXT_COMPRESSION_NONE;
      texts[i].key = kv[i].first.data();
      texts[i].text = kv[i].second.data();
      texts[i].text_length = kv[i].second.size();
    }
    AtomicFile file(path);
    PngWriter png;
    const auto fail = [&] { ThrowErrno("write " + path.string() + ": " + png.error(), EIO); };
    if (!png.Begin(file.temp_path().string().c_str(), image.width(), image.height(), image.channels(), options.bits,
                   srgb, level, filter, texts.data(), static_cast<int>(texts.size())))
      fail();
    std::vector<float> f(row_floats);
    std::vector<uint8_t> r8(options.bits == 8 ? row_floats : 0);
    std::vector<uint16_t> r16(options.bits == 16 ? row_floats : 0);
    for (int y = 0; y < image.height(); ++y) {
      encode_row(y, f.data());
      const unsigned char* bytes;
      if (options.bits == 8) {
        for (int i = 0; i < row_floats; ++i) r8[i] = static_cast<uint8_t>(f[i] * 255.0f + 0.5f);
        bytes = r8.data();
      } else {
        for (int i = 0; i < row_floats; ++i) r16[i] = static_cast<uint16_t>(f[i] * 65535.0f + 0.5f);
        bytes = reinterpret_cast<const unsigned char*>(r16.data());
      }
      if (!png.WriteRow(bytes)) fail();
    }
    if (!png.Finish()) fail();
    file.Commit();
    return;
  }

  const std::size_t n = std::size_t(image.width()) * image.height() * image.channels();
  std::vector<float> pixels(n);
  for (int y = 0; y < image.height(); ++y) encode_row(y, pixels.data() + std::size_t(y) * row_floats);
  oiio::Spec spec;
  spec.width = image.width();
  spec.height = image.height();
  spec.channels = image.channels();
  if (exr) spec.attributes["compression"] = "zip";
  spec.attributes["oiio:ColorSpace"] = srgb ? "sRGB" : "linear";
  for (const auto& [k, v] : options.metadata) spec.attributes[k] = v;

  AtomicFile file(path);
  std::string err;
  bool no_writer = false;
  auto out = oiio::Get().Create(path.string(), file.temp_path().string(), spec, type, &err, &no_writer);
  if (!out && no_writer)
    ThrowInput(path, 0, "no image writer for extension '" + ext + "' (use .png, .tif, .jpg or .exr)");
  if (!out) ThrowErrno("write " + path.string() + ": " + err, EIO);
  if (!out->WriteRows(0, image.height(), pixels.data()) || !out->Close())
    ThrowErrno("write " + path.string() + ": " + out->error(), EIO);
  file.Commit();
}

}  // namespace photorig::core
