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
  // A blend has no one lobe to read: its maps come from its rendering, like a light-basis model's.
  const bool model_normals = UsesNormals(kind) && !core::IsBlend(kind);
  // A display-valued material (params "encoding": "srgb", e.g. a fit of 8-bit codes) keeps its
  // normals, but its lobe is in display values: the albedo comes from its decoded rendering.
  const bool model_lobe = model_normals && !recon.display_encoded();
  m.method = model_lobe      ? "model"
             : model_normals ? "model normals; albedo by least squares on the decoded rendering over " +
                                   std::to_string(lights.size()) + " lights (display-valued material)"
                             : "photometric stereo over " + std::to_string(lights.size()) + " lights";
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
        if (!model_lobe) {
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
          if (model_normals) n = Eigen::Vector3f(nrm[0], nrm[1], nrm[2]);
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

// OpenLIME's gloss → α (ShaderBRDF.js, alphaLimits [0.01, 0.5], ISO_WARD_EXPONENT 4).
double AlphaOfGloss(double g) {
  const double g_min = 1.0 - std::pow(0.5, 0.25), g_max = 1.0 - std::pow(0.01, 0.25);
  return std::pow(1.0 - g * (g_max - g_min) - g_min, 4.0);
}

// The normal as OpenLIME reads it back from normals.png (8-bit (n + 1) / 2, then normalised).
Eigen::Vector3f QuantisedNormal(const float* n) {
  Eigen::Vector3f q;
  for (int a = 0; a < 3; ++a)
    q(a) = 2.0f * (float(std::lround(Clamp01(0.5f * (n[a] + 1.0f)) * 255.0f)) / 255.0f) - 1.0f;
  return q.norm() > 0.5f ? Eigen::Vector3f(q.normalized()) : Eigen::Vector3f::UnitZ();
}

}  // namespace

nlohmann::json FitOpenLimeLobe(const core::Material& material, const std::vector<Eigen::Vector3f>& lights_in,
                               int threads, SurfaceMaps* maps) {
  const Reconstructor recon(material);
  const int w = material.width(), h = material.height();
  std::vector<Eigen::Vector3f> lights;
  for (const auto& l : lights_in)
    if (l.z() > 1e-3f) lights.push_back(l.normalized());
  const int n = int(lights.size());
  std::vector<float> alpha(256);
  for (int g = 0; g < 256; ++g) alpha[g] = float(AlphaOfGloss(g / 255.0));
  const int workers = core::ResolveThreads(threads);
  std::vector<double> sse(workers, 0.0);
  std::vector<int64_t> samples(workers, 0), pixels(workers, 0);
  core::ParallelFor(h, workers, [&](int y, int worker) {
    std::vector<float> nl(n), tan2(n), rim(n), t(3 * n);
    for (int x = 0; x < w; ++x) {
      if (!recon.Masked(x, y)) continue;
      float nf[3] = {maps->normal.at(x, y, 0), maps->normal.at(x, y, 1), maps->normal.at(x, y, 2)};
      const Eigen::Vector3f nq = QuantisedNormal(nf);
      float v[3];
      recon.ViewAt(x, y, v);
      const float nv = nq.z();  // OpenLIME's V is (0, 0, 1)
      int used = 0;
      for (int k = 0; k < n; ++k) {
        float f[3];
        recon.RenderPixel(x, y, lights[k].data(), v, f);
        const Eigen::Vector3f hv = (lights[k] + Eigen::Vector3f::UnitZ()).normalized();
        const float ndl = nq.dot(lights[k]), ndh = std::clamp(nq.dot(hv), -1.0f, 1.0f);
        nl[k] = std::max(ndl, 0.0f);
        // Ward's lobe is 0 where N·L N·V ≤ 0 or α N·H is ~0 (ShaderBRDF.js).
        rim[k] = ndl * nv > 0 && ndh > 1e-3f ? 1.0f / std::sqrt(ndl * nv) : 0.0f;
        tan2[k] = ndh > 1e-3f ? (1.0f - ndh * ndh) / (ndh * ndh) : 0.0f;
        for (int c = 0; c < 3; ++c) t[3 * k + c] = Clamp01(f[c]);
        used += nl[k] > 0;
      }
      // For one gloss code: kd, ks ≥ 0 per channel by least squares of
      // t ≈ kd (N·L / π) + ks (W N·L); returns the squared error over the channels.
      float best_kd[3], best_ks[3];
      const auto solve = [&](int g, float* kd, float* ks) {
        const float a = alpha[g], a2 = a * a, norm = 1.0f / (4.0f * kPi * a2);
        double aa = 0, ab = 0, bb = 0, at[3] = {0, 0, 0}, bt[3] = {0, 0, 0}, tt[3] = {0, 0, 0};
        for (int k = 0; k < n; ++k) {
          const double ak = nl[k] / kPi;
          const double bk = rim[k] > 0 ? double(norm) * rim[k] * std::exp(-tan2[k] / a2) * nl[k] : 0.0;
          aa += ak * ak, ab += ak * bk, bb += bk * bk;
          for (int c = 0; c < 3; ++c)
            at[c] += ak * t[3 * k + c], bt[c] += bk * t[3 * k + c], tt[c] += double(t[3 * k + c]) * t[3 * k + c];
        }
        double err = 0;
        for (int c = 0; c < 3; ++c) {
          double d = 0, s = 0;
          const double det = aa * bb - ab * ab;
          if (det > 1e-12 * std::max(1e-30, aa * bb)) {
            d = (bb * at[c] - ab * bt[c]) / det;
            s = (aa * bt[c] - ab * at[c]) / det;
          }
          // Constrained to the maps' range [0, 1] (kd ≥ 0, ks ≥ 0, each ≤ 1): the best on an
          // edge where the free optimum is outside.
          if (!(d >= 0 && d <= 1 && s >= 0 && s <= 1)) {
            const double d0 = aa > 0 ? std::clamp(at[c] / aa, 0.0, 1.0) : 0.0;  // ks = 0
            const double s0 = bb > 0 ? std::clamp(bt[c] / bb, 0.0, 1.0) : 0.0;  // kd = 0
            const auto e = [&](double dd, double ss) {
              return tt[c] - 2 * (dd * at[c] + ss * bt[c]) + dd * dd * aa + 2 * dd * ss * ab + ss * ss * bb;
            };
            const double d1 = std::clamp(aa > 0 ? (at[c] - ab) / aa : 0.0, 0.0, 1.0);  // ks = 1
            const double s1 = std::clamp(bb > 0 ? (bt[c] - ab) / bb : 0.0, 0.0, 1.0);  // kd = 1
            double be = e(d0, 0), bd = d0, bs = 0;
            if (e(0, s0) < be) be = e(0, s0), bd = 0, bs = s0;
            if (e(d1, 1) < be) be = e(d1, 1), bd = d1, bs = 1;
            if (e(1, s1) < be) be = e(1, s1), bd = 1, bs = s1;
            d = bd, s = bs;
          }
          kd[c] = float(d), ks[c] = float(s);
          err += std::max(0.0, tt[c] - 2 * (d * at[c] + s * bt[c]) + d * d * aa + 2 * d * s * ab + s * s * bb);
        }
        return err;
      };
      double best = 1e300;
      int best_g = 0;
      for (int g = 0; g < 256; g += 8) {
        float kd[3], ks[3];
        const double e = solve(g, kd, ks);
        if (e < best) best = e, best_g = g;
      }
      const int g0 = best_g;
      for (int g = std::max(0, g0 - 7); g <= std::min(255, g0 + 7); ++g) {
        float kd[3], ks[3];
        const double e = solve(g, kd, ks);
        if (e <= best) best = e, best_g = g;
      }
      solve(best_g, best_kd, best_ks);
      const float a = alpha[best_g];
      for (int c = 0; c < 3; ++c) {
        maps->albedo.at(x, y, c) = best_kd[c] / kPi;
        maps->specular.at(x, y, c) = best_ks[c] / (4.0f * kPi * a * a);
      }
      maps->gloss.at(x, y, 0) = best_g / 255.0f;
      sse[worker] += best;
      samples[worker] += 3 * int64_t(n);
      pixels[worker] += used > 0;
    }
  });
  double s = 0;
  int64_t count = 0, px = 0;
  for (int t = 0; t < workers; ++t) s += sse[t], count += samples[t], px += pixels[t];
  const double mse = count > 0 ? s / double(count) : 0.0;
  return {
      {"method",
       "OpenLIME's isotropic Ward lobe fitted per pixel (gloss codes every 8th, then +-7 around the best; kd, ks by "
       "least squares in [0, 1]) to "
       "the material's linear rendering over the export lights"},
      {"lights", n},
      {"pixels", px},
      {"rms_linear", std::sqrt(mse)},
      {"psnr_db", mse > 1e-10 ? std::min(99.0, -10.0 * std::log10(mse)) : 99.0}};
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

// Drops a PNG's colour chunks (gAMA, cHRM, sRGB, iCCP): what is left is an untagged PNG, whose
// codes every reader takes as they are. A normal map is data, not an image: tagged gAMA 1.0
// (what core::WriteImage writes for linear values) a colour-managed reader re-encodes it —
// Chromium does before WebGL, which tilted every normal of the brdf export — and tagged sRGB it
// would claim a transfer it does not have.
void StripColourChunks(const std::filesystem::path& path) {
  const std::string in = core::ReadFile(path);
  PHOTORIG_CHECK(in.size() >= 8 && in.compare(1, 3, "PNG") == 0);
  std::string out = in.substr(0, 8);
  for (std::size_t at = 8; at + 12 <= in.size();) {
    const auto byte = [&](std::size_t i) { return uint32_t(static_cast<unsigned char>(in[i])); };
    const uint32_t length = byte(at) << 24 | byte(at + 1) << 16 | byte(at + 2) << 8 | byte(at + 3);
    PHOTORIG_CHECK(at + 12 + std::size_t(length) <= in.size());
    const std::string type = in.substr(at + 4, 4);
    if (type != "gAMA" && type != "cHRM" && type != "sRGB" && type != "iCCP") out += in.substr(at, 12 + length);
    at += 12 + length;
  }
  core::WriteFileAtomic(path, out);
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
  StripColourChunks(dir / "normal.png");  // data: untagged, read as raw codes everywhere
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
