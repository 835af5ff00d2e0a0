#pragma once
// Synthetic materials for the viewer tests: every model, flat or per-pixel normals, with or
// without a perspective camera, deterministic pseudo-random maps (no data files needed).

#include <algorithm>
#include <cmath>
#include <random>
#include <string>

#include "core/blend.h"
#include "core/blinn_phong.h"
#include "core/image.h"
#include "core/material.h"
#include "core/material_model.h"
#include "core/ward.h"
#include "viewer/material_layout.h"

namespace photorig::viewer::testing {

struct SyntheticOptions {
  Model model = Model::kPhongSrf;
  int width = 48;
  int height = 32;
  bool flat = true;     // every normal (0,0,1); else a bumpy normal field
  bool camera = false;  // add a perspective "camera" to the params
  bool holes = true;    // a few unmasked pixels
  unsigned seed = 7;
};

inline core::Material MakeMaterial(const SyntheticOptions& o) {
  if (core::IsBlend(o.model)) {  // 0.6 phong+srf + 0.4 ptm-lrgb, both made with these options
    SyntheticOptions a = o, b = o;
    a.model = Model::kPhongSrf;
    b.model = Model::kPtmLrgb;
    b.seed = o.seed + 1;
    return core::MakeBlendMaterial({MakeMaterial(a), MakeMaterial(b)},
                                   {{Model::kPhongSrf, 0.6, ""}, {Model::kPtmLrgb, 0.4, ""}});
  }
  std::vector<std::string> names = {"mask", "normal.x", "normal.y", "normal.z"};
  for (const auto& n : CoefficientChannels(o.model)) names.push_back(n);
  if (o.model == Model::kPhongSrf) names.push_back("cond");
  core::Material m(o.width, o.height, names);
  m.model = ModelName(o.model);
  std::mt19937 rng(o.seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  const int coefs = static_cast<int>(CoefficientChannels(o.model).size());
  for (int y = 0; y < o.height; ++y) {
    for (int x = 0; x < o.width; ++x) {
      m.at(x, y, 0) = (o.holes && (x * 7 + y * 3) % 23 == 0) ? 0.0f : 1.0f;
      float n[3] = {0, 0, 1};
      if (!o.flat) {
        n[0] = 0.5f * std::sin(0.4f * x) + 0.1f * u(rng);
        n[1] = 0.5f * std::cos(0.3f * y) + 0.1f * u(rng);
        n[2] = 1.0f;
        const float len = std::sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (float& c : n) c /= len;
      }
      for (int a = 0; a < 3; ++a) m.at(x, y, 1 + a) = n[a];
      for (int i = 0; i < coefs; ++i) {
        float v = 0;
        switch (o.model) {
          case Model::kPhongSrf:
            v = 0.15f * u(rng);
            break;
          case Model::kPtm:
            v = (i % 6 == 5) ? 0.4f + 0.1f * u(rng) : 0.2f * u(rng);
            break;
          case Model::kPtmLrgb:
            v = i < 6 ? ((i == 5) ? 0.6f : 0.2f * u(rng)) : 0.5f + 0.4f * u(rng);
            break;
          case Model::kLambert:
            v = 0.6f + 0.3f * u(rng);
            break;
          case Model::kPhongSrfAlbedo:
            v = (i % 4 == 3) ? 0.3f + 0.1f * u(rng) : 0.15f * u(rng);
            break;
          case Model::kPhongSrf2:
            v = 0.15f * u(rng);
            break;
          case Model::kWardSrf:
            v = 0.15f * u(rng);
            break;
          case Model::kMultiPhongSrf:
            v = i < 9 ? 0.15f * u(rng) : float((x + 2 * y) % 3);
            break;
          default:
            v = (i % core::LinearTerms(o.model) == 0) ? 1.0f + 0.2f * u(rng) : 0.3f * u(rng);
            break;
        }
        m.at(x, y, 4 + i) = v;
      }
      if (o.model == Model::kPhongSrf) m.at(x, y, 4 + coefs) = 1.0f + std::abs(u(rng));
    }
  }
  m.params = {{"view", {0, 0, 1}}, {"light_model", "directional"}};
  if (core::UsesLobe(o.model)) {
    m.params["kd"] = {0.55, 0.45, 0.35};
    m.params["ks"] = {0.30, 0.35, 0.40};
    m.params["n"] = {12.0, 25.0, 60.0};
    m.params["lobe"] = true;
  }
  if (o.model == Model::kWardSrf)
    m.params["ward"] = {
        {"kd", {0.45, 0.40, 0.30}}, {"ks", {0.5, 0.6, 0.7}}, {"alpha_x", 0.35}, {"alpha_y", 0.12}, {"phi_rad", 0.6}};
  if (o.model == Model::kMultiPhongSrf)
    m.params["lobes"] = {
        {{"kd", {0.55, 0.45, 0.35}}, {"ks", {0.3, 0.35, 0.4}}, {"n", {12.0, 25.0, 60.0}}, {"lobe", true}},
        {{"kd", {0.2, 0.5, 0.3}}, {"ks", {0.6, 0.5, 0.4}}, {"n", {80.0, 80.0, 80.0}}, {"lobe", true}},
        {{"kd", {0.7, 0.2, 0.1}}, {"ks", {0.1, 0.1, 0.1}}, {"n", {4.0, 4.0, 4.0}}, {"lobe", true}}};
  if (o.camera) {
    // Looking straight down from 300 mm, slightly off-centre principal point.
    m.params["camera"] = {
        {"fx", 60.0},
        {"fy", 62.0},
        {"cx", o.width * 0.45},
        {"cy", o.height * 0.55},
        {"cam_from_sample", {{"rotation", {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}}}, {"translation_mm", {0, 0, 300}}}}};
  }
  m.provenance = {{"generator", "tests/viewer/synthetic.h"}};
  return m;
}

// The CPU reference for a directional light, written from core/blinn_phong.h and the bases of
// core/material_model.h; 0 off the mask; linear RGB.
inline core::Image ReferenceRender(const core::Material& m, const std::array<float, 3>& light_in,
                                   const std::optional<std::array<float, 3>>& view_in) {
  const Model model = *ParseModelName(m.model);
  if (core::IsBlend(model)) {  // Σ_k w_k (part k's reference render)
    std::vector<core::BlendPart> spec;
    const std::vector<core::Material> parts = core::SplitBlendMaterial(m, &spec);
    core::Image out(m.width(), m.height(), 3, 0.0f);
    for (std::size_t k = 0; k < parts.size(); ++k) {
      const core::Image part = ReferenceRender(parts[k], light_in, view_in);
      for (std::size_t i = 0; i < out.size(); ++i) out.data()[i] += float(spec[k].weight) * part.data()[i];
    }
    return out;
  }
  PackOptions po;
  const PackedMaterial p = PackMaterial(m, po);
  auto norm = [](std::array<float, 3> v) {
    const float n = std::sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    return std::array<float, 3>{v[0] / n, v[1] / n, v[2] / n};
  };
  const auto l = norm(light_in);
  core::Image out(m.width(), m.height(), 3, 0.0f);
  const int coefs = p.coefficients;
  float basis[9] = {};
  core::LightBasis(model, l.data(), basis);
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      if (!(m.at(x, y, 0) > 0.5f)) continue;
      std::array<float, 3> v = view_in ? norm(*view_in) : p.view;
      if (!view_in && p.camera) {
        const auto& c = *p.camera;
        const double r[3] = {(x + 0.5 - c.cx) / c.fx, (y + 0.5 - c.cy) / c.fy, 1.0};
        double s[3];
        for (int i = 0; i < 3; ++i)
          s[i] = c.sample_from_cam[i * 3] * r[0] + c.sample_from_cam[i * 3 + 1] * r[1] +
                 c.sample_from_cam[i * 3 + 2] * r[2];
        const double len = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
        v = {float(-s[0] / len), float(-s[1] / len), float(-s[2] / len)};
      }
      const float n[3] = {m.at(x, y, 1), m.at(x, y, 2), m.at(x, y, 3)};
      float a[27];
      for (int i = 0; i < coefs; ++i) a[i] = m.at(x, y, 4 + i);
      float rgb[3] = {0, 0, 0};
      if (model == Model::kWardSrf || model == Model::kMultiPhongSrf) {
        float h[3];
        core::HalfVector(l.data(), v.data(), h);
        const float nl = core::Dot3(n, l.data()), nh = core::Dot3(n, h);
        const int lab = model == Model::kMultiPhongSrf ? std::clamp(int(std::lround(a[9])), 0, 3) : 0;
        for (int c = 0; c < 3; ++c) {
          rgb[c] = model == Model::kWardSrf
                       ? core::Ward(n, l.data(), v.data(), p.lobe.kd[c], p.lobe.ks[c], p.ward[0], p.ward[1], p.ward[2])
                       : core::BlinnPhongFromCosines(nl, nh, p.lobes[lab].kd[c], p.lobes[lab].ks[c], p.lobes[lab].n[c]);
          rgb[c] = core::SrfReconstruct(rgb[c], a + 3 * c, h);
        }
      } else if (core::IsResidualModel(model)) {
        float h[3], r[6];
        core::HalfVector(l.data(), v.data(), h);
        core::ResidualBasis(model, n, l.data(), h, r);
        const float nl = core::Dot3(n, l.data()), nh = core::Dot3(n, h);
        const int k = core::LinearTerms(model);
        for (int c = 0; c < 3; ++c) {
          rgb[c] = model == Model::kLambert
                       ? 0.0f
                       : core::BlinnPhongFromCosines(nl, nh, p.lobe.kd[c], p.lobe.ks[c], p.lobe.n[c]);
          for (int j = 0; j < k; ++j) rgb[c] += a[c * k + j] * r[j];
        }
      } else if (core::UsesLobe(model)) {
        float h[3];
        core::HalfVector(l.data(), v.data(), h);
        const float nl = core::Dot3(n, l.data()), nh = core::Dot3(n, h);
        for (int c = 0; c < 3; ++c) {
          rgb[c] = core::BlinnPhongFromCosines(nl, nh, p.lobe.kd[c], p.lobe.ks[c], p.lobe.n[c]);
          if (model == Model::kPhongSrf) rgb[c] = core::SrfReconstruct(rgb[c], a + 3 * c, h);
        }
      } else if (model == Model::kPtmLrgb) {
        float lum = 0;
        for (int j = 0; j < 6; ++j) lum += a[j] * basis[j];
        for (int c = 0; c < 3; ++c) rgb[c] = a[6 + c] * lum;
      } else {
        const int k = core::LinearTerms(model);
        for (int c = 0; c < 3; ++c)
          for (int j = 0; j < k; ++j) rgb[c] += a[c * k + j] * basis[j];
      }
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = std::isfinite(rgb[c]) ? rgb[c] : 0.0f;
    }
  return out;
}

}  // namespace photorig::viewer::testing
