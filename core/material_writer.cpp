#include "core/material_writer.h"

#include <OpenImageIO/imageio.h>

#include <cmath>

#include "core/error.h"
#include "core/fs.h"
#include "core/material.h"

namespace photorig::core {
namespace OIIO = OIIO_NAMESPACE;

bool MaterialWriterOptions::IsValid(std::string* why) const {
  if (compression == "zip" || compression == "zips" || compression == "rle" || compression == "piz" ||
      compression == "none")
    return true;
  if (why) *why = "compression = '" + compression + "': expected zip, zips, rle, piz or none";
  return false;
}

// Member order matters: the OIIO writer closes before the temporary file is removed.
struct MaterialWriter::Impl {
  explicit Impl(const std::filesystem::path& path) : file(path) {}
  AtomicFile file;
  std::unique_ptr<OIIO::ImageOutput> out;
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
  OIIO::ImageSpec spec(width, height, static_cast<int>(names_.size()), OIIO::TypeDesc::FLOAT);
  spec.channelnames = names_;
  spec.alpha_channel = -1;
  spec.attribute("compression", options.compression);
  spec.attribute("photorig:format", kMaterialFormat);
  spec.attribute("photorig:model", model);
  spec.attribute("photorig:params", params.dump());
  spec.attribute("photorig:provenance", provenance.dump());
  impl_ = std::make_unique<Impl>(path);
  impl_->out = OIIO::ImageOutput::create("openexr");
  if (!impl_->out) ThrowErrno("no OpenEXR writer in OpenImageIO", ENOSYS);
  if (!impl_->out->open(impl_->file.temp_path().string(), spec))
    ThrowErrno("write " + path.string() + ": " + impl_->out->geterror(), EIO);
}

MaterialWriter::~MaterialWriter() = default;

void MaterialWriter::WriteRows(int rows, const float* data) {
  PHOTORIG_CHECK(impl_ && impl_->out);
  PHOTORIG_CHECK_GE(rows, 0);
  PHOTORIG_CHECK_LE(next_row_ + rows, height_);
  if (rows == 0) return;
  const std::size_t n = std::size_t(rows) * width_ * names_.size();
  for (std::size_t i = 0; i < n; ++i) PHOTORIG_CHECK(std::isfinite(data[i]));
  if (!impl_->out->write_scanlines(next_row_, next_row_ + rows, 0, OIIO::TypeDesc::FLOAT, data))
    ThrowErrno("write " + path_.string() + ": " + impl_->out->geterror(), EIO);
  next_row_ += rows;
}

void MaterialWriter::Commit() {
  PHOTORIG_CHECK(impl_ && impl_->out);
  PHOTORIG_CHECK_EQ(next_row_, height_);
  if (!impl_->out->close()) ThrowErrno("write " + path_.string() + ": " + impl_->out->geterror(), EIO);
  impl_->out.reset();
  impl_->file.Commit();
}

}  // namespace photorig::core
