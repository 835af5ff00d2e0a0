#include "core/material_writer.h"

#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <ImfStringAttribute.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <thread>

#include "core/error.h"
#include "core/exr_check.h"
#include "core/fs.h"
#include "core/material.h"

namespace photorig::core {

bool MaterialWriterOptions::IsValid(std::string* why) const {
  if (compression == "zip" || compression == "zips" || compression == "rle" || compression == "piz" ||
      compression == "none")
    return true;
  if (why) *why = "compression = '" + compression + "': expected zip, zips, rle, piz or none";
  return false;
}

namespace {

Imf::Compression ToCompression(const std::string& name) {
  if (name == "zip") return Imf::ZIP_COMPRESSION;
  if (name == "zips") return Imf::ZIPS_COMPRESSION;
  if (name == "rle") return Imf::RLE_COMPRESSION;
  if (name == "piz") return Imf::PIZ_COMPRESSION;
  return Imf::NO_COMPRESSION;
}

}  // namespace

// OpenEXR directly (not through OpenImageIO, which costs ~0.2 s of library loading at process
// start-up; core/oiio_module.h): a scanline file of FLOAT channels, the header attributes
// OIIO wrote before (photorig:* strings), chunks compressed on the machine's cores.
// Member order matters: the OpenEXR writer closes before the temporary file is removed.
struct MaterialWriter::Impl {
  explicit Impl(const std::filesystem::path& path) : file(path) {}
  AtomicFile file;
  std::function<void(int, int, const float*, float*)> preview;
  std::vector<float> rgb;
  std::unique_ptr<Imf::OutputFile> out;
};

MaterialWriter::MaterialWriter(const std::filesystem::path& path, int width, int height,
                               std::vector<std::string> channel_names, const std::string& model,
                               const nlohmann::json& params, const nlohmann::json& provenance,
                               const MaterialWriterOptions& options)
    : path_(path), width_(width), height_(height), names_(std::move(channel_names)) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  PHOTORIG_CHECK_GT(width, 0);
  PHOTORIG_CHECK_GT(height, 0);
  PHOTORIG_CHECK(!names_.empty());
  Imf::Header header(width, height);
  header.compression() = ToCompression(options.compression);
  for (const std::string& name : names_) header.channels().insert(name, Imf::Channel(Imf::FLOAT));
  std::size_t distinct = 0;
  for (auto it = header.channels().begin(); it != header.channels().end(); ++it) ++distinct;
  PHOTORIG_CHECK_EQ(distinct, names_.size());  // channel names are unique
  if (options.preview) {
    for (const char* c : {"R", "G", "B"}) {
      PHOTORIG_CHECK(header.channels().findChannel(c) == nullptr);
      header.channels().insert(c, Imf::Channel(Imf::FLOAT));
    }
  }
  header.insert("photorig:format", Imf::StringAttribute(kMaterialFormat));
  header.insert("photorig:model", Imf::StringAttribute(model));
  header.insert("photorig:params", Imf::StringAttribute(params.dump()));
  header.insert("photorig:provenance", Imf::StringAttribute(provenance.dump()));
  impl_ = std::make_unique<Impl>(path);
  impl_->preview = options.preview;
  try {
    const int threads = std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    impl_->out = std::make_unique<Imf::OutputFile>(impl_->file.temp_path().c_str(), header, threads);
  } catch (const std::exception& e) {
    ThrowErrno("write " + path.string() + ": " + e.what(), EIO);
  }
}

MaterialWriter::~MaterialWriter() = default;

void MaterialWriter::WriteRows(int rows, const float* data) {
  PHOTORIG_CHECK(impl_ && impl_->out);
  PHOTORIG_CHECK_GE(rows, 0);
  PHOTORIG_CHECK_LE(next_row_ + rows, height_);
  if (rows == 0) return;
  const std::size_t n = std::size_t(rows) * width_ * names_.size();
  for (std::size_t i = 0; i < n; ++i) PHOTORIG_CHECK(std::isfinite(data[i]));
  // Slices addressed so that row y of the file is at base + y · row_bytes (OpenEXR's
  // convention), base being `data` moved back by next_row_ rows.
  const std::size_t pixel_bytes = sizeof(float) * names_.size();
  const std::size_t row_bytes = pixel_bytes * std::size_t(width_);
  const uintptr_t base = reinterpret_cast<uintptr_t>(data) - uintptr_t(next_row_) * row_bytes;
  Imf::FrameBuffer fb;
  for (std::size_t c = 0; c < names_.size(); ++c)
    fb.insert(names_[c],
              Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(base + c * sizeof(float)), pixel_bytes, row_bytes));
  if (impl_->preview) {
    impl_->rgb.assign(std::size_t(rows) * width_ * 3, 0.0f);
    impl_->preview(next_row_, rows, data, impl_->rgb.data());
    for (float& v : impl_->rgb)
      if (!std::isfinite(v)) v = 0.0f;
    const uintptr_t rgb_base =
        reinterpret_cast<uintptr_t>(impl_->rgb.data()) - uintptr_t(next_row_) * sizeof(float) * 3 * width_;
    for (int c = 0; c < 3; ++c)
      fb.insert(std::string(1, "RGB"[c]), Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(rgb_base + c * sizeof(float)),
                                                     sizeof(float) * 3, sizeof(float) * 3 * width_));
  }
  try {
    impl_->out->setFrameBuffer(fb);
    impl_->out->writePixels(rows);
  } catch (const std::exception& e) {
    ThrowErrno("write " + path_.string() + ": " + e.what(), EIO);
  }
  next_row_ += rows;
}

void MaterialWriter::Commit() {
  PHOTORIG_CHECK(impl_ && impl_->out);
  PHOTORIG_CHECK_EQ(next_row_, height_);
  try {
    impl_->out.reset();  // the destructor writes the line offsets and closes the file
  } catch (const std::exception& e) {
    ThrowErrno("write " + path_.string() + ": " + e.what(), EIO);
  }
  impl_->file.Commit();
}

struct MaterialRowReader::Impl {
  std::unique_ptr<Imf::InputFile> in;
  int y_min = 0, x_min = 0;
};

MaterialRowReader::MaterialRowReader(const std::filesystem::path& path, std::vector<std::string> channel_names)
    : impl_(std::make_unique<Impl>()), path_(path), names_(std::move(channel_names)) {
  PHOTORIG_CHECK(!names_.empty());
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) ThrowInput(path, 0, "not found, or not a regular file");
  CheckExrHeader(path);
  try {
    impl_->in = std::make_unique<Imf::InputFile>(path.c_str(), 1);
  } catch (const std::exception& e) {
    ThrowInput(path, 0, std::string("not a readable EXR file: ") + e.what());
  }
  const Imf::Header& h = impl_->in->header();
  const Imath::Box2i dw = h.dataWindow();
  width_ = dw.max.x - dw.min.x + 1;
  height_ = dw.max.y - dw.min.y + 1;
  impl_->x_min = dw.min.x, impl_->y_min = dw.min.y;
  if (width_ <= 0 || height_ <= 0) ThrowInput(path, 0, "empty data window");
  for (const std::string& name : names_) {
    const Imf::Channel* c = h.channels().findChannel(name);
    if (c == nullptr) ThrowInput(path, 0, "no channel '" + name + "'");
    if (c->type != Imf::FLOAT || c->xSampling != 1 || c->ySampling != 1)
      ThrowInput(path, 0, "channel '" + name + "' is not a full-resolution FLOAT channel");
  }
}

MaterialRowReader::~MaterialRowReader() = default;

std::string MaterialRowReader::Attribute(const std::string& name) const {
  const auto* a = impl_->in->header().findTypedAttribute<Imf::StringAttribute>(name);
  return a ? a->value() : std::string();
}

void MaterialRowReader::ReadRows(int rows, float* data) {
  PHOTORIG_CHECK_GE(rows, 0);
  PHOTORIG_CHECK_LE(next_row_ + rows, height_);
  if (rows == 0) return;
  const std::size_t pixel_bytes = sizeof(float) * names_.size();
  const std::size_t row_bytes = pixel_bytes * std::size_t(width_);
  // Row y (file coordinates) of the band lands at base + y · row_bytes.
  const int y0 = impl_->y_min + next_row_;
  const uintptr_t base =
      reinterpret_cast<uintptr_t>(data) - uintptr_t(y0) * row_bytes - uintptr_t(impl_->x_min) * pixel_bytes;
  Imf::FrameBuffer fb;
  for (std::size_t c = 0; c < names_.size(); ++c)
    fb.insert(names_[c],
              Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(base + c * sizeof(float)), pixel_bytes, row_bytes));
  try {
    impl_->in->setFrameBuffer(fb);
    impl_->in->readPixels(y0, y0 + rows - 1);
  } catch (const std::exception& e) {
    ThrowInput(path_, 0, std::string("truncated or corrupt EXR: ") + e.what());
  }
  next_row_ += rows;
}

}  // namespace photorig::core
