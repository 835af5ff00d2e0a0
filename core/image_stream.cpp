#include "core/image_stream.h"

#include <cstdio>
// jpeglib.h needs FILE and size_t declared before it.
#include <jerror.h>
#include <jpeglib.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <csetjmp>
#include <cstring>
#include <fstream>
#include <mutex>
#include <vector>

#include "core/error.h"
#include "core/exr_check.h"
#include "core/log.h"
#include "core/oiio_module.h"

namespace photorig::core {

namespace {

// --- libjpeg with setjmp error recovery -------------------------------------------------------
// libjpeg reports fatal errors through error_exit, which must not return: it longjmps back to
// the setjmp of the C-style helper below that called into the library (no C++ object with a
// destructor lives between the two). Warnings are ignored except a premature end of data,
// which is a truncated file.

struct JpegError {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
  bool truncated;
};

extern "C" void OnJpegError(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}

extern "C" void OnJpegMessage(j_common_ptr cinfo, int level) {
  auto* e = reinterpret_cast<JpegError*>(cinfo->err);
  if (level < 0 && cinfo->err->msg_code == JWRN_JPEG_EOF) e->truncated = true;
}

struct JpegState {
  jpeg_decompress_struct cinfo;
  JpegError err;
  std::FILE* file = nullptr;
  bool created = false;
};

bool JpegOpenHeader(JpegState* s) {
  s->cinfo.err = jpeg_std_error(&s->err.pub);
  s->err.pub.error_exit = OnJpegError;
  s->err.pub.emit_message = OnJpegMessage;
  s->err.truncated = false;
  s->err.message[0] = 0;
  if (setjmp(s->err.jump)) return false;
  jpeg_create_decompress(&s->cinfo);
  s->created = true;
  jpeg_stdio_src(&s->cinfo, s->file);
  jpeg_read_header(&s->cinfo, TRUE);
  return true;
}

bool JpegStart(JpegState* s, int denom) {
  if (setjmp(s->err.jump)) return false;
  s->cinfo.scale_num = 1;
  s->cinfo.scale_denom = static_cast<unsigned>(denom);
  s->cinfo.out_color_space = JCS_RGB;
  jpeg_start_decompress(&s->cinfo);
  return true;
}

// One row per call: no local changes after setjmp (so none can be clobbered by longjmp).
bool JpegReadRow(JpegState* s, JSAMPROW row) {
  if (setjmp(s->err.jump)) return false;
  return jpeg_read_scanlines(&s->cinfo, &row, 1) == 1;
}

bool JpegSkipRows(JpegState* s, int rows) {
  if (setjmp(s->err.jump)) return false;
  return jpeg_skip_scanlines(&s->cinfo, static_cast<JDIMENSION>(rows)) == static_cast<JDIMENSION>(rows);
}

void JpegClose(JpegState* s) {
  if (s->created) {
    if (!setjmp(s->err.jump)) jpeg_destroy_decompress(&s->cinfo);
    s->created = false;
  }
  if (s->file) std::fclose(s->file);
  s->file = nullptr;
}

// An open JPEG decoder (RAII over JpegState), or null when the file is a JPEG libjpeg cannot
// turn into RGB (CMYK/YCCK: left to OIIO).
struct Jpeg {
  JpegState state;
  ~Jpeg() { JpegClose(&state); }

  static std::unique_ptr<Jpeg> Open(const std::filesystem::path& path, int denom) {
    auto j = std::make_unique<Jpeg>();
    j->state.file = std::fopen(path.c_str(), "rb");
    if (!j->state.file) ThrowInput(path, 0, "image file not found or unreadable");
    if (!JpegOpenHeader(&j->state)) ThrowInput(path, 0, std::string("not a readable JPEG: ") + j->state.err.message);
    const J_COLOR_SPACE cs = j->state.cinfo.jpeg_color_space;
    if (cs == JCS_CMYK || cs == JCS_YCCK) return nullptr;
    if (denom == 1 && jpeg_has_multiple_scans(&j->state.cinfo)) {
      static std::once_flag once;
      std::call_once(once, [&] {
        PHOTORIG_LOG(kWarning) << path.filename().string()
                               << " is a progressive JPEG: each open one holds its whole coefficient buffer "
                                  "(about 3 bytes a pixel) while it is read in bands";
      });
    }
    if (!JpegStart(&j->state, denom)) ThrowInput(path, 0, std::string("not a readable JPEG: ") + j->state.err.message);
    return j;
  }
  void Check(const std::filesystem::path& path, bool ok) const {
    if (!ok || state.err.truncated)
      ThrowInput(path, 0,
                 std::string("truncated or corrupt image: ") +
                     (state.err.message[0] ? state.err.message : "premature end of JPEG data"));
  }
};

// 8-bit code → stored value tables, as ReadImageInto (u16) and ReadImage (float) decode.
struct ByteTables {
  std::array<uint16_t, 256> u16;
  std::array<float, 256> f32;
};

ByteTables MakeTables(bool srgb, float exposure_scale) {
  ByteTables t{};
  const uint16_t* srgb16 = SrgbToLinearU16Table();
  for (int i = 0; i < 256; ++i) {
    t.u16[i] = srgb ? srgb16[i] : static_cast<uint16_t>(i * 257);
    const float v = i / 255.0f;
    t.f32[i] = (srgb ? SrgbToLinear(v) : v) * exposure_scale;
  }
  return t;
}

bool DecideSrgb8(ReadOptions::Decode decode) { return decode != ReadOptions::Decode::kLinear; }

void CheckSize(const std::filesystem::path& path, int w, int h, int width, int height) {
  if (w != width || h != height)
    ThrowInput(path, 0,
               "image is " + std::to_string(w) + "x" + std::to_string(h) + "; expected " + std::to_string(width) + "x" +
                   std::to_string(height) + " (all images of a set must have one size)");
}

class JpegRowReader final : public ImageRowReader {
 public:
  JpegRowReader(std::filesystem::path path, std::unique_ptr<Jpeg> jpeg, const ReadOptions& read, float scale)
      : path_(std::move(path)), jpeg_(std::move(jpeg)), tables_(MakeTables(DecideSrgb8(read.decode), scale)) {
    width_ = static_cast<int>(jpeg_->state.cinfo.output_width);
    height_ = static_cast<int>(jpeg_->state.cinfo.output_height);
  }

  void Read(int rows, uint16_t* out) override { ReadAny(rows, out, tables_.u16.data()); }
  void Read(int rows, float* out) override { ReadAny(rows, out, tables_.f32.data()); }
  void Skip(int rows) override {
    PHOTORIG_CHECK_LE(next_row_ + rows, height_);
    jpeg_->Check(path_, JpegSkipRows(&jpeg_->state, rows));
    next_row_ += rows;
  }

 private:
  template <typename T>
  void ReadAny(int rows, T* out, const T* table) {
    PHOTORIG_CHECK_LE(next_row_ + rows, height_);
    const std::size_t n = std::size_t(width_) * 3;
    // Decode up to 16 rows into bytes, then map them through the table.
    constexpr int kChunk = 16;
    bytes_.resize(n * kChunk);
    for (int r = 0; r < rows; r += kChunk) {
      const int m = std::min(kChunk, rows - r);
      for (int q = 0; q < m; ++q) jpeg_->Check(path_, JpegReadRow(&jpeg_->state, bytes_.data() + std::size_t(q) * n));
      T* dst = out + std::size_t(r) * n;
      for (std::size_t i = 0; i < n * m; ++i) dst[i] = table[bytes_[i]];
    }
    next_row_ += rows;
  }

  std::filesystem::path path_;
  std::unique_ptr<Jpeg> jpeg_;
  ByteTables tables_;
  std::vector<uint8_t> bytes_;
};

// Maps file channels to RGB: grey → RGB by copy, alpha and extra channels dropped (as
// image_io's Remap with 3 output channels).
template <typename T>
void ToRgb(const T* in, int in_channels, T* out, std::size_t pixels) {
  if (in_channels == 3) {
    std::copy_n(in, pixels * 3, out);
    return;
  }
  const bool grey = in_channels < 3;
  for (std::size_t i = 0; i < pixels; ++i) {
    const T* p = in + i * in_channels;
    for (int c = 0; c < 3; ++c) out[3 * i + c] = grey ? p[0] : p[c];
  }
}

class OiioRowReader final : public ImageRowReader {
 public:
  OiioRowReader(std::filesystem::path path, const ReadOptions& read, float scale)
      : path_(std::move(path)), scale_(scale) {
    std::string err;
    CheckExrHeader(path_);
    in_ = oiio::Get().Open(path_.string(), &err);
    if (!in_) ThrowInput(path_, 0, "not a readable image (expected PNG, JPEG, TIFF or EXR): " + err);
    const oiio::Spec& spec = in_->spec();
    width_ = spec.width;
    height_ = spec.height;
    channels_ = spec.channels;
    bytes_ = spec.storage_bytes == 1;
    srgb_ = read.decode == ReadOptions::Decode::kSrgb || (read.decode == ReadOptions::Decode::kAuto && bytes_);
    tables_ = MakeTables(srgb_, scale_);
  }

  void Read(int rows, uint16_t* out) override {
    const std::size_t pixels = std::size_t(width_) * rows;
    if (bytes_) {
      raw8_.resize(pixels * channels_);
      ReadRaw(rows, oiio::PixelType::kUInt8, raw8_.data());
      rgb8_.resize(pixels * 3);
      ToRgb(raw8_.data(), channels_, rgb8_.data(), pixels);
      for (std::size_t i = 0; i < pixels * 3; ++i) out[i] = tables_.u16[rgb8_[i]];
    } else {
      raw16_.resize(pixels * channels_);
      // OIIO converts float → uint16 with clamping to [0,1], as ReadImageInto relies on.
      ReadRaw(rows, oiio::PixelType::kUInt16, raw16_.data());
      ToRgb(raw16_.data(), channels_, out, pixels);
      if (srgb_)
        for (std::size_t i = 0; i < pixels * 3; ++i)
          out[i] = static_cast<uint16_t>(std::lround(SrgbToLinear(out[i] / 65535.0f) * 65535.0f));
    }
    next_row_ += rows;
  }

  void Read(int rows, float* out) override {
    const std::size_t pixels = std::size_t(width_) * rows;
    raw32_.resize(pixels * channels_);
    ReadRaw(rows, oiio::PixelType::kFloat, raw32_.data());
    ToRgb(raw32_.data(), channels_, out, pixels);
    for (std::size_t i = 0; i < pixels * 3; ++i) {
      float v = srgb_ ? SrgbToLinear(out[i]) : out[i];
      if (!std::isfinite(v)) ThrowInput(path_, 0, "image holds non-finite samples (NaN or Inf)");
      out[i] = v * scale_;
    }
    next_row_ += rows;
  }

  void Skip(int rows) override {
    // Scanline formats decode sequentially anyway; read into scratch.
    PHOTORIG_CHECK_LE(next_row_ + rows, height_);
    raw32_.resize(std::size_t(width_) * channels_);
    for (int r = 0; r < rows; ++r) {
      if (!in_->ReadRows(next_row_, next_row_ + 1, oiio::PixelType::kFloat, raw32_.data()))
        ThrowInput(path_, 0, "truncated or corrupt image: " + in_->error());
      ++next_row_;
    }
  }

 private:
  void ReadRaw(int rows, oiio::PixelType type, void* data) {
    PHOTORIG_CHECK_LE(next_row_ + rows, height_);
    if (!in_->ReadRows(next_row_, next_row_ + rows, type, data))
      ThrowInput(path_, 0, "truncated or corrupt image: " + in_->error());
  }

  std::filesystem::path path_;
  std::unique_ptr<oiio::Input> in_;
  float scale_ = 1.0f;
  int channels_ = 0;
  bool bytes_ = false;
  bool srgb_ = false;
  ByteTables tables_{};
  std::vector<uint8_t> raw8_, rgb8_;
  std::vector<uint16_t> raw16_;
  std::vector<float> raw32_;
};

}  // namespace

bool IsJpegFile(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  unsigned char magic[3] = {0, 0, 0};
  f.read(reinterpret_cast<char*>(magic), 3);
  return f.gcount() == 3 && magic[0] == 0xFF && magic[1] == 0xD8 && magic[2] == 0xFF;
}

bool ReadJpegHeader(const std::filesystem::path& path, int* width, int* height, int* channels) {
  JpegState state;
  state.file = std::fopen(path.c_str(), "rb");
  if (!state.file) return false;
  const bool ok = JpegOpenHeader(&state);
  const J_COLOR_SPACE cs = state.cinfo.jpeg_color_space;
  const bool usable = ok && cs != JCS_CMYK && cs != JCS_YCCK && cs != JCS_UNKNOWN &&
                      (state.cinfo.num_components == 1 || state.cinfo.num_components == 3);
  if (usable) {
    *width = static_cast<int>(state.cinfo.image_width);
    *height = static_cast<int>(state.cinfo.image_height);
    *channels = state.cinfo.num_components;
  }
  JpegClose(&state);
  return usable;
}

std::unique_ptr<ImageRowReader> ImageRowReader::Open(const std::filesystem::path& path, const ReadOptions& read,
                                                     int width, int height, StackStorage storage,
                                                     float exposure_scale) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) ThrowInput(path, 0, "image file not found");
  // 16-bit storage carries no exposure scale (as LoadStack).
  const float scale = storage == StackStorage::kFloat ? exposure_scale : 1.0f;
  std::unique_ptr<ImageRowReader> reader;
  if (IsJpegFile(path)) {
    if (auto jpeg = Jpeg::Open(path, 1)) reader = std::make_unique<JpegRowReader>(path, std::move(jpeg), read, scale);
  }
  if (!reader) reader = std::make_unique<OiioRowReader>(path, read, scale);
  CheckSize(path, reader->width(), reader->height(), width, height);
  return reader;
}

bool ReadImageReduced(const std::filesystem::path& path, const ReadOptions& read, int width, int height, int factor,
                      StackStorage storage, float exposure_scale, uint16_t* out_u16, float* out_f32, bool jpeg_dct) {
  PHOTORIG_CHECK(factor == 1 || factor == 2 || factor == 4 || factor == 8);
  PHOTORIG_CHECK((storage == StackStorage::kUInt16) == (out_u16 != nullptr));
  PHOTORIG_CHECK((storage == StackStorage::kFloat) == (out_f32 != nullptr));
  const int rw = (width + factor - 1) / factor, rh = (height + factor - 1) / factor;
  const float scale = storage == StackStorage::kFloat ? exposure_scale : 1.0f;
  if (factor > 1 && jpeg_dct && IsJpegFile(path)) {
    if (auto jpeg = Jpeg::Open(path, factor)) {
      // The decoder's scaled size must be the block grid of the full image.
      const int full_w = static_cast<int>(jpeg->state.cinfo.image_width);
      const int full_h = static_cast<int>(jpeg->state.cinfo.image_height);
      CheckSize(path, full_w, full_h, width, height);
      PHOTORIG_CHECK_EQ(static_cast<int>(jpeg->state.cinfo.output_width), rw);
      PHOTORIG_CHECK_EQ(static_cast<int>(jpeg->state.cinfo.output_height), rh);
      JpegRowReader reader(path, std::move(jpeg), read, scale);
      if (out_u16)
        reader.Read(rh, out_u16);
      else
        reader.Read(rh, out_f32);
      return true;
    }
  }
  // Box means of the full-resolution rows, in linear space.
  auto reader = ImageRowReader::Open(path, read, width, height, storage, exposure_scale);
  std::vector<double> sums(std::size_t(rw) * 3);
  std::vector<int> counts(rw);
  std::vector<uint16_t> row16(out_u16 ? std::size_t(width) * 3 : 0);
  std::vector<float> row32(out_f32 ? std::size_t(width) * 3 : 0);
  for (int ry = 0; ry < rh; ++ry) {
    std::fill(sums.begin(), sums.end(), 0.0);
    std::fill(counts.begin(), counts.end(), 0);
    const int y1 = std::min(height, (ry + 1) * factor);
    for (int y = ry * factor; y < y1; ++y) {
      if (out_u16)
        reader->Read(1, row16.data());
      else
        reader->Read(1, row32.data());
      for (int x = 0; x < width; ++x) {
        const int rx = x / factor;
        for (int c = 0; c < 3; ++c) sums[3 * rx + c] += out_u16 ? double(row16[3 * x + c]) : double(row32[3 * x + c]);
        ++counts[rx];
      }
    }
    for (int rx = 0; rx < rw; ++rx)
      for (int c = 0; c < 3; ++c) {
        const double m = sums[3 * rx + c] / std::max(1, counts[rx]);
        const std::size_t i = (std::size_t(ry) * rw + rx) * 3 + c;
        if (out_u16)
          out_u16[i] = static_cast<uint16_t>(std::clamp(std::lround(m), 0L, 65535L));
        else
          out_f32[i] = static_cast<float>(m);
      }
  }
  return false;
}

}  // namespace photorig::core
