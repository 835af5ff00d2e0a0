#include "viewer/material_layout.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/blend.h"
#include "core/blinn_phong.h"
#include "core/error.h"
#include "core/ward.h"

namespace photorig::viewer {
namespace {

std::array<float, 3> ReadTriple(const nlohmann::json& params, const char* key, const std::string& source) {
  if (!params.contains(key) || !params[key].is_array() || params[key].size() != 3)
    core::ThrowInput(source, 0, std::string("material params: '") + key + "' must be [r,g,b]");
  std::array<float, 3> out{};
  for (int c = 0; c < 3; ++c) {
    if (!params[key][c].is_number())
      core::ThrowInput(source, 0, std::string("material params: '") + key + "' must hold numbers");
    out[c] = params[key][c].get<float>();
    if (!std::isfinite(out[c]))
      core::ThrowInput(source, 0, std::string("material params: '") + key + "' must be finite");
  }
  return out;
}

}  // namespace

bool PackOptions::IsValid(std::string* why) const {
  if (max_texture_size < 1) {
    if (why) *why = "PackOptions::max_texture_size = " + std::to_string(max_texture_size) + ", must be >= 1";
    return false;
  }
  return true;
}

std::string PackSummary::BriefReport() const {
  if (!ok) return "material not packed";
  std::ostringstream s;
  s << "packed (downsample " << downsample << ")";
  if (!message.empty()) s << ": " << message;
  return s.str();
}

namespace {

// The model's global lobe(s) from the params (fit/models.h BlinnPhongParams, WardParams,
// LobesFromJson), into out->lobe, out->ward, out->lobes.
void ReadLobes(const nlohmann::json& params, core::LobeKind lobe_kind, const std::string& source, PackedMaterial* o) {
  PackedMaterial& out = *o;
  if (lobe_kind == core::LobeKind::kBlinnPhong) {
    out.lobe.kd = ReadTriple(params, "kd", source);
    out.lobe.ks = ReadTriple(params, "ks", source);
    out.lobe.n = ReadTriple(params, "n", source);
    for (float& n : out.lobe.n) n = static_cast<float>(core::ClampExponent(double(n)));
  }
  if (lobe_kind == core::LobeKind::kWard) {  // fit/models.h WardParams
    if (!params.contains("ward") || !params["ward"].is_object())
      core::ThrowInput(source, 0, "material params: 'ward' must be an object {kd, ks, alpha_x, alpha_y, phi_rad}");
    const auto& w = params["ward"];
    out.lobe.kd = ReadTriple(w, "kd", source);
    out.lobe.ks = ReadTriple(w, "ks", source);
    for (int i = 0; i < 3; ++i) {
      const char* key = i == 0 ? "alpha_x" : (i == 1 ? "alpha_y" : "phi_rad");
      if (!w.contains(key) || !w[key].is_number() || !std::isfinite(w[key].get<double>()))
        core::ThrowInput(source, 0, std::string("material params 'ward': '") + key + "' must be a finite number");
      out.ward[i] = w[key].get<float>();
    }
    for (int i = 0; i < 2; ++i) out.ward[i] = float(core::ClampWardAlpha(double(out.ward[i])));
  }
  if (lobe_kind == core::LobeKind::kBlinnPhongPerLabel) {  // fit/models.h LobesFromJson
    if (!params.contains("lobes") || !params["lobes"].is_array() || params["lobes"].empty() ||
        params["lobes"].size() > 4)
      core::ThrowInput(source, 0, "material params: 'lobes' must be an array of 1..4 objects {kd, ks, n}");
    for (const auto& l : params["lobes"]) {
      Lobe lobe;
      lobe.kd = ReadTriple(l, "kd", source);
      lobe.ks = ReadTriple(l, "ks", source);
      lobe.n = ReadTriple(l, "n", source);
      for (float& n : lobe.n) n = static_cast<float>(core::ClampExponent(double(n)));
      if (l.contains("lobe") && l["lobe"].is_boolean() && !l["lobe"].get<bool>()) lobe.ks = {0, 0, 0};
      out.lobes.push_back(lobe);
    }
    while (out.lobes.size() < 4) out.lobes.push_back(out.lobes.back());
    out.lobe = out.lobes[0];
  }
}

}  // namespace

PackedMaterial PackMaterial(const core::Material& material, const PackOptions& options, PackSummary* summary) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const std::string source = material.source.string();
  const auto model = core::ParseModelName(material.model);
  if (!model) {
    core::ThrowInput(
        source, 0, "unknown material model '" + material.model + "' (the viewer knows " + core::ModelNameList() + ")");
  }
  if (material.width() < 1 || material.height() < 1) core::ThrowInput(source, 0, "material has no pixels");
  PackedMaterial out;
  out.model = *model;
  if (core::IsBlend(*model)) {  // each part packed as a material of its own (core/blend.h)
    std::vector<core::BlendPart> spec;
    for (const core::Material& part : core::SplitBlendMaterial(material, &spec)) {
      out.parts.push_back(PackMaterial(part, options, nullptr));
      out.weights.push_back(float(spec[out.parts.size() - 1].weight));
    }
  }
  const int mask = material.RequireChannel("mask");
  const int normal[3] = {material.RequireChannel("normal.x"), material.RequireChannel("normal.y"),
                         material.RequireChannel("normal.z")};
  const std::vector<std::string> coef_names = CoefficientChannels(*model);
  std::vector<int> coef;
  for (const auto& name : coef_names) coef.push_back(material.RequireChannel(name));
  out.coefficients = static_cast<int>(coef.size());

  const auto& params = material.params;
  out.display_encoded = params.is_object() && params.value("encoding", std::string()) == "srgb";
  ReadLobes(params, core::ModelInfo(*model).lobe, source, &out);
  if (params.contains("view") && params["view"].is_array() && params["view"].size() == 3) {
    const auto v = ReadTriple(params, "view", source);
    const float norm = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (norm > 0) out.view = {v[0] / norm, v[1] / norm, v[2] / norm};
  }
  if (params.contains("camera") && params["camera"].is_object()) {
    const auto& cam = params["camera"];
    PixelCamera c;
    try {
      c.fx = cam.at("fx").get<float>();
      c.fy = cam.at("fy").get<float>();
      c.cx = cam.at("cx").get<float>();
      c.cy = cam.at("cy").get<float>();
      const auto& r = cam.at("cam_from_sample").at("rotation");
      // sample_from_cam = cam_from_sample^T
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) c.sample_from_cam[j * 3 + i] = r.at(i).at(j).get<float>();
    } catch (const nlohmann::json::exception& e) {
      core::ThrowInput(source, 0, std::string("material params 'camera': ") + e.what());
    }
    out.camera = c;
  }

  // Downsample by powers of two until both sides fit the GL limit.
  int factor = 1;
  while ((material.width() + factor - 1) / factor > options.max_texture_size ||
         (material.height() + factor - 1) / factor > options.max_texture_size)
    factor *= 2;
  out.source_width = material.width();
  out.source_height = material.height();
  out.downsample = factor;
  out.width = (material.width() + factor - 1) / factor;
  out.height = (material.height() + factor - 1) / factor;
  std::string message;
  if (factor > 1) {
    std::ostringstream s;
    s << "material " << material.width() << "x" << material.height() << " exceeds GL_MAX_TEXTURE_SIZE "
      << options.max_texture_size << ": downsampled by " << factor << " to " << out.width << "x" << out.height;
    message = s.str();
  }

  const int planes = 1 + out.coefficient_planes();
  out.planes.assign(planes, std::vector<float>(std::size_t(out.width) * out.height * 4, 0.0f));
  std::vector<float> acc(std::size_t(4) * planes);
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      std::fill(acc.begin(), acc.end(), 0.0f);
      int count = 0;
      for (int sy = y * factor; sy < std::min(material.height(), (y + 1) * factor); ++sy) {
        for (int sx = x * factor; sx < std::min(material.width(), (x + 1) * factor); ++sx) {
          ++count;
          const float m = material.at(sx, sy, mask);
          for (int a = 0; a < 3; ++a) acc[a] += material.at(sx, sy, normal[a]);
          acc[3] += m;
          for (int i = 0; i < out.coefficients; ++i) acc[4 + i] += material.at(sx, sy, coef[i]);
          acc[4 + out.coefficients] += m;
        }
      }
      const std::size_t o = (std::size_t(y) * out.width + x) * 4;
      const float inv = 1.0f / float(count);
      if (factor > 1) {
        float norm = std::sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]);
        if (!(norm > 0)) acc[0] = acc[1] = 0, acc[2] = norm = 1;
        for (int a = 0; a < 3; ++a) out.planes[0][o + a] = acc[a] / norm;
      } else {
        for (int a = 0; a < 3; ++a) out.planes[0][o + a] = acc[a];
      }
      out.planes[0][o + 3] = acc[3] * inv;
      for (int i = 0; i <= out.coefficients; ++i)
        out.planes[1 + i / 4][o + i % 4] = acc[4 + i] * (factor > 1 ? inv : 1.0f);
    }
  }

  // Flat sample: every masked pixel carries the very same normal.
  std::optional<std::array<float, 3>> flat;
  bool is_flat = true;
  for (std::size_t i = 0; i < std::size_t(out.width) * out.height && is_flat; ++i) {
    const float* p = &out.planes[0][i * 4];
    if (!(p[3] > 0.5f)) continue;
    if (!flat) {
      flat = std::array<float, 3>{p[0], p[1], p[2]};
    } else if (p[0] != (*flat)[0] || p[1] != (*flat)[1] || p[2] != (*flat)[2]) {
      is_flat = false;
    }
  }
  if (is_flat) out.flat_normal = flat.value_or(std::array<float, 3>{0, 0, 1});

  if (summary) {
    summary->ok = true;
    summary->downsample = factor;
    summary->message = message;
  }
  return out;
}

FrameConstants ComputeFrameConstants(const PackedMaterial& material, const std::array<float, 3>& light,
                                     const std::array<float, 3>& view) {
  FrameConstants k;
  core::HalfVector(light.data(), view.data(), k.half.data());
  if (material.flat_normal && core::UsesLobe(material.model)) {
    const float nl = core::Dot3(material.flat_normal->data(), light.data());
    const float nh = core::Dot3(material.flat_normal->data(), k.half.data());
    for (int c = 0; c < 3; ++c)
      k.flat_fr[c] = core::BlinnPhongFromCosines(nl, nh, material.lobe.kd[c], material.lobe.ks[c], material.lobe.n[c]);
  }
  const core::Basis basis = core::ModelInfo(material.model).basis;
  core::LightBasis(basis, light.data(), k.basis.data());
  if (material.flat_normal)
    core::PixelBasis(basis, material.flat_normal->data(), light.data(), k.half.data(), k.basis.data());
  return k;
}

bool BenefitsFromQuantisation(const PackedMaterial& material) { return material.coefficients >= 4; }

QuantisedCoefficients QuantiseCoefficients(const PackedMaterial& material) {
  using Q = QuantisedCoefficients;
  constexpr std::uint32_t kMaxCode = (1u << Q::kBits) - 1;
  Q q;
  const int n = material.coefficients;
  q.words = std::max(1, (n + Q::kSlotsPerWord - 1) / Q::kSlotsPerWord);
  const std::size_t pixels = std::size_t(material.width) * material.height;
  auto value = [&](std::size_t p, int i) { return material.planes[1 + i / 4][p * 4 + i % 4]; };
  auto masked = [&](std::size_t p) { return value(p, n) > 0.5f; };
  q.offset.assign(std::size_t(n), 0.0f);
  q.scale.assign(std::size_t(n), 0.0f);
  for (int i = 0; i < n; ++i) {
    float lo = 0, hi = 0;
    bool any = false;
    for (std::size_t p = 0; p < pixels; ++p) {
      if (!masked(p)) continue;
      const float v = value(p, i);
      lo = any ? std::min(lo, v) : v;
      hi = any ? std::max(hi, v) : v;
      any = true;
    }
    q.offset[std::size_t(i)] = lo;
    q.scale[std::size_t(i)] = hi > lo ? (hi - lo) / float(kMaxCode) : 0.0f;
  }
  q.texels.assign(std::size_t(q.words), std::vector<std::uint32_t>(pixels * 4, 0u));
  for (std::size_t p = 0; p < pixels; ++p) {
    if (!masked(p)) continue;  // all codes 0 and no mask bit
    q.texels[0][p * 4 + 3] |= 1u << (126 - 96);
    for (int i = 0; i < n; ++i) {
      const float s = q.scale[std::size_t(i)];
      const float v = value(p, i);
      const std::uint32_t code =
          s > 0 ? std::uint32_t(std::clamp(std::lround((v - q.offset[std::size_t(i)]) / s), 0L, long(kMaxCode))) : 0u;
      q.max_error = std::max(q.max_error, std::abs(q.offset[std::size_t(i)] + s * float(code) - v));
      std::uint32_t* t = &q.texels[std::size_t(i / Q::kSlotsPerWord)][p * 4];
      const int bit = Q::kBits * (i % Q::kSlotsPerWord);
      t[bit / 32] |= code << (bit % 32);
      if (bit % 32 + Q::kBits > 32) t[bit / 32 + 1] |= code >> (32 - bit % 32);
    }
  }
  return q;
}

}  // namespace photorig::viewer
