#pragma once
// The material file: one OpenEXR image ("photorig.material/1", docs/formats.md) holding the
// per-pixel maps as named float channels and, as header metadata, the model name, its global
// parameters (JSON) and provenance (JSON). fit/ writes it; render, eval and viewer/ read it.
//
// Channel names follow "<map>.<component>", e.g. "s.R.x", "normal.x", "mask", "cond".
// The model decides which maps exist; fit/ documents each model's layout.

#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/image.h"

namespace photorig::core {

inline constexpr const char* kMaterialFormat = "photorig.material/1";

class Material {
 public:
  Material() = default;
  Material(int width, int height, std::vector<std::string> channel_names);

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return static_cast<int>(names_.size()); }
  const std::vector<std::string>& channel_names() const { return names_; }

  // Index of a channel, or -1.
  int FindChannel(const std::string& name) const;
  // Index of a required channel; InputError naming the file (source()) when absent.
  int RequireChannel(const std::string& name) const;

  float* data() { return pixels_.data(); }
  const float* data() const { return pixels_.data(); }
  float& at(int x, int y, int c) { return pixels_[(std::size_t(y) * width_ + x) * names_.size() + c]; }
  float at(int x, int y, int c) const { return pixels_[(std::size_t(y) * width_ + x) * names_.size() + c]; }
  ImageView<const float> view() const { return {pixels_.data(), width_, height_, channels()}; }

  std::string model;                                     // e.g. "phong+srf", "ptm", "hsh2"
  nlohmann::json params = nlohmann::json::object();      // global parameters of the model
  nlohmann::json provenance = nlohmann::json::object();  // dataset, options, version, time
  std::filesystem::path source;                          // file it was read from (messages)

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<std::string> names_;
  std::vector<float> pixels_;
};

// Writes atomically as 32-bit float EXR (zip). Non-finite samples are a bug (CHECK).
void WriteMaterial(const std::filesystem::path& path, const Material& material);

// InputError naming the file for a missing, truncated or foreign (non-photorig) EXR.
Material ReadMaterial(const std::filesystem::path& path);

// The photorig:* header attributes of a material EXR: photorig:format must be
// kMaterialFormat; photorig:params and photorig:provenance JSON objects (absent = {}). An
// InputError names `path` and the attribute at fault. ReadMaterial's header step (fuzzed).
struct MaterialHeader {
  std::string model;
  nlohmann::json params;
  nlohmann::json provenance;
};
MaterialHeader ParseMaterialHeader(const std::map<std::string, std::string>& attributes,
                                   const std::filesystem::path& path);

}  // namespace photorig::core
