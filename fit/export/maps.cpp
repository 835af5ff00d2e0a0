#include "fit/export/maps.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/parallel.h"
#include "fit/models.h"

namespace photorig::fit::exporter {
namespace {

constexpr float kPi = 3.14159265358979f;

float Clamp01(float v) { return std::clamp(std::isfinite(v) ? v : 0.0f, 0.0f, 1.0f); }

}  // namespace

float GlossFromExponent(double n) {
  const double alpha = std::sqrt(2.0 / (std::max(0.0, n) + 2.0));
  const double g_min = 1.0 - std::pow(0.5, 0.25), g_max = 1.0 - std::pow(0.01, 0.25);
  return Clamp01(float((1.0 - std::pow(alpha, 0.25) - g_min) / (g_max - g_min)));
}

SurfaceMaps ExtractMaps(const core::Material& material, const std::vector<Eigen::Vector3f>& lights_in, int threads) {
  const Reconstructor recon(material);
  const ModelKind kind = recon.kind();
  const int w = material.width(), h = material.height();
  SurfaceMaps m;
  m.normal = core::Image(w, h, 3);
  m.albedo = core::Image(w, h, 3);
  m.specular = core::Image(w, h, 3);
  m.gloss = core::Image(w, h, 1);
  std::vector<Eigen::Vector3f> lights;
  for (const auto& l : lights_in)
    if (l.z() > 1e-3f) lights.push_back(l.normalized());
  const bool model_normals = UsesNormals(kind);
  m.method = model_normals ? "model" : "photometric stereo over " + std::to_string(lights.size()) + " lights";
  int n_c[3], albedo_c[3] = {-1, -1, -1}, a_c[3] = {-1, -1, -1};
  for (int a = 0; a < 3; ++a) n_c[a] = material.RequireChannel(std::string("normal.") + "xyz"[a]);
  const char* letters[3] = {"R", "G", "B"};
  for (int c = 0; c < 3; ++c) {
    albedo_c[c] = material.FindChannel(std::string("albedo.") + letters[c]);
    a_c[c] = material.FindChannel(std::string("a.") + letters[c]);
  }
  const int label_c = material.FindChannel("label");
  Eigen::MatrixXf lmat(lights.size(), 3);
  for (std::size_t k = 0; k < lights.size(); ++k) lmat.row(k) = lights[k].transpose();
  const Eigen::Matrix3f lpinv_gram = (lmat.transpose() * lmat).inverse();
  core::ParallelForRange(h, threads, [&](int y0, int y1) {
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < w; ++x) {
        if (!recon.Masked(x, y)) continue;
        float nrm[3] = {material.at(x, y, n_c[0]), material.at(x, y, n_c[1]), material.at(x, y, n_c[2])};
        float kd[3] = {0, 0, 0}, ks[3] = {0, 0, 0};
        float gloss = 0;
        if (!model_normals) {
          // Lambertian least squares on the rendering's mean: I(L) ≈ g · L, n = g / |g|.
          float v[3];
          recon.ViewAt(x, y, v);
          Eigen::MatrixXf f(lights.size(), 3);
          for (std::size_t k = 0; k < lights.size(); ++k) {
            float rgb[3];
            recon.RenderPixel(x, y, lights[k].data(), v, rgb);
            for (int c = 0; c < 3; ++c) f(k, c) = std::isfinite(rgb[c]) ? rgb[c] : 0.0f;
          }
          const Eigen::Vector3f g = lpinv_gram * (lmat.transpose() * f.rowwise().mean());
          Eigen::Vector3f n = g.norm() > 1e-9f ? Eigen::Vector3f(g.normalized()) : Eigen::Vector3f::UnitZ();
          if (n.z() < 0) n = Eigen::Vector3f::UnitZ();
          const Eigen::VectorXf shade = (lmat * n).cwiseMax(0.0f);
          const float ss = shade.squaredNorm();
          for (int c = 0; c < 3; ++c) kd[c] = ss > 1e-9f ? std::max(0.0f, f.col(c).dot(shade) / ss) : 0.0f;
          for (int a = 0; a < 3; ++a) nrm[a] = n(a);
        } else if (kind == ModelKind::kLambert) {
          for (int c = 0; c < 3; ++c) kd[c] = material.at(x, y, albedo_c[c]);
        } else if (kind == ModelKind::kWardSrf) {
          const auto& wp = recon.ward();
          for (int c = 0; c < 3; ++c) kd[c] = float(wp.kd[c]), ks[c] = float(wp.ks[c]);
          const double alpha = std::sqrt(wp.alpha_x * wp.alpha_y);
          gloss = GlossFromExponent(2.0 / (alpha * alpha) - 2.0);
        } else {
          const BlinnPhongParams& lobe = kind == ModelKind::kMultiPhongSrf
                                             ? recon.lobes()[std::clamp(int(std::lround(material.at(x, y, label_c))), 0,
                                                                        int(recon.lobes().size()) - 1)]
                                             : recon.lobe();
          for (int c = 0; c < 3; ++c) {
            kd[c] = float(lobe.kd[c]) + (a_c[c] >= 0 ? material.at(x, y, a_c[c]) : 0.0f);
            ks[c] = lobe.lobe ? float(lobe.ks[c]) : 0.0f;
          }
          gloss = lobe.lobe ? GlossFromExponent((lobe.n[0] + lobe.n[1] + lobe.n[2]) / 3.0) : 0.0f;
        }
        for (int c = 0; c < 3; ++c) {
          m.normal.at(x, y, c) = nrm[c];
          m.albedo.at(x, y, c) = std::max(0.0f, kd[c]);
          m.specular.at(x, y, c) = std::max(0.0f, ks[c]);
        }
        m.gloss.at(x, y, 0) = gloss;
      }
  });
  return m;
}

namespace {

void Write(const std::filesystem::path& path, const core::Image& img, int bits, core::WriteOptions::Encode encode,
           std::map<std::string, std::string> meta = {}) {
  core::WriteOptions wo;
  wo.bits = bits;
  wo.encode = encode;
  wo.metadata = std::move(meta);
  core::WriteImage(path, img.view(), wo);
}

core::Image Encoded(const core::Image& normal) {
  core::Image out(normal.width(), normal.height(), 3);
  for (std::size_t i = 0; i < normal.size(); ++i) out.data()[i] = Clamp01(0.5f * (normal.data()[i] + 1.0f));
  // Off the mask the normal is 0: encode as (0, 0, 1) (flat), the usual "no detail".
  for (int y = 0; y < normal.height(); ++y)
    for (int x = 0; x < normal.width(); ++x)
      if (normal.at(x, y, 0) == 0 && normal.at(x, y, 1) == 0 && normal.at(x, y, 2) == 0)
        out.at(x, y, 0) = 0.5f, out.at(x, y, 1) = 0.5f, out.at(x, y, 2) = 1.0f;
  return out;
}

const char* kNormalConvention =
    "OpenGL tangent-space convention: rgb = (n + 1) / 2, +X right, +Y up, +Z toward the viewer (photorig sample "
    "frame)";

}  // namespace

nlohmann::json WriteMaps(const std::filesystem::path& dir, const SurfaceMaps& m) {
  using E = core::WriteOptions::Encode;
  const std::map<std::string, std::string> meta = {{"ImageDescription", kNormalConvention},
                                                   {"photorig:normal_convention", "opengl+y"}};
  Write(dir / "normal.png", Encoded(m.normal), 16, E::kLinear, meta);
  Write(dir / "normal.exr", m.normal, 32, E::kLinear, meta);
  core::Image albedo = m.albedo.Clone(), specular = m.specular.Clone();
  Write(dir / "albedo.png", albedo, 16, E::kLinear, {{"ImageDescription", "linear diffuse albedo (f = albedo N.L)"}});
  Write(dir / "albedo.exr", albedo, 32, E::kLinear);
  Write(dir / "specular.png", specular, 16, E::kLinear, {{"ImageDescription", "linear Blinn-Phong ks"}});
  Write(dir / "specular.exr", specular, 32, E::kLinear);
  Write(dir / "gloss.png", m.gloss, 16, E::kLinear,
        {{"ImageDescription", "gloss in [0,1]: alpha = sqrt(2/(n+2)), OpenLIME alphaLimits [0.01, 0.5]"}});
  Write(dir / "gloss.exr", m.gloss, 32, E::kLinear);
  return {{"files",
           {"normal.png", "normal.exr", "albedo.png", "albedo.exr", "specular.png", "specular.exr", "gloss.png",
            "gloss.exr"}},
          {"normal_convention", kNormalConvention},
          {"method", m.method}};
}

nlohmann::json WriteBrdf(const std::filesystem::path& dir, const SurfaceMaps& m) {
  using E = core::WriteOptions::Encode;
  // OpenLIME's BRDF shader divides kd by π and uses a Ward lobe (peak 1 / (4π α²) at H = N);
  // our f = kd N·L + ks (N·H)^n: kd_map = π kd, ks_map = 4π α² ks (clamped to [0, 1]).
  core::Image kd = m.albedo.Clone(), ks = m.specular.Clone();
  int64_t clamped = 0;
  for (int y = 0; y < kd.height(); ++y)
    for (int x = 0; x < kd.width(); ++x) {
      const float g = m.gloss.at(x, y, 0);
      const double g_min = 1.0 - std::pow(0.5, 0.25), g_max = 1.0 - std::pow(0.01, 0.25);
      const double alpha = std::pow(1.0 - g * (g_max - g_min) - g_min, 4.0);
      for (int c = 0; c < 3; ++c) {
        const float a = kPi * kd.at(x, y, c), b = float(4.0 * kPi * alpha * alpha) * ks.at(x, y, c);
        clamped += a > 1.0f || b > 1.0f;
        kd.at(x, y, c) = Clamp01(a);
        ks.at(x, y, c) = Clamp01(b);
      }
    }
  Write(dir / "kd.png", kd, 8, E::kSrgb);
  Write(dir / "ks.png", ks, 8, E::kSrgb);
  // normals.png and gloss.png are data, read by the shader as raw codes. A linear PNG carries
  // gAMA 1.0, which a browser honours when it decodes the image for WebGL (Chromium turned our
  // normals' 0.5 into 0.73: every normal tilted up-right, the sphere lit evenly and a glint on
  // its lower-left rim at every light). Written as sRGB-tagged codes instead (the value v is
  // pre-decoded so that the file holds round(255 v)): a browser leaves an sRGB image as it is.
  const auto as_codes = [](core::Image img) {
    for (std::size_t i = 0; i < img.size(); ++i)
      img.data()[i] = core::SrgbToLinear(std::round(Clamp01(img.data()[i]) * 255.0f) / 255.0f);
    return img;
  };
  Write(dir / "normals.png", as_codes(Encoded(m.normal)), 8, E::kSrgb);
  Write(dir / "gloss.png", as_codes(m.gloss.Clone()), 8, E::kSrgb);
  nlohmann::json layer = {
      {"type", "brdf"},
      {"channels", {{"kd", "kd.png"}, {"ks", "ks.png"}, {"normals", "normals.png"}, {"gloss", "gloss.png"}}},
      {"colorspaces", {{"kd", "srgb"}, {"ks", "srgb"}}}};
  core::WriteFileAtomic(dir / "brdf.json", layer.dump(1) + "\n");
  return {{"files", {"kd.png", "ks.png", "normals.png", "gloss.png", "brdf.json"}},
          {"layer", layer},
          {"clamped_samples", clamped},
          {"method", m.method}};
}

}  // namespace photorig::fit::exporter
