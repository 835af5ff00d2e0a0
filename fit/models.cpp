#include "fit/models.h"

#include <algorithm>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "core/image_io.h"
#include "core/ward.h"

namespace photorig::fit {
namespace {

const char* const kChannelLetters[3] = {"R", "G", "B"};

}  // namespace

const char* ModelName(ModelKind kind) {
  switch (kind) {
    case ModelKind::kPhongSrf:
      return "phong+srf";
    case ModelKind::kPhong:
      return "phong";
    case ModelKind::kPtm:
      return "ptm";
    case ModelKind::kPtmLrgb:
      return "ptm-lrgb";
    case ModelKind::kHsh2:
      return "hsh2";
    case ModelKind::kHsh3:
      return "hsh3";
    case ModelKind::kLambert:
      return "lambert";
    case ModelKind::kPhongSrfAlbedo:
      return "phong+srf+albedo";
    case ModelKind::kPhongSrf2:
      return "phong+srf2";
    case ModelKind::kWardSrf:
      return "ward+srf";
    case ModelKind::kMultiPhongSrf:
      return "multi-phong+srf";
  }
  return "?";
}

std::optional<ModelKind> ParseModelName(const std::string& name) {
  for (ModelKind k : AllModels())
    if (name == ModelName(k)) return k;
  if (name == "paper") return ModelKind::kPhongSrf;
  return std::nullopt;
}

std::vector<ModelKind> AllModels() {
  return {ModelKind::kPhongSrf,  ModelKind::kPhong,   ModelKind::kPtm,          ModelKind::kPtmLrgb,
          ModelKind::kHsh2,      ModelKind::kHsh3,    ModelKind::kLambert,      ModelKind::kPhongSrfAlbedo,
          ModelKind::kPhongSrf2, ModelKind::kWardSrf, ModelKind::kMultiPhongSrf};
}

bool IsExtendedModel(ModelKind kind) { return kind == ModelKind::kWardSrf || kind == ModelKind::kMultiPhongSrf; }

bool UsesLobe(ModelKind kind) {
  return kind == ModelKind::kPhongSrf || kind == ModelKind::kPhong || kind == ModelKind::kPhongSrfAlbedo ||
         kind == ModelKind::kPhongSrf2;
}

bool UsesNormals(ModelKind kind) { return UsesLobe(kind) || kind == ModelKind::kLambert || IsExtendedModel(kind); }

bool IsResidualModel(ModelKind kind) {
  return kind == ModelKind::kLambert || kind == ModelKind::kPhongSrfAlbedo || kind == ModelKind::kPhongSrf2;
}

int LinearTerms(ModelKind kind) {
  switch (kind) {
    case ModelKind::kPhongSrf:
      return 3;
    case ModelKind::kPhong:
      return 0;
    case ModelKind::kPtm:
      return 6;
    case ModelKind::kPtmLrgb:
      return 6;
    case ModelKind::kHsh2:
      return 4;
    case ModelKind::kHsh3:
      return 9;
    case ModelKind::kLambert:
      return 1;
    case ModelKind::kPhongSrfAlbedo:
      return 4;
    case ModelKind::kPhongSrf2:
      return 6;
    case ModelKind::kWardSrf:
      return 3;
    case ModelKind::kMultiPhongSrf:
      return 3;
  }
  return 0;
}

std::vector<std::string> MaterialChannels(ModelKind kind) {
  std::vector<std::string> names = {"mask", "normal.x", "normal.y", "normal.z"};
  switch (kind) {
    case ModelKind::kPhongSrf:
      for (const char* c : kChannelLetters)
        for (const char* a : {"x", "y", "z"}) names.push_back(std::string("s.") + c + "." + a);
      names.push_back("cond");
      break;
    case ModelKind::kPhong:
      break;
    case ModelKind::kPtm:
    case ModelKind::kHsh2:
    case ModelKind::kHsh3: {
      const std::string prefix = kind == ModelKind::kPtm ? "ptm." : "hsh.";
      for (const char* c : kChannelLetters)
        for (int j = 0; j < LinearTerms(kind); ++j) names.push_back(prefix + c + "." + std::to_string(j));
      break;
    }
    case ModelKind::kPtmLrgb:
      for (int j = 0; j < 6; ++j) names.push_back("ptm.Y." + std::to_string(j));
      for (const char* c : kChannelLetters) names.push_back(std::string("rgb.") + c);
      break;
    case ModelKind::kLambert:
      for (const char* c : kChannelLetters) names.push_back(std::string("albedo.") + c);
      break;
    case ModelKind::kPhongSrfAlbedo:
      for (const char* c : kChannelLetters) {
        for (const char* a : {"x", "y", "z"}) names.push_back(std::string("s.") + c + "." + a);
        names.push_back(std::string("a.") + c);
      }
      break;
    case ModelKind::kPhongSrf2:
      for (const char* c : kChannelLetters)
        for (int j = 0; j < 6; ++j) names.push_back(std::string("q.") + c + "." + std::to_string(j));
      break;
    case ModelKind::kWardSrf:
    case ModelKind::kMultiPhongSrf:
      for (const char* c : kChannelLetters)
        for (const char* a : {"x", "y", "z"}) names.push_back(std::string("s.") + c + "." + a);
      if (kind == ModelKind::kMultiPhongSrf) names.push_back("label");
      break;
  }
  return names;
}

int BytesPerPixel(ModelKind kind) {
  const int floats = static_cast<int>(MaterialChannels(kind).size());
  return kind == ModelKind::kMultiPhongSrf ? 4 * (floats - 1) + 1 : 4 * floats;
}

int LinearBasis(ModelKind kind, const float* l, float* out) {
  switch (kind) {
    case ModelKind::kPtm:
    case ModelKind::kPtmLrgb:
      PtmBasis(l, out);
      return 6;
    case ModelKind::kHsh2:
      HshBasis(2, l, out);
      return 4;
    case ModelKind::kHsh3:
      HshBasis(3, l, out);
      return 9;
    default:
      PHOTORIG_CHECK(false && "not a linear model");
  }
  return 0;
}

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

Reconstructor::Reconstructor(const core::Material& material) : material_(&material) {
  const std::string source = material.source.string();
  const auto kind = ParseModelName(material.model);
  if (!kind) core::ThrowInput(source, 0, "unknown material model '" + material.model + "'");
  kind_ = *kind;
  for (const std::string& name : MaterialChannels(kind_)) material.RequireChannel(name);
  // EXR stores channels sorted by name: every channel is looked up, no order is assumed.
  mask_ = material.RequireChannel("mask");
  for (int a = 0; a < 3; ++a) normal_[a] = material.RequireChannel(std::string("normal.") + "xyz"[a]);
  const auto names = MaterialChannels(kind_);
  terms_ = LinearTerms(kind_);
  // Coefficients: every model channel after mask and normals except "cond" and "rgb.*".
  for (std::size_t i = 4; i < names.size(); ++i)
    if (names[i] != "cond" && names[i] != "label" && names[i].rfind("rgb.", 0) != 0)
      coef_.push_back(material.RequireChannel(names[i]));
  if (kind_ == ModelKind::kWardSrf) ward_ = WardParams::FromJson(material.params, source);
  if (kind_ == ModelKind::kMultiPhongSrf) {
    lobes_ = LobesFromJson(material.params, source);
    label_ = material.RequireChannel("label");
  }
  if (kind_ == ModelKind::kPtmLrgb)
    for (int c = 0; c < 3; ++c) rgb_[c] = material.RequireChannel(std::string("rgb.") + kChannelLetters[c]);
  if (UsesLobe(kind_)) lobe_ = BlinnPhongParams::FromJson(material.params, source);
  const auto& params = material.params;
  if (kind_ == ModelKind::kPtm || kind_ == ModelKind::kPtmLrgb || kind_ == ModelKind::kHsh2 ||
      kind_ == ModelKind::kHsh3)
    srgb_ = params.is_object() && params.value("encoding", std::string("linear")) == "srgb";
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
  const float* px = &material_->data()[(std::size_t(y) * material_->width() + x) * material_->channels()];
  switch (kind_) {
    case ModelKind::kPhongSrf:
    case ModelKind::kPhong: {
      const float normal[3] = {px[normal_[0]], px[normal_[1]], px[normal_[2]]};
      float half[3];
      core::HalfVector(l, v, half);
      const float nl = core::Dot3(normal, l);
      const float nh = core::Dot3(normal, half);
      for (int c = 0; c < 3; ++c) {
        float f = core::BlinnPhongFromCosines(nl, nh, float(lobe_.kd[c]), float(lobe_.ks[c]), float(lobe_.n[c]));
        if (kind_ == ModelKind::kPhongSrf) {
          const float sc[3] = {px[coef_[3 * c]], px[coef_[3 * c + 1]], px[coef_[3 * c + 2]]};
          f = core::SrfReconstruct(f, sc, half);
        }
        rgb[c] = f;
      }
      return;
    }
    case ModelKind::kPtm:
    case ModelKind::kHsh2:
    case ModelKind::kHsh3: {
      float b[9];
      const int m = LinearBasis(kind_, l, b);
      for (int c = 0; c < 3; ++c) {
        const int* a = &coef_[std::size_t(m) * c];
        float f = 0;
        for (int j = 0; j < m; ++j) f += px[a[j]] * b[j];
        rgb[c] = srgb_ ? core::SrgbToLinear(std::clamp(f, 0.0f, 1.0f)) : f;
      }
      return;
    }
    case ModelKind::kPtmLrgb: {
      float b[6];
      PtmBasis(l, b);
      float lum = 0;
      for (int j = 0; j < 6; ++j) lum += px[coef_[j]] * b[j];
      for (int c = 0; c < 3; ++c) {
        const float f = px[rgb_[c]] * lum;
        rgb[c] = srgb_ ? core::SrgbToLinear(std::clamp(f, 0.0f, 1.0f)) : f;
      }
      return;
    }
    case ModelKind::kLambert:
    case ModelKind::kPhongSrfAlbedo:
    case ModelKind::kPhongSrf2: {
      const float normal[3] = {px[normal_[0]], px[normal_[1]], px[normal_[2]]};
      float half[3], b[6];
      core::HalfVector(l, v, half);
      const int m = ResidualBasis(kind_, normal, l, half, b);
      const float nl = core::Dot3(normal, l);
      const float nh = core::Dot3(normal, half);
      for (int c = 0; c < 3; ++c) {
        float f = kind_ == ModelKind::kLambert
                      ? 0.0f
                      : core::BlinnPhongFromCosines(nl, nh, float(lobe_.kd[c]), float(lobe_.ks[c]), float(lobe_.n[c]));
        const int* a = &coef_[std::size_t(m) * c];
        for (int j = 0; j < m; ++j) f += px[a[j]] * b[j];
        rgb[c] = f;
      }
      return;
    }
    case ModelKind::kWardSrf:
    case ModelKind::kMultiPhongSrf: {
      const float normal[3] = {px[normal_[0]], px[normal_[1]], px[normal_[2]]};
      float half[3];
      core::HalfVector(l, v, half);
      float lobe[3];
      if (kind_ == ModelKind::kWardSrf) {
        WardLobe(ward_, normal, l, v, lobe);
      } else {
        const int label = std::clamp(int(std::lround(px[label_])), 0, int(lobes_.size()) - 1);
        PhongLobe(lobes_[label], normal, l, half, lobe);
      }
      for (int c = 0; c < 3; ++c) {
        const float sc[3] = {px[coef_[3 * c]], px[coef_[3 * c + 1]], px[coef_[3 * c + 2]]};
        rgb[c] = core::SrfReconstruct(lobe[c], sc, half);
      }
      return;
    }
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
