#include "core/blend.h"

#include <cmath>

#include "core/error.h"

namespace photorig::core {
namespace {

const char* const kShared[] = {"mask", "normal.x", "normal.y", "normal.z"};

bool IsShared(const std::string& name) {
  for (const char* s : kShared)
    if (name == s) return true;
  return false;
}

}  // namespace

std::string BlendChannel(int part, const std::string& channel) { return "b" + std::to_string(part) + "." + channel; }

nlohmann::json BlendPartsJson(const std::vector<BlendPart>& parts) {
  nlohmann::json a = nlohmann::json::array();
  for (const BlendPart& p : parts)
    a.push_back(
        {{"model", ModelName(p.model)}, {"weight", p.weight}, {"lobe_fit", p.lobe_fit.empty() ? "given" : p.lobe_fit}});
  return a;
}

int BlendBytesPerPixel(const std::vector<BlendPart>& parts) {
  const int shared = BytesPerPixel(MaterialModel::kBlend);
  int bytes = shared;
  for (const BlendPart& p : parts) bytes += BytesPerPixel(p.model) - shared;
  return bytes;
}

Material MakeBlendMaterial(const std::vector<Material>& parts, const std::vector<BlendPart>& spec) {
  PHOTORIG_CHECK(!parts.empty() && int(parts.size()) <= kMaxBlendParts && parts.size() == spec.size());
  double sum = 0;
  for (const BlendPart& p : spec) {
    PHOTORIG_CHECK(std::isfinite(p.weight) && p.weight >= 0);
    PHOTORIG_CHECK(!IsBlend(p.model));
    sum += p.weight;
  }
  PHOTORIG_CHECK(std::abs(sum - 1.0) < 1e-6);
  std::vector<std::string> names(std::begin(kShared), std::end(kShared));
  std::vector<std::vector<std::pair<int, int>>> copy(parts.size());  // (source channel, target channel)
  for (std::size_t k = 0; k < parts.size(); ++k) {
    PHOTORIG_CHECK(parts[k].width() == parts[0].width() && parts[k].height() == parts[0].height());
    for (const std::string& name : MaterialChannels(spec[k].model)) {
      if (IsShared(name)) continue;
      copy[k].emplace_back(parts[k].RequireChannel(name), int(names.size()));
      names.push_back(BlendChannel(int(k), name));
    }
  }
  Material out(parts[0].width(), parts[0].height(), names);
  out.model = ModelName(MaterialModel::kBlend);
  int shared[4];
  for (int i = 0; i < 4; ++i) shared[i] = parts[0].RequireChannel(kShared[i]);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) {
      for (int i = 0; i < 4; ++i) out.at(x, y, i) = parts[0].at(x, y, shared[i]);
      for (std::size_t k = 0; k < parts.size(); ++k)
        for (const auto& [from, to] : copy[k]) out.at(x, y, to) = parts[k].at(x, y, from);
    }
  for (const char* key : {"view", "camera", "light_model"})
    if (parts[0].params.contains(key)) out.params[key] = parts[0].params[key];
  nlohmann::json list = BlendPartsJson(spec);
  for (std::size_t k = 0; k < parts.size(); ++k) list[k]["params"] = parts[k].params;
  out.params["blend"] = {{"parts", list}};
  return out;
}

std::vector<Material> SplitBlendMaterial(const Material& blend, std::vector<BlendPart>* spec_out) {
  const std::string source = blend.source.string();
  auto fail = [&](const std::string& why) { ThrowInput(source, 0, "blend material: " + why); };
  const nlohmann::json& params = blend.params;
  if (!params.is_object() || !params.contains("blend") || !params["blend"].is_object() ||
      !params["blend"].contains("parts") || !params["blend"]["parts"].is_array())
    fail("params 'blend'.'parts' missing: expected an array of {model, weight, lobe_fit, params}");
  const nlohmann::json& list = params["blend"]["parts"];
  if (list.empty() || list.size() > std::size_t(kMaxBlendParts))
    fail("params 'blend'.'parts' has " + std::to_string(list.size()) + " parts: expected 1 to " +
         std::to_string(kMaxBlendParts));
  std::vector<BlendPart> spec;
  double sum = 0;
  for (std::size_t k = 0; k < list.size(); ++k) {
    const nlohmann::json& e = list[k];
    const std::string where = "params 'blend'.'parts'[" + std::to_string(k) + "]";
    if (!e.is_object() || !e.contains("model") || !e["model"].is_string() || !e.contains("weight") ||
        !e["weight"].is_number() || !e.contains("params") || !e["params"].is_object())
      fail(where + ": expected {model: string, weight: number, params: object}");
    const auto model = ParseModelName(e["model"].get<std::string>());
    if (!model || IsBlend(*model)) fail(where + ": model '" + e["model"].get<std::string>() + "' cannot be a part");
    BlendPart p;
    p.model = *model;
    p.weight = e["weight"].get<double>();
    p.lobe_fit = e.contains("lobe_fit") && e["lobe_fit"].is_string() ? e["lobe_fit"].get<std::string>() : "";
    if (p.lobe_fit == "given") p.lobe_fit.clear();
    if (!std::isfinite(p.weight) || p.weight < 0) fail(where + ": weight must be finite and >= 0");
    sum += p.weight;
    spec.push_back(p);
  }
  if (std::abs(sum - 1.0) > 1e-4) fail("the parts' weights sum to " + std::to_string(sum) + ": expected 1");
  int shared[4];
  for (int i = 0; i < 4; ++i) shared[i] = blend.RequireChannel(kShared[i]);
  std::vector<Material> parts;
  for (std::size_t k = 0; k < spec.size(); ++k) {
    const std::vector<std::string>& names = MaterialChannels(spec[k].model);
    std::vector<int> from;
    for (const std::string& name : names)
      from.push_back(IsShared(name) ? -1 : blend.RequireChannel(BlendChannel(int(k), name)));
    Material part(blend.width(), blend.height(), names);
    part.model = ModelName(spec[k].model);
    part.params = list[k]["params"];
    part.source = blend.source;
    part.provenance = blend.provenance;
    int to_shared[4];
    for (int i = 0; i < 4; ++i) to_shared[i] = part.RequireChannel(kShared[i]);
    for (int y = 0; y < blend.height(); ++y)
      for (int x = 0; x < blend.width(); ++x) {
        for (int i = 0; i < 4; ++i) part.at(x, y, to_shared[i]) = blend.at(x, y, shared[i]);
        for (std::size_t c = 0; c < names.size(); ++c)
          if (from[c] >= 0) part.at(x, y, int(c)) = blend.at(x, y, from[c]);
      }
    parts.push_back(std::move(part));
  }
  if (spec_out) *spec_out = spec;
  return parts;
}

}  // namespace photorig::core
