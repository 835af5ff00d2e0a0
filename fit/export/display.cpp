#include "fit/export/display.h"

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/parallel.h"

namespace photorig::fit::exporter {
namespace {

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

int Terms(ModelKind kind) { return kind == ModelKind::kPtmLrgb ? 6 : LinearTerms(kind); }

// Relative ridges of the projections (× the largest diagonal of the lights' Gram matrix). A
// light set that covers a cap of the dome (uw's 12 lights: elevations 51°–84°, one side) leaves
// the PTM's quadratic terms nearly collinear with the rest: least squares then gives large
// coefficients of opposite signs, whose 8-bit planes cost more than the ridge's bias. PTM:
// 3e-4 (uw gray web export 0.50 → 0.35 dB, its projection 54.75 → 53.71 dB; diligent_ball's
// 96 spread lights unchanged to 0.001 dB; docs/benchmarks.md "Export"). HSH: 1e-2.
constexpr double kPtmRidge = 3e-4;
constexpr double kHshRidge = 1e-2;

// The display projection's objective, per pixel and channel, over the lights k:
//   Σ_k (dec(clamp(s_k)) − t_k)² + μ² (clamp(s_k) − e_k)²,   s = B a,
// with t_k the float material's linear value (clamped to [0, 1]), e_k = enc(t_k) its display
// value, dec/enc the sRGB transfer and clamp the client's. The first term is the linear error
// the export's loss is scored by (docs/formats.md "Fidelity"): alone (μ = 0, 3 steps, the
// earlier projection) it follows the bright samples and leaves the steep toe of the sRGB curve
// (the shadow terminator) 13–15 display codes off at the 99th percentile; the second is the
// display error a client's screen shows. μ = 1 and up to 12 Gauss-Newton steps from the display
// least squares: projection p99 over the data set's lights 15.2/12.8/14.3/13.2 → 7.7/5.4/6.5/6.3
// codes (diligent_ball ptm, hsh3; uw gray ptm, hsh3), PSNR vs float 54.6/56.5/53.7/48.5 →
// 51.7/56.3/52.6/51.6 dB, every web export still ≤ 0.5 dB (μ 0, 0.05, 0.2, 0.5, 1, 2 and 3, 6,
// 12 steps measured on both sets: docs/benchmarks.md "Export").
constexpr float kDisplayWeight = 1.0f;
constexpr int kRefineIterations = 12;

// The sRGB decode on [0, 1] by a table with linear interpolation (error < 10⁻⁷: the display
// projection evaluates it ~2000 times per pixel, and std::pow was 40% of a marble export).
class FastDecode {
 public:
  FastDecode() {
    for (int i = 0; i <= kSize; ++i) table_[i] = core::SrgbToLinear(float(i) / kSize);
    table_[kSize + 1] = table_[kSize];
  }
  float operator()(float v01) const {  // v01 in [0, 1]
    const float f = v01 * kSize;
    const int i = std::min(int(f), kSize);
    return table_[i] + (f - float(i)) * (table_[i + 1] - table_[i]);
  }
  // Slope of the decode at s, extended past [0, 1] (so that a clamped sample still pulls its
  // coefficients back): 1/12.92 in the linear toe, 2.4 dec(s) / (s + 0.055) above it.
  float Slope(float s) const {
    if (s <= 0.04045f) return 1.0f / 12.92f;
    const float d = s <= 1.0f ? (*this)(s) : std::pow((s + 0.055f) / 1.055f, 2.4f);
    return 2.4f * d / (s + 0.055f);
  }

 private:
  static constexpr int kSize = 4096;
  float table_[kSize + 2];
};

const FastDecode& Decode() {
  static const FastDecode d;
  return d;
}

using SmallMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, 0, 9, 9>;

template <int M>
float DisplayCost(const Eigen::Matrix<float, M, Eigen::Dynamic>& basis_t, const Eigen::Matrix<float, M, 1>& a,
                  const float* display, const float* target_lin) {
  const FastDecode& dec = Decode();
  float e = 0;
  for (int k = 0; k < basis_t.cols(); ++k) {
    const float cl = std::clamp(basis_t.col(k).dot(a), 0.0f, 1.0f);
    const float d = dec(cl) - target_lin[k];
    const float ds = kDisplayWeight * (cl - display[k]);
    e += d * d + ds * ds;
  }
  return e;
}

// Gauss-Newton on DisplayCost from *a (M coefficients); basis_t is M × n. A step is kept only
// when it lowers the cost (halved once otherwise); it stops when a step gains < 10⁻⁴ of it or
// the cost is tiny.
template <int M>
void RefineDisplay(const Eigen::Matrix<float, M, Eigen::Dynamic>& basis_t, const float* display,
                   const float* target_lin, float ridge, Eigen::Matrix<float, M, 1>* a) {
  using Vec = Eigen::Matrix<float, M, 1>;
  using Mat = Eigen::Matrix<float, M, M>;
  constexpr float mu2 = kDisplayWeight * kDisplayWeight;
  const FastDecode& dec = Decode();
  const int n = int(basis_t.cols());
  // Done when the rms of the two errors is below 10⁻³ (a quarter of a display code): black
  // background and smooth pixels stop at once.
  const float tiny = 1e-6f * float(n);
  float before = DisplayCost<M>(basis_t, *a, display, target_lin);
  for (int it = 0; it < kRefineIterations && before > tiny; ++it) {
    Mat jtj = Mat::Zero();
    Vec g = Vec::Zero();
    for (int k = 0; k < n; ++k) {
      const float* b = basis_t.col(k).data();
      const float sk = basis_t.col(k).dot(*a);
      const float cl = std::clamp(sk, 0.0f, 1.0f);
      const float slope = dec.Slope(sk);
      const float wk = slope * slope + mu2;
      const float rk = slope * (dec(cl) - target_lin[k]) + mu2 * (cl - display[k]);
      // The lower triangle of Σ w b bᵀ (an inlined loop: Eigen's rankUpdate was a call per
      // light and 38% of the projection).
      for (int i = 0; i < M; ++i) {
        const float wb = wk * b[i];
        for (int j = 0; j <= i; ++j) jtj(i, j) += wb * b[j];
        g(i) += rk * b[i];
      }
    }
    jtj.diagonal().array() += ridge * std::max(1e-6f, jtj.diagonal().maxCoeff());
    const Vec step = jtj.template selfadjointView<Eigen::Lower>().ldlt().solve(g);
    if (!step.allFinite()) break;
    Vec next = *a - step;
    float after = DisplayCost<M>(basis_t, next, display, target_lin);
    if (after > before) {
      next = *a - 0.5f * step;
      after = DisplayCost<M>(basis_t, next, display, target_lin);
      if (after > before) break;
    }
    *a = next;
    const bool done = before - after < 1e-4f * before;
    before = after;
    if (done) break;
  }
}

// The display projection of one pixel's channels (y: n × 3 display values, a: M × 3 from the
// display least squares), refined in place.
template <int M>
void RefinePixel(const Eigen::Matrix<float, M, Eigen::Dynamic>& basis_t, const Eigen::MatrixXf& y, float ridge,
                 Eigen::MatrixXf* target_lin, SmallMat* a) {
  const FastDecode& dec = Decode();
  for (int c = 0; c < 3; ++c) {
    for (int k = 0; k < y.rows(); ++k) (*target_lin)(k, c) = dec(y(k, c));
    Eigen::Matrix<float, M, 1> ac = a->col(c);
    RefineDisplay<M>(basis_t, y.col(c).data(), target_lin->col(c).data(), ridge, &ac);
    a->col(c) = ac;
  }
}

}  // namespace

std::vector<Eigen::Vector3f> DefaultLights() {
  std::vector<Eigen::Vector3f> out;
  constexpr float kPi = 3.14159265358979f;
  for (int e = 0; e < 6; ++e) {
    const float elev = (15.0f + 14.0f * e) * kPi / 180.0f;  // 15° … 85°
    for (int a = 0; a < 8; ++a) {
      const float az = (a + 0.5f * (e % 2)) * kPi / 4.0f;
      out.emplace_back(std::cos(elev) * std::cos(az), std::cos(elev) * std::sin(az), std::sin(elev));
    }
  }
  out.emplace_back(0.0f, 0.0f, 1.0f);
  return out;
}

std::vector<Eigen::Vector3f> ExportLights(const core::Material& material, std::string* source) {
  const auto& p = material.provenance;
  if (p.is_object() && p.contains("lights") && p["lights"].is_array() && !p["lights"].empty()) {
    std::vector<Eigen::Vector3f> out;
    for (const auto& l : p["lights"]) {
      if (!l.is_array() || l.size() != 3 || !l[0].is_number() || !l[1].is_number() || !l[2].is_number()) {
        out.clear();
        break;
      }
      Eigen::Vector3f v(l[0].get<float>(), l[1].get<float>(), l[2].get<float>());
      if (!v.allFinite() || v.norm() < 1e-6f) continue;
      out.push_back(v.normalized());
    }
    if (!out.empty()) {
      if (source) *source = "material";
      return out;
    }
  }
  if (source) *source = "default";
  return DefaultLights();
}

bool IsDisplayMaterial(const core::Material& material) {
  const auto kind = ParseModelName(material.model);
  if (!kind) return false;
  if (*kind != ModelKind::kPtm && *kind != ModelKind::kPtmLrgb && *kind != ModelKind::kHsh2 &&
      *kind != ModelKind::kHsh3)
    return false;
  return material.params.is_object() && material.params.value("encoding", std::string()) == "srgb";
}

core::Material ProjectToDisplay(const core::Material& material, ModelKind target,
                                const std::vector<Eigen::Vector3f>& all_lights, int threads, ProjectionStats* stats,
                                bool srgb) {
  PHOTORIG_CHECK(target == ModelKind::kPtm || target == ModelKind::kPtmLrgb || target == ModelKind::kHsh2 ||
                 target == ModelKind::kHsh3);
  const auto t0 = std::chrono::steady_clock::now();
  const Reconstructor recon(material);
  std::vector<Eigen::Vector3f> lights;
  for (const auto& l : all_lights)
    if (l.z() > 1e-3f) lights.push_back(l.normalized());
  if (lights.size() < 9) lights = DefaultLights();
  const int m = Terms(target);
  const int n = static_cast<int>(lights.size());
  Eigen::MatrixXd basis(n, m);
  for (int k = 0; k < n; ++k) {
    float b[9];
    LinearBasis(target == ModelKind::kPtmLrgb ? ModelKind::kPtm : target, lights[k].data(), b);
    for (int j = 0; j < m; ++j) basis(k, j) = b[j];
  }
  // Pseudo-inverse, lightly regularised (a light set that leaves a term unconstrained).
  Eigen::MatrixXd gram = basis.transpose() * basis;
  // HSH terms cancel each other (large coefficients of opposite signs) where the lights leave
  // them loosely constrained, and 8-bit planes cannot hold that: a ridge keeps them small.
  const double ridge = target == ModelKind::kHsh2 || target == ModelKind::kHsh3 ? kHshRidge : kPtmRidge;
  gram.diagonal().array() += ridge * std::max(1.0, gram.diagonal().maxCoeff());
  const Eigen::MatrixXf pinv = gram.ldlt().solve(basis.transpose()).cast<float>();  // m × n
  const Eigen::MatrixXf basis_f = basis.cast<float>();
  // The basis as m × n (light k's terms are column k), of fixed row count for the refinement.
  Eigen::Matrix<float, 4, Eigen::Dynamic> basis4;
  Eigen::Matrix<float, 6, Eigen::Dynamic> basis6;
  Eigen::Matrix<float, 9, Eigen::Dynamic> basis9;
  if (m == 4) basis4 = basis_f.transpose();
  if (m == 6) basis6 = basis_f.transpose();
  if (m == 9) basis9 = basis_f.transpose();

  core::Material out(material.width(), material.height(), MaterialChannels(target));
  out.model = ModelName(target);
  out.params = {{"basis", target == ModelKind::kHsh2 || target == ModelKind::kHsh3 ? "hsh" : "ptm6"},
                {"encoding", srgb ? "srgb" : "linear"},
                {"view", {0, 0, 1}},
                {"light_model", "directional"}};
  if (target == ModelKind::kHsh2 || target == ModelKind::kHsh3)
    out.params["order"] = target == ModelKind::kHsh2 ? 2 : 3;
  out.provenance = material.provenance;
  out.provenance["projected_from"] = material.model;
  out.source = material.source;
  const int mask_in = material.FindChannel("mask");
  const int n_in[3] = {material.FindChannel("normal.x"), material.FindChannel("normal.y"),
                       material.FindChannel("normal.z")};
  const auto names = out.channel_names();
  std::vector<int> coef(3 * m, -1), rgb(3, -1);
  const char* letters[3] = {"R", "G", "B"};
  for (int c = 0; c < 3; ++c) {
    for (int j = 0; j < m; ++j) {
      const std::string name = target == ModelKind::kPtmLrgb ? "ptm.Y." + std::to_string(j)
                                                             : (target == ModelKind::kPtm ? "ptm." : "hsh.") +
                                                                   std::string(letters[c]) + "." + std::to_string(j);
      coef[c * m + j] = out.FindChannel(name);
    }
    if (target == ModelKind::kPtmLrgb) rgb[c] = out.FindChannel(std::string("rgb.") + letters[c]);
  }
  const int mask_out = out.FindChannel("mask");
  const int n_out[3] = {out.FindChannel("normal.x"), out.FindChannel("normal.y"), out.FindChannel("normal.z")};
  std::atomic<int64_t> pixels{0};
  const int w = material.width();
  core::ParallelForRange(material.height(), threads, [&](int y0, int y1) {
    Eigen::MatrixXf y(n, 3);
    Eigen::VectorXf lum(n), yl(n);
    Eigen::MatrixXf target_lin(n, 3);
    SmallMat a(m, 3);
    int64_t local = 0;
    for (int yy = y0; yy < y1; ++yy)
      for (int x = 0; x < w; ++x) {
        for (int i = 0; i < 3; ++i)
          out.at(x, yy, n_out[i]) = n_in[i] >= 0 ? material.at(x, yy, n_in[i]) : (i == 2 ? 1.0f : 0.0f);
        if (!recon.Masked(x, yy)) continue;
        ++local;
        out.at(x, yy, mask_out) = mask_in >= 0 ? material.at(x, yy, mask_in) : 1.0f;
        float v[3];
        recon.ViewAt(x, yy, v);
        for (int k = 0; k < n; ++k) {
          float f[3];
          recon.RenderPixel(x, yy, lights[k].data(), v, f);
          for (int c = 0; c < 3; ++c) {
            const float v01 = std::clamp(std::isfinite(f[c]) ? f[c] : 0.0f, 0.0f, 1.0f);
            y(k, c) = srgb ? core::LinearToSrgb(v01) : v01;
          }
        }
        if (target != ModelKind::kPtmLrgb) {
          a.noalias() = pinv.lazyProduct(y);  // m × 3: least squares on the display values
          if (srgb && m == 6) RefinePixel<6>(basis6, y, float(ridge), &target_lin, &a);
          if (srgb && m == 4) RefinePixel<4>(basis4, y, float(ridge), &target_lin, &a);
          if (srgb && m == 9) RefinePixel<9>(basis9, y, float(ridge), &target_lin, &a);
          for (int c = 0; c < 3; ++c)
            for (int j = 0; j < m; ++j) out.at(x, yy, coef[c * m + j]) = a(j, c);
          continue;
        }
        // LRGB: luminance polynomial on the mean of the channels, then the chromaticity that
        // best scales it per channel; the base colour's largest channel is set to 1.
        yl = y.rowwise().mean();
        Eigen::VectorXf al = pinv * yl;
        lum = basis_f * al;
        const float ll = lum.squaredNorm();
        float col[3] = {0, 0, 0};
        for (int c = 0; c < 3; ++c) col[c] = ll > 1e-12f ? std::max(0.0f, y.col(c).dot(lum) / ll) : 0.0f;
        const float top = std::max({col[0], col[1], col[2]});
        if (top > 1e-9f) {
          for (float& cc : col) cc /= top;
          al *= top;
        }
        for (int j = 0; j < m; ++j) out.at(x, yy, coef[j]) = al(j);
        for (int c = 0; c < 3; ++c) out.at(x, yy, rgb[c]) = col[c];
      }
    pixels += local;
  });
  if (stats) {
    stats->target = ModelName(target);
    stats->lights = n;
    stats->pixels = pixels.load();
    stats->seconds = Seconds(t0);
  }
  return out;
}

nlohmann::json Fidelity::ToJson() const {
  return {{"mse", mse},
          {"psnr_db", psnr_db},
          {"rmse_srgb8", rmse_srgb8},
          {"max_abs_srgb8", max_abs_srgb8},
          {"mean_abs_srgb8", mean_abs_srgb8},
          {"p99_srgb8", p99_srgb8},
          {"samples", samples}};
}

Fidelity CompareRenderings(const core::Material& reference, const core::Material& test,
                           const std::vector<Eigen::Vector3f>& lights, int64_t max_pixels, int threads) {
  PHOTORIG_CHECK_EQ(reference.width(), test.width());
  PHOTORIG_CHECK_EQ(reference.height(), test.height());
  const Reconstructor a(reference), b(test);
  const int w = reference.width(), h = reference.height();
  int64_t masked = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) masked += a.Masked(x, y);
  const int64_t stride = max_pixels > 0 && masked > max_pixels ? (masked + max_pixels - 1) / max_pixels : 1;
  // Pixel list (every stride-th masked pixel), scored in parallel chunks.
  std::vector<std::pair<int, int>> px;
  int64_t i = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (a.Masked(x, y) && (i++ % stride) == 0) px.emplace_back(x, y);
  const int workers = core::ResolveThreads(threads);
  std::vector<double> se(workers, 0.0), se8(workers, 0.0), mx(workers, 0.0), ae8(workers, 0.0);
  // |d8| histogram in 0.1-code bins (the 99th percentile of the sRGB8 difference).
  constexpr int kBins = 2561;
  std::vector<std::vector<int64_t>> hist(workers, std::vector<int64_t>(kBins, 0));
  std::vector<Eigen::Vector3f> ls;
  for (const auto& l : lights) ls.push_back(l.normalized());
  core::ParallelFor(workers, workers, [&](int task, int) {
    for (std::size_t k = task; k < px.size(); k += workers) {
      const auto [x, y] = px[k];
      float v[3];
      a.ViewAt(x, y, v);
      for (const auto& l : ls) {
        float fa[3], fb[3];
        a.RenderPixel(x, y, l.data(), v, fa);
        b.RenderPixel(x, y, l.data(), v, fb);
        for (int c = 0; c < 3; ++c) {
          const float ca = std::clamp(std::isfinite(fa[c]) ? fa[c] : 0.0f, 0.0f, 1.0f);
          const float cb = std::clamp(std::isfinite(fb[c]) ? fb[c] : 0.0f, 0.0f, 1.0f);
          se[task] += double(ca - cb) * (ca - cb);
          const double d8 = 255.0 * (core::LinearToSrgb(ca) - core::LinearToSrgb(cb));
          se8[task] += d8 * d8;
          ae8[task] += std::abs(d8);
          ++hist[task][std::min(kBins - 1, int(std::abs(d8) * 10.0))];
          mx[task] = std::max(mx[task], std::abs(d8));
        }
      }
    }
  });
  Fidelity f;
  f.samples = int64_t(px.size()) * int64_t(ls.size());
  double s = 0, s8 = 0, a8 = 0;
  std::vector<int64_t> all(kBins, 0);
  for (int t = 0; t < workers; ++t) {
    s += se[t], s8 += se8[t], a8 += ae8[t], f.max_abs_srgb8 = std::max(f.max_abs_srgb8, mx[t]);
    for (int bin = 0; bin < kBins; ++bin) all[bin] += hist[t][bin];
  }
  const double count = std::max<double>(1.0, 3.0 * double(f.samples));
  f.mean_abs_srgb8 = a8 / count;
  int64_t below = 0;
  for (int bin = 0; bin < kBins; ++bin) {
    below += all[bin];
    if (double(below) >= 0.99 * 3.0 * double(f.samples)) {
      f.p99_srgb8 = (bin + 1) / 10.0;
      break;
    }
  }
  f.mse = s / count;
  f.rmse_srgb8 = std::sqrt(s8 / count);
  f.psnr_db = f.mse > 1e-10 ? std::min(99.0, -10.0 * std::log10(f.mse)) : 99.0;
  return f;
}

double LossDb(double mse_export_vs_float, double mse_float_vs_data) {
  if (!(mse_float_vs_data > 0) || !(mse_export_vs_float > 0)) return 0.0;
  return 10.0 * std::log10(1.0 + mse_export_vs_float / mse_float_vs_data);
}

double FitMseFromReport(const core::Material& material) {
  if (material.source.empty()) return -1;
  std::filesystem::path report = material.source;
  report.replace_extension(".report.json");
  std::error_code ec;
  if (!std::filesystem::exists(report, ec)) return -1;
  try {
    const auto j = nlohmann::json::parse(core::ReadFile(report));
    // A display-valued material's export error is the 8-bit RMSE of clamped renderings (display
    // values), so its fit error is taken the same way: a fit of 8-bit codes reports it as
    // rmse_code8 (its rmse_metric), a --working-space display fit of a linear set, whose metrics
    // are linear radiance, as rmse_srgb8 (the decoded rendering's codes). Its PSNR counts the
    // unclamped sums (a PTM's negative shadows: uw gray 4.9 codes against 3.4 clamped).
    const nlohmann::json& metrics = j.at("metrics");
    const bool codes = metrics.value("rmse_metric", std::string()) == "rmse_code8";
    if (codes || j.value("working_space", std::string()) == "display") {
      const double rmse8 = metrics.at("fit").at(codes ? "rmse_code8" : "rmse_srgb8").get<double>() / 255.0;
      return std::isfinite(rmse8) && rmse8 > 0 ? rmse8 * rmse8 : -1;
    }
    const double psnr = j.at("metrics").at("fit").at("psnr_db").get<double>();
    if (!std::isfinite(psnr)) return -1;
    return std::pow(10.0, -psnr / 10.0);
  } catch (const std::exception&) {
    return -1;
  }
}

nlohmann::json LightsToJson(const std::vector<Eigen::Vector3f>& lights) {
  nlohmann::json a = nlohmann::json::array();
  for (const auto& l : lights)
    a.push_back({std::round(l.x() * 1e4) / 1e4, std::round(l.y() * 1e4) / 1e4, std::round(l.z() * 1e4) / 1e4});
  return a;
}

}  // namespace photorig::fit::exporter
