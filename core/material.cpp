#include "core/material.h"

#include <OpenImageIO/imageio.h>

#include <cmath>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"

namespace photorig::core {
namespace OIIO = OIIO_NAMESPACE;

Material::Material(int width, int height, std::vector<std::string> channel_names)
    : width_(width), height_(height), names_(std::move(channel_names)),
      pixels_(std::size_t(width) * height * names_.size(), 0.0f) {
  PHOTORIG_CHECK_GT(width, 0);
  PHOTORIG_CHECK_GT(height, 0);
  PHOTORIG_CHECK(!names_.empty());
}

int Material::FindChannel(const std::string& name) const {
  for (std::size_t i = 0; i < names_.size(); ++i) {
    if (names_[i] == name) return static_cast<int>(i);
  }
  return -1;
}

int Material::RequireChannel(const std::string& name) const {
  const int c = FindChannel(name);
  if (c < 0) {
    throw InputError(InputLocation{source.string(), 0, 0, name},
                     "material of model '" + model + "' lacks channel '" + name + "'");
  }
  return c;
}

void WriteMaterial(const std::filesystem::path& path, const Material& m) {
  for (std::size_t i = 0; i < std::size_t(m.width()) * m.height() * m.channels(); ++i)
    PHOTORIG_CHECK(std::isfinite(m.data()[i]));
  OIIO::ImageSpec spec(m.width(), m.height(), m.channels(), OIIO::TypeDesc::FLOAT);
  spec.channelnames = m.channel_names();
  spec.alpha_channel = -1;
  spec.attribute("compression", "zip");
  spec.attribute("photorig:format", kMaterialFormat);
  spec.attribute("photorig:model", m.model);
  spec.attribute("photorig:params", m.params.dump());
  spec.attribute("photorig:provenance", m.provenance.dump());
  AtomicFile file(path);
  auto out = OIIO::ImageOutput::create("openexr");
  if (!out) ThrowErrno("no OpenEXR writer in OpenImageIO", ENOSYS);
  if (!out->open(file.temp_path().string(), spec)) ThrowErrno("write " + path.string() + ": " + out->geterror(), EIO);
  if (!out->write_image(OIIO::TypeDesc::FLOAT, m.data()) || !out->close())
    ThrowErrno("write " + path.string() + ": " + out->geterror(), EIO);
  file.Commit();
}

Material ReadMaterial(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) ThrowInput(path, 0, "material file not found");
  auto in = OIIO::ImageInput::open(path.string());
  if (!in) ThrowInput(path, 0, "not a readable image (expected a photorig material .exr): " + OIIO::geterror());
  const OIIO::ImageSpec spec = in->spec();
  const std::string format = spec.get_string_attribute("photorig:format");
  if (format != kMaterialFormat) {
    ThrowInput(path, 0, "not a photorig material (header 'photorig:format' is '" + format + "', expected '" +
                            kMaterialFormat + "'); fit one with `photorig fit`");
  }
  Material m(spec.width, spec.height, spec.channelnames);
  m.source = path;
  m.model = spec.get_string_attribute("photorig:model");
  try {
    m.params = nlohmann::json::parse(spec.get_string_attribute("photorig:params", "{}"));
    m.provenance = nlohmann::json::parse(spec.get_string_attribute("photorig:provenance", "{}"));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(InputLocation{path.string(), 0, 0, "photorig:params"}, std::string("corrupt header JSON: ") + e.what());
  }
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::FLOAT, m.data()))
    ThrowInput(path, 0, "truncated or corrupt material: " + in->geterror());
  for (std::size_t i = 0; i < std::size_t(m.width()) * m.height() * m.channels(); ++i) {
    if (!std::isfinite(m.data()[i])) ThrowInput(path, 0, "material holds non-finite values");
  }
  return m;
}

}  // namespace photorig::core
