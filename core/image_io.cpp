#include "core/image_io.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>
#include <png.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <vector>

#include "core/fs.h"

namespace photorig::core {
namespace OIIO = OIIO_NAMESPACE;

namespace {

std::unique_ptr<OIIO::ImageInput> Open(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) ThrowInput(path, 0, "image file not found");
  auto in = OIIO::ImageInput::open(path.string());
  if (!in) {
    std::string err = OIIO::geterror();
    ThrowInput(path, 0, "not a readable image (expected PNG, JPEG, TIFF or EXR): " + err);
  }
  return in;
}

Transfer DecideTransfer(const OIIO::ImageSpec& spec, ReadOptions::Decode decode) {
  switch (decode) {
    case ReadOptions::Decode::kLinear: return Transfer::kLinear;
    case ReadOptions::Decode::kSrgb: return Transfer::kSrgb;
    case ReadOptions::Decode::kAuto: break;
  }
  return spec.format.size() == 1 ? Transfer::kSrgb : Transfer::kLinear;
}

ImageInfo MakeInfo(const OIIO::ImageInput& in, const OIIO::ImageSpec& spec, const ReadOptions& options) {
  ImageInfo info;
  info.width = spec.width;
  info.height = spec.height;
  info.channels = spec.nchannels;
  const int bits = spec.get_int_attribute("oiio:BitsPerSample", int(spec.format.size() * 8));
  info.bits_per_sample = bits;
  info.is_float = spec.format.is_floating_point();
  info.format = in.format_name();
  info.transfer = DecideTransfer(spec, options.decode);
  for (const auto& p : spec.extra_attribs) {
    if (p.type() == OIIO::TypeString) info.metadata[p.name().string()] = p.get_string();
  }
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
    png_ = png_create_read_struct(PNG_LIBPNG_VER_STRING, this, &PngRows::OnError, &PngRows::OnWarning);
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
    if (bits_ == 16) png_set_swap(png_);  // PNG is big-endian
    png_read_update_info(png_, info_);
    return png_get_rowbytes(png_, info_) == std::size_t(width_) * channels_ * (bits_ / 8);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  int bits() const { return bits_; }
  int channels() const { return channels_; }
  const char* error() const { return error_; }

  // Decodes the next row into `row` (rowbytes); false on a corrupt or truncated file.
  bool ReadRow(unsigned char* row) {
    if (setjmp(png_jmpbuf(png_))) return false;
    png_read_row(png_, row, nullptr);
    return true;
  }

 private:
  static void OnError(png_structp png, png_const_charp message) {
    auto* self = static_cast<PngRows*>(png_get_error_ptr(png));
    std::snprintf(self->error_, sizeof(self->error_), "%s", message);
    longjmp(png_jmpbuf(png), 1);
  }
  static void OnWarning(png_structp, png_const_charp) {}

  std::FILE* file_ = nullptr;
  png_structp png_ = nullptr;
  png_infop info_ = nullptr;
  int width_ = 0, height_ = 0, bits_ = 0, channels_ = 0;
  char error_[256] = "unknown libpng error";
};

}  // namespace

const char* ToString(Transfer transfer) { return transfer == Transfer::kSrgb ? "sRGB" : "linear"; }

float SrgbToLinear(float v) {
  return v <= 0.04045f ? v / 12.92f : std::pow((v + 0.055f) / 1.055f, 2.4f);
}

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
  auto in = Open(path);
  return MakeInfo(*in, in->spec(), options);
}

Image ReadImage(const std::filesystem::path& path, const ReadOptions& options, ImageInfo* info_out) {
  auto in = Open(path);
  const OIIO::ImageSpec spec = in->spec();
  ImageInfo info = MakeInfo(*in, spec, options);
  const int out_channels = OutputChannels(path, spec.nchannels, options.channels);
  std::vector<float> raw(std::size_t(spec.width) * spec.height * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, raw.data())) {
    ThrowInput(path, 0, "truncated or corrupt image: " + in->geterror());
  }
  Image image(spec.width, spec.height, out_channels);
  Remap<float, float>(raw.data(), spec.nchannels, image.data(), out_channels, std::size_t(spec.width) * spec.height);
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
    PngRows png;
    if (png.Open(path.string().c_str())) {
      const int out_channels = OutputChannels(path, png.channels(), options.channels);
      if (png.width() != out.width() || png.height() != out.height() || out_channels != out.channels())
        size_error(png.width(), png.height(), out_channels);
      // Same rule as DecideTransfer: kAuto decodes 8-bit as sRGB, 16-bit as linear.
      const Transfer transfer = options.decode == ReadOptions::Decode::kLinear ? Transfer::kLinear
                                : options.decode == ReadOptions::Decode::kSrgb ? Transfer::kSrgb
                                : png.bits() == 8                               ? Transfer::kSrgb
                                                                                : Transfer::kLinear;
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
  const OIIO::ImageSpec spec = in->spec();
  ImageInfo info = MakeInfo(*in, spec, options);
  const int out_channels = OutputChannels(path, spec.nchannels, options.channels);
  if (spec.width != out.width() || spec.height != out.height() || out_channels != out.channels())
    size_error(spec.width, spec.height, out_channels);
  if (rows > 0) {
    const std::size_t pixels = std::size_t(spec.width) * rows;
    const bool eight = spec.format.size() == 1;
    // OIIO converts float → uint16 with clamping to [0,1].
    std::vector<uint16_t> raw16(eight ? 0 : pixels * spec.nchannels);
    std::vector<uint8_t> raw8(eight ? pixels * spec.nchannels : 0);
    void* target = eight ? static_cast<void*>(raw8.data()) : static_cast<void*>(raw16.data());
    if (!in->read_scanlines(0, 0, row_begin, row_end, 0, 0, spec.nchannels,
                            eight ? OIIO::TypeDesc::UINT8 : OIIO::TypeDesc::UINT16, target))
      ThrowInput(path, 0, "truncated or corrupt image: " + in->geterror());
    store(target, eight ? 8 : 16, spec.nchannels, row_begin, rows, info.transfer);
  }
  if (info_out) *info_out = std::move(info);
}

void WriteImage(const std::filesystem::path& path, const ImageView<const float>& image, const WriteOptions& options) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  const bool exr = ext == ".exr";
  OIIO::TypeDesc type;
  if (exr) {
    type = options.bits == 16 ? OIIO::TypeDesc::HALF : OIIO::TypeDesc::FLOAT;
  } else if (options.bits == 8) {
    type = OIIO::TypeDesc::UINT8;
  } else if (options.bits == 16) {
    type = OIIO::TypeDesc::UINT16;
  } else {
    type = OIIO::TypeDesc::FLOAT;  // TIFF float
  }
  const bool srgb = !exr && (options.encode == WriteOptions::Encode::kSrgb ||
                             (options.encode == WriteOptions::Encode::kAuto && options.bits == 8));
  const std::size_t n = std::size_t(image.width()) * image.height() * image.channels();
  std::vector<float> pixels(n);
  for (int y = 0; y < image.height(); ++y) {
    const float* row = image.row(y);
    for (int i = 0; i < image.width() * image.channels(); ++i) {
      float v = row[i];
      PHOTORIG_CHECK(std::isfinite(v));
      if (!exr && type != OIIO::TypeDesc::FLOAT) v = std::clamp(v, 0.0f, 1.0f);
      if (srgb) v = LinearToSrgb(v);
      pixels[std::size_t(y) * image.width() * image.channels() + i] = v;
    }
  }
  OIIO::ImageSpec spec(image.width(), image.height(), image.channels(), type);
  if (exr) spec.attribute("compression", "zip");
  spec.attribute("oiio:ColorSpace", srgb ? "sRGB" : "linear");
  for (const auto& [k, v] : options.metadata) spec.attribute(k, v);

  AtomicFile file(path);
  auto out = OIIO::ImageOutput::create(path.string());
  if (!out) ThrowInput(path, 0, "no image writer for extension '" + ext + "' (use .png, .tif, .jpg or .exr)");
  if (!out->open(file.temp_path().string(), spec)) ThrowErrno("write " + path.string() + ": " + out->geterror(), EIO);
  if (!out->write_image(OIIO::TypeDesc::FLOAT, pixels.data()) || !out->close())
    ThrowErrno("write " + path.string() + ": " + out->geterror(), EIO);
  file.Commit();
}

}  // namespace photorig::core
