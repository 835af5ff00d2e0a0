#include "fit/models.h"

#include <algorithm>

#include "core/blend.h"
#include "core/blinn_phong.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/ward.h"

namespace photorig::fit {
namespace {

const char* const kChannelLetters[3] = {"R", "G", "B"};

}  // namespace

nlohmann::json BlinnPhongParams::ToJson() const { return {{"kd", kd}, {"ks", ks}, {"n", n}, {"lobe", lobe}}; }

BlinnPhongParams BlinnPhongParams::FromJson(const nlohmann::json& params, const std::string& source) {
  BlinnPhongParams p;
  auto read3 = [&](const char* key, std::array<double, 3>* out) {
    if (!params.contains(key) || !params[key].is_array() || params[key].size() != 3)
      core::ThrowInput(source, 0, std::string("material params: '") + key + "' must be [r,g,b]");
    for (int c = 0; c < 3; ++c) {
      if (!params[key][c].is_number())
        core::ThrowInput(source, 0, std::string("material params: '") + key + "' must hold numbers");
      (*out)[c] = params[key][c].get<double>();
    }
  };
  read3("kd", &p.kd);
  read3("ks", &p.ks);
  read3("n", &p.n);
  p.lobe = params.value("lobe", true);
  for (double& n : p.n) n = core::ClampExponent(n);
  return p;
}

nlohmann::json WardParams::ToJson() const {
  return {{"ward", {{"kd", kd}, {"ks", ks}, {"alpha_x", alpha_x}, {"alpha_y", alpha_y}, {"phi_rad", phi}}}};
}

WardParams WardParams::FromJson(const nlohmann::json& params, const std::string& source) {
  if (!params.contains("ward") || !params["ward"].is_object())
    core::ThrowInput(source, 0, "material params: 'ward' must be an object {kd, ks, alpha_x, alpha_y, phi_rad}");
  const auto& w = params["ward"];
  WardParams p;
  auto read3 = [&](const char* key, std::array<double, 3>* out) {
    if (!w.contains(key) || !w[key].is_array() || w[key].size() != 3)
      core::ThrowInput(source, 0, std::string("material params 'ward': '") + key + "' must be [r,g,b]");
    for (int c = 0; c < 3; ++c) {
      if (!w[key][c].is_number())
        core::ThrowInput(source, 0, std::string("material params 'ward': '") + key + "' must hold numbers");
      (*out)[c] = w[key][c].get<double>();
    }
  };
  auto read1 = [&](const char* key) {
    if (!w.contains(key) || !w[key].is_number())
      core::ThrowInput(source, 0, std::string("material params 'ward': '") + key + "' must be a number");
    return w[key].get<double>();
  };
  read3("kd", &p.kd);
  read3("ks", &p.ks);
  p.alpha_x = core::ClampWardAlpha(read1("alpha_x"));
  p.alpha_y = core::ClampWardAlpha(read1("alpha_y"));
  p.phi = read1("phi_rad");
  if (!std::isfinite(p.phi)) core::ThrowInput(source, 0, "material params 'ward': 'phi_rad' must be finite");
  return p;
}

std::vector<BlinnPhongParams> LobesFromJson(const nlohmann::json& params, const std::string& source) {
  if (!params.contains("lobes") || !params["lobes"].is_array() || params["lobes"].empty() ||
      params["lobes"].size() > std::size_t(kMaxLobes))
    core::ThrowInput(
        source, 0,
        "material params: 'lobes' must be an array of 1.." + std::to_string(kMaxLobes) + " objects {kd, ks, n, lobe}");
  std::vector<BlinnPhongParams> out;
  for (const auto& l : params["lobes"]) {
    if (!l.is_object()) core::ThrowInput(source, 0, "material params: 'lobes' entries must be objects");
    out.push_back(BlinnPhongParams::FromJson(l, source));
  }
  return out;
}

nlohmann::json LobesToJson(const std::vector<BlinnPhongParams>& lobes) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& l : lobes) a.push_back(l.ToJson());
  return {{"lobes", a}};
}

Reconstructor::Reconstructor(const core::Material& material, Output output) : material_(&material) {
  const std::string source = material.source.string();
  const auto kind = ParseModelName(material.model);
  if (!kind && material.model == "sim-truth")
    core::ThrowInput(source, 0,
                     "material model 'sim-truth' is an older `photorig simulate`'s ground truth; simulate again "
                     "(the truth is now a phong+srf+albedo material every command reads)");
  if (!kind) core::ThrowInput(source, 0, "unknown material model '" + material.model + "'");
  kind_ = *kind;
  for (const std::string& name : MaterialChannels(kind_)) material.RequireChannel(name);
  if (core::IsBlend(kind_)) {
    std::vector<core::BlendPart> spec;
    part_materials_ = std::make_shared<const std::vector<core::Material>>(core::SplitBlendMaterial(material, &spec));
    for (std::size_t k = 0; k < spec.size(); ++k) {
      parts_.emplace_back((*part_materials_)[k], Output::kStored);  // decoded once, after the sum
      weights_.push_back(float(spec[k].weight));
    }
  }
  // EXR stores channels sorted by name: every channel is looked up, no order is assumed.
  mask_ = material.RequireChannel("mask");
  for (int a = 0; a < 3; ++a) normal_[a] = material.RequireChannel(std::string("normal.") + "xyz"[a]);
  terms_ = LinearTerms(kind_);
  // Coefficients: the channels the basis multiplies (not the extras "rgb.*", "label" nor "cond").
  for (const std::string& name : core::TermChannels(kind_)) coef_.push_back(material.RequireChannel(name));
  const core::MaterialModelInfo& info = core::ModelInfo(kind_);
  switch (info.lobe) {
    case core::LobeKind::kNone:
      break;
    case core::LobeKind::kBlinnPhong:
      lobe_ = BlinnPhongParams::FromJson(material.params, source);
      break;
    case core::LobeKind::kWard:
      ward_ = WardParams::FromJson(material.params, source);
      break;
    case core::LobeKind::kBlinnPhongPerLabel:
      lobes_ = LobesFromJson(material.params, source);
      label_ = material.RequireChannel("label");
      break;
  }
  if (info.luminance)
    for (int c = 0; c < 3; ++c) rgb_[c] = material.RequireChannel(std::string("rgb.") + kChannelLetters[c]);
  const auto& params = material.params;
  // Display values: PTM and HSH read back from a web, .ptm or .rti export (fit/export/), and any
  // model fitted on 8-bit file codes (`photorig fit` with --decode linear, fit::RecordEncoding).
  display_ = params.is_object() && params.value("encoding", std::string("linear")) == "srgb";
  srgb_ = display_ && output == Output::kLinear;
  if (params.contains("view") && params["view"].is_array() && params["view"].size() == 3) {
    view_ =
        Eigen::Vector3f(params["view"][0].get<float>(), params["view"][1].get<float>(), params["view"][2].get<float>());
    if (view_.norm() > 0) view_.normalize();
  }
  if (params.contains("camera") && params["camera"].is_object()) {
    const auto& cam = params["camera"];
    try {
      fx_ = cam.at("fx").get<double>();
      fy_ = cam.at("fy").get<double>();
      cx_ = cam.at("cx").get<double>();
      cy_ = cam.at("cy").get<double>();
      const auto& r = cam.at("cam_from_sample").at("rotation");
      const auto& t = cam.at("cam_from_sample").at("translation_mm");
      for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) cam_from_sample_r_(i, j) = r.at(i).at(j).get<double>();
        cam_from_sample_t_(i) = t.at(i).get<double>();
      }
      camera_ = true;
    } catch (const nlohmann::json::exception& e) {
      core::ThrowInput(source, 0, std::string("material params 'camera': ") + e.what());
    }
  }
}

void Reconstructor::ViewAt(int x, int y, float* v) const {
  if (!camera_) {
    v[0] = view_.x(), v[1] = view_.y(), v[2] = view_.z();
    return;
  }
  // Ray through the pixel centre, in the sample frame; V points back along it to the camera.
  const Eigen::Vector3d ray_in_cam((x + 0.5 - cx_) / fx_, (y + 0.5 - cy_) / fy_, 1.0);
  const Eigen::Vector3d ray_in_sample = cam_from_sample_r_.transpose() * ray_in_cam;
  const Eigen::Vector3d vv = -ray_in_sample.normalized();
  v[0] = float(vv.x()), v[1] = float(vv.y()), v[2] = float(vv.z());
}

void Reconstructor::RenderPixel(int x, int y, const float* l, const float* v, float* rgb) const {
  RenderStored(x, y, l, v, rgb);
  if (srgb_)
    for (int c = 0; c < 3; ++c) rgb[c] = core::SrgbToLinear(std::clamp(rgb[c], 0.0f, 1.0f));
}

void Reconstructor::RenderStored(int x, int y, const float* l, const float* v, float* rgb) const {
  const float* px = &material_->data()[(std::size_t(y) * material_->width() + x) * material_->channels()];
  const core::MaterialModelInfo& info = core::ModelInfo(kind_);
  if (!parts_.empty()) {  // blend: Σ_k w_k f_k
    rgb[0] = rgb[1] = rgb[2] = 0.0f;
    for (std::size_t k = 0; k < parts_.size(); ++k) {
      float part[3];
      parts_[k].RenderPixel(x, y, l, v, part);
      for (int c = 0; c < 3; ++c) rgb[c] += weights_[k] * part[c];
    }
    return;
  }
  const float normal[3] = {px[normal_[0]], px[normal_[1]], px[normal_[2]]};
  float half[3];
  core::HalfVector(l, v, half);
  // The lobe f_r per colour (core/blinn_phong.h, core/ward.h).
  float lobe[3] = {0, 0, 0};
  switch (info.lobe) {
    case core::LobeKind::kNone:
      break;
    case core::LobeKind::kBlinnPhong: {
      const float nl = core::Dot3(normal, l);
      const float nh = core::Dot3(normal, half);
      if (!(nl > 0.0f)) break;
      // One power for the three channels when they share n (the default), as
      // core::BlinnPhongFromCosines computes it.
      const float n0 = float(lobe_.n[0]), p0 = core::ClampedPow(nh, n0);
      for (int c = 0; c < 3; ++c) {
        const float n = float(lobe_.n[c]);
        lobe[c] = float(lobe_.kd[c]) * nl + float(lobe_.ks[c]) * (n == n0 ? p0 : core::ClampedPow(nh, n));
      }
      break;
    }
    case core::LobeKind::kWard:
      WardLobe(ward_, normal, l, v, lobe);
      break;
    case core::LobeKind::kBlinnPhongPerLabel: {
      const int label = std::clamp(int(std::lround(px[label_])), 0, int(lobes_.size()) - 1);
      PhongLobe(lobes_[label], normal, l, half, lobe);
      break;
    }
  }
  // The per-pixel terms: f_c = f_r,c + Σ_j a_cj b_j.
  if (info.basis == core::Basis::kNone) {
    for (int c = 0; c < 3; ++c) rgb[c] = lobe[c];
    return;
  }
  if (info.basis == core::Basis::kHalfVector) {  // the paper's eq. 5, f* = f_r + s·H
    for (int c = 0; c < 3; ++c) {
      const float sc[3] = {px[coef_[3 * c]], px[coef_[3 * c + 1]], px[coef_[3 * c + 2]]};
      rgb[c] = core::SrfReconstruct(lobe[c], sc, half);
    }
    return;
  }
  float b[core::kMaxBasisTerms];
  const int m = core::IsLightBasis(info.basis) ? core::LightBasis(info.basis, l, b)
                                               : core::PixelBasis(info.basis, normal, l, half, b);
  if (info.luminance) {  // f_c = rgb_c · Σ_j a_Yj b_j
    float lum = 0;
    for (int j = 0; j < m; ++j) lum += px[coef_[j]] * b[j];
    for (int c = 0; c < 3; ++c) rgb[c] = px[rgb_[c]] * lum;
    return;
  }
  for (int c = 0; c < 3; ++c) {
    const int* a = &coef_[std::size_t(m) * c];
    float f = lobe[c];
    for (int j = 0; j < m; ++j) f += px[a[j]] * b[j];
    rgb[c] = f;
  }
}

void WardLobe(const WardParams& w, const float* n, const float* l, const float* v, float* rgb) {
  const float nl = core::Dot3(n, l);
  if (!(nl > 0.0f)) {
    rgb[0] = rgb[1] = rgb[2] = 0.0f;
    return;
  }
  float half[3], x[3], y[3];
  core::HalfVector(l, v, half);
  core::WardTangentFrame(n, float(w.phi), x, y);
  const float shape = core::WardSpecularShape(core::Dot3(half, x), core::Dot3(half, y), core::Dot3(half, n), nl,
                                              core::Dot3(n, v), float(w.alpha_x), float(w.alpha_y));
  for (int c = 0; c < 3; ++c) rgb[c] = float(w.kd[c]) * nl + float(w.ks[c]) * shape;
}

void PhongLobe(const BlinnPhongParams& p, const float* n, const float* l, const float* half, float* rgb) {
  const float nl = core::Dot3(n, l), nh = core::Dot3(n, half);
  for (int c = 0; c < 3; ++c)
    rgb[c] = core::BlinnPhongFromCosines(nl, nh, float(p.kd[c]), p.lobe ? float(p.ks[c]) : 0.0f, float(p.n[c]));
}

core::Image Reconstructor::Render(const Eigen::Vector3f& light, const std::optional<Eigen::Vector3f>& view) const {
  core::Image out(width(), height(), 3, 0.0f);
  const Eigen::Vector3f l = light.normalized();
  for (int y = 0; y < height(); ++y)
    for (int x = 0; x < width(); ++x) {
      if (!Masked(x, y)) continue;
      float v[3];
      if (view) {
        v[0] = view->x(), v[1] = view->y(), v[2] = view->z();
      } else {
        ViewAt(x, y, v);
      }
      float rgb[3];
      RenderPixel(x, y, l.data(), v, rgb);
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = std::isfinite(rgb[c]) ? rgb[c] : 0.0f;
    }
  return out;
}

}  // namespace photorig::fit
