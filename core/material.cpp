#include "core/material.h"

#include <cmath>

#include "core/error.h"
#include "core/exr_check.h"
#include "core/fs.h"
#include "core/json_util.h"
#include "core/material_writer.h"
#include "core/oiio_module.h"

namespace photorig::core {

Material::Material(int width, int height, std::vector<std::string> channel_names)
    : width_(width),
      height_(height),
      names_(std::move(channel_names)),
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
  // OpenEXR directly (core/material_writer.cpp), zip-compressed, in one call.
  MaterialWriter writer(path, m.width(), m.height(), m.channel_names(), m.model, m.params, m.provenance, {});
  writer.WriteRows(m.height(), m.data());
  writer.Commit();
}

MaterialHeader ParseMaterialHeader(const std::map<std::string, std::string>& attributes,
                                   const std::filesystem::path& path) {
  const auto attribute = [&](const std::string& name, const std::string& fallback) {
    const auto it = attributes.find(name);
    return it == attributes.end() ? fallback : it->second;
  };
  const std::string format = attribute("photorig:format", "");
  if (format != kMaterialFormat) {
    ThrowInput(path, 0,
               "not a photorig material (header 'photorig:format' is '" + format + "', expected '" + kMaterialFormat +
                   "'); fit one with `photorig fit`");
  }
  MaterialHeader h;
  h.model = attribute("photorig:model", "");
  // Each attribute is parsed on its own, so that an error names the one that is corrupt.
  for (const auto& [key, target] : {std::pair<const char*, nlohmann::json*>{"photorig:params", &h.params},
                                    std::pair<const char*, nlohmann::json*>{"photorig:provenance", &h.provenance}}) {
    try {
      *target = nlohmann::json::parse(attribute(key, "{}"));
    } catch (const nlohmann::json::exception& e) {
      throw InputError(InputLocation{path.string(), 0, 0, key},
                       std::string("corrupt header JSON (expected a JSON object): ") + e.what());
    }
    if (target->is_null()) *target = nlohmann::json::object();  // what a default Material writes
    if (!target->is_object())
      throw InputError(InputLocation{path.string(), 0, 0, key},
                       std::string("header JSON is a ") + target->type_name() + "; expected a JSON object");
  }
  return h;
}

Material ReadMaterial(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) ThrowInput(path, 0, "material file not found");
  CheckExrHeader(path);
  std::string err;
  auto in = oiio::Get().Open(path.string(), &err);
  if (!in) ThrowInput(path, 0, "not a readable image (expected a photorig material .exr): " + err);
  const oiio::Spec& spec = in->spec();
  const MaterialHeader header = ParseMaterialHeader(spec.attributes, path);
  // R, G, B are the preview a writer may add (MaterialWriterOptions::preview): not maps.
  std::vector<std::string> names;
  std::vector<int> keep;
  for (std::size_t c = 0; c < spec.channel_names.size(); ++c) {
    const std::string& n = spec.channel_names[c];
    if (n == "R" || n == "G" || n == "B") continue;
    names.push_back(n);
    keep.push_back(static_cast<int>(c));
  }
  if (names.empty()) ThrowInput(path, 0, "material holds no maps (only R, G, B)");
  Material m(spec.width, spec.height, names);
  m.source = path;
  m.model = header.model;
  m.params = header.params;
  m.provenance = header.provenance;
  if (keep.size() == spec.channel_names.size()) {
    if (!in->ReadImage(oiio::PixelType::kFloat, m.data()))
      ThrowInput(path, 0, "truncated or corrupt material: " + in->error());
  } else {
    const std::size_t all = spec.channel_names.size(), pixels = std::size_t(m.width()) * m.height();
    std::vector<float> buffer(pixels * all);
    if (!in->ReadImage(oiio::PixelType::kFloat, buffer.data()))
      ThrowInput(path, 0, "truncated or corrupt material: " + in->error());
    for (std::size_t i = 0; i < pixels; ++i)
      for (std::size_t k = 0; k < keep.size(); ++k) m.data()[i * keep.size() + k] = buffer[i * all + keep[k]];
  }
  for (std::size_t i = 0; i < std::size_t(m.width()) * m.height() * m.channels(); ++i) {
    if (!std::isfinite(m.data()[i])) ThrowInput(path, 0, "material holds non-finite values");
  }
  return m;
}

}  // namespace photorig::core
