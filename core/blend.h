#pragma once
// The blend material (model "blend", docs/model-selection.md "The blend"): a weighted sum of
// one to three other models' predictions, f = Σ_k w_k f_k, with w_k >= 0 and Σ w_k = 1 chosen
// by cross-validated stacking (fit/select.cpp, BuildBlend; one part where `--model blend` found
// no sum that scored better). On disk it is one material file: the shared channels mask,
// normal.x|y|z, then every part's own channels (its catalogue layout, core/material_model.h)
// under the prefix "b<k>."; params "blend" lists the parts in order,
// each with its model, weight, lobe fit and its own params (docs/formats.md, "blend").
// Renderers split it into its parts and sum their renderings (fit::Reconstructor,
// viewer::Renderer).

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/material.h"
#include "core/material_model.h"

namespace photorig::core {

inline constexpr int kMaxBlendParts = 3;

struct BlendPart {
  MaterialModel model = MaterialModel::kPhongSrf;
  double weight = 0;
  std::string lobe_fit;  // "paper", "pooled" or "" (as the fit's options gave it)
};

// "b0.s.R.x" for part 0's "s.R.x".
std::string BlendChannel(int part, const std::string& channel);

// [{model, weight, lobe_fit ("given" where empty)}, ...]: the parts as the material's params,
// the fit report and the selection's table name them.
nlohmann::json BlendPartsJson(const std::vector<BlendPart>& parts);
// Bytes per pixel of a blend of `parts`: the shared mask and normals once, every part's others.
int BlendBytesPerPixel(const std::vector<BlendPart>& parts);

// One material from its parts (1 .. kMaxBlendParts): every part the same size, none a blend; weights >= 0, finite,
// summing to 1 (within 1e-6). Mask and normals are part 0's; params "view", "camera" and
// "light_model" too. CHECKs its preconditions (the fit's own output).
Material MakeBlendMaterial(const std::vector<Material>& parts, const std::vector<BlendPart>& spec);

// The parts of a blend material, each a whole material of its model (sharing the blend's mask
// and normals), and their spec. InputError naming material.source for a malformed blend (a
// part that is unknown, a blend itself, missing channels, bad or non-normalised weights,
// none or more than kMaxBlendParts parts).
std::vector<Material> SplitBlendMaterial(const Material& blend, std::vector<BlendPart>* spec);

}  // namespace photorig::core
