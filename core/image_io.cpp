#include "core/image_io.h"

#include <OpenImageIO/imagebuf.h>
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <array>
#include <cmath>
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
  auto in = Open(path);
  const OIIO::ImageSpec spec = in->spec();
  ImageInfo info = MakeInfo(*in, spec, options);
  const int out_channels = OutputChannels(path, spec.nchannels, options.channels);
  if (spec.width != out.width() || spec.height != out.height() || out_channels != out.channels()) {
    ThrowInput(path, 0,
               "image is " + std::to_string(spec.width) + "x" + std::to_string(spec.height) + " with " +
                   std::to_string(out_channels) + " channels; expected " + std::to_string(out.width()) + "x" +
                   std::to_string(out.height()) + " with " + std::to_string(out.channels()) +
                   " (all images of a set must have one size)");
  }
  const std::size_t pixels = std::size_t(spec.width) * spec.height;
  const bool direct = out.contiguous() && out_channels == spec.nchannels;
  if (spec.format.size() == 1) {
    // 8-bit: read bytes, then decode through the table (sRGB or linear scale).
    std::vector<uint8_t> raw(pixels * spec.nchannels);
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UINT8, raw.data()))
      ThrowInput(path, 0, "truncated or corrupt image: " + in->geterror());
    std::vector<uint8_t> mapped;
    const uint8_t* src = raw.data();
    if (out_channels != spec.nchannels) {
      mapped.resize(pixels * out_channels);
      Remap<uint8_t, int>(raw.data(), spec.nchannels, mapped.data(), out_channels, pixels);
      src = mapped.data();
    }
    const uint16_t* table = SrgbToLinearU16Table();
    const bool srgb = info.transfer == Transfer::kSrgb;
    for (int y = 0; y < out.height(); ++y) {
      uint16_t* row = out.row(y);
      const uint8_t* s = src + std::size_t(y) * out.width() * out_channels;
      for (int i = 0; i < out.width() * out_channels; ++i) row[i] = srgb ? table[s[i]] : uint16_t(s[i] * 257);
    }
  } else {
    std::vector<uint16_t> raw;
    uint16_t* target = direct ? out.data() : nullptr;
    if (!direct) {
      raw.resize(pixels * spec.nchannels);
      target = raw.data();
    }
    // OIIO converts float → uint16 with clamping to [0,1].
    if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UINT16, target))
      ThrowInput(path, 0, "truncated or corrupt image: " + in->geterror());
    if (!direct) {
      std::vector<uint16_t> mapped(pixels * out_channels);
      Remap<uint16_t, uint32_t>(raw.data(), spec.nchannels, mapped.data(), out_channels, pixels);
      for (int y = 0; y < out.height(); ++y)
        std::copy_n(mapped.data() + std::size_t(y) * out.width() * out_channels, out.width() * out_channels, out.row(y));
    }
    if (info.transfer == Transfer::kSrgb) {
      for (int y = 0; y < out.height(); ++y) {
        uint16_t* row = out.row(y);
        for (int i = 0; i < out.width() * out_channels; ++i)
          row[i] = static_cast<uint16_t>(std::lround(SrgbToLinear(row[i] / 65535.0f) * 65535.0f));
      }
    }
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
