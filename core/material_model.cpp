#include "core/material_model.h"

#include <array>

#include "core/error.h"
#include "core/rti_basis.h"

namespace photorig::core {
namespace {

const char* const kColours[3] = {"R", "G", "B"};

// Expands one layout field (material_model.h, MaterialModelInfo) for a model with `terms`
// basis terms: patterns with "{c}" repeat per colour (colour outermost), "{j}" per term.
void ExpandLayout(std::string_view layout, int terms, std::vector<std::string>* out) {
  std::vector<std::string> patterns;
  for (std::size_t i = 0; i < layout.size();) {
    const std::size_t end = std::min(layout.find(' ', i), layout.size());
    if (end > i) patterns.emplace_back(layout.substr(i, end - i));
    i = end + 1;
  }
  auto replace = [](std::string s, const std::string& key, const std::string& value) {
    for (std::size_t at = s.find(key); at != std::string::npos; at = s.find(key, at + value.size()))
      s.replace(at, key.size(), value);
    return s;
  };
  bool per_colour = false;
  for (const auto& p : patterns) per_colour = per_colour || p.find("{c}") != std::string::npos;
  for (int c = 0; c < (per_colour ? 3 : 1); ++c)
    for (const auto& p : patterns) {
      const std::string coloured = replace(p, "{c}", kColours[c]);
      if (coloured.find("{j}") == std::string::npos) {
        out->push_back(coloured);
        continue;
      }
      for (int j = 0; j < terms; ++j) out->push_back(replace(coloured, "{j}", std::to_string(j)));
    }
}

struct Layouts {
  std::vector<std::string> all, terms, coefficients;
};

const Layouts& LayoutOf(MaterialModel model) {
  static const std::array<Layouts, kMaterialModelCount> layouts = [] {
    std::array<Layouts, kMaterialModelCount> out;
    for (const MaterialModelInfo& info : kMaterialModels) {
      Layouts& l = out[std::size_t(info.model)];
      const int terms = BasisTerms(info.basis);
      ExpandLayout(info.terms, terms, &l.terms);
      l.coefficients = l.terms;
      ExpandLayout(info.extras, terms, &l.coefficients);
      l.all = {"mask", "normal.x", "normal.y", "normal.z"};
      l.all.insert(l.all.end(), l.coefficients.begin(), l.coefficients.end());
      ExpandLayout(info.diagnostics, terms, &l.all);
      PHOTORIG_CHECK_EQ(int(l.terms.size()), (info.luminance ? 1 : 3) * terms);
    }
    return out;
  }();
  return layouts[std::size_t(model)];
}

}  // namespace

const std::vector<MaterialModel>& AllModels() {
  static const std::vector<MaterialModel> models = [] {
    std::vector<MaterialModel> out;
    for (const MaterialModelInfo& info : kMaterialModels) out.push_back(info.model);
    return out;
  }();
  return models;
}

const char* ModelName(MaterialModel model) { return ModelInfo(model).name; }

std::optional<MaterialModel> ParseModelName(std::string_view name) {
  for (const MaterialModelInfo& info : kMaterialModels)
    if (name == info.name) return info.model;
  if (name == "paper") return MaterialModel::kPhongSrf;
  return std::nullopt;
}

std::string ModelNameList(const char* separator) {
  std::string out;
  for (const MaterialModelInfo& info : kMaterialModels) out += (out.empty() ? "" : separator) + std::string(info.name);
  return out;
}

const std::vector<std::string>& MaterialChannels(MaterialModel model) { return LayoutOf(model).all; }
const std::vector<std::string>& TermChannels(MaterialModel model) { return LayoutOf(model).terms; }
const std::vector<std::string>& CoefficientChannels(MaterialModel model) { return LayoutOf(model).coefficients; }

int BytesPerPixel(MaterialModel model) {
  int bytes = 0;
  for (const std::string& name : MaterialChannels(model)) bytes += name == "label" ? 1 : 4;
  return bytes;
}

int LightBasis(Basis basis, const float* l, float* out) {
  switch (basis) {
    case Basis::kPtm:
      PtmBasis(l, out);
      return 6;
    case Basis::kHsh2:
      HshBasis(2, l, out);
      return 4;
    case Basis::kHsh3:
      HshBasis(3, l, out);
      return 9;
    default:
      return 0;
  }
}

}  // namespace photorig::core
