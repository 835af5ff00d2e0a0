#include "fit/linear_fit.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <sstream>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

struct BandStats {
  int64_t pixels = 0, samples = 0, weighted = 0, no_data = 0, ill = 0;
  double cond_sum = 0, cond_max = 0;
  void Add(const BandStats& o) {
    pixels += o.pixels, samples += o.samples, weighted += o.weighted, no_data += o.no_data;
    ill += o.ill, cond_sum += o.cond_sum, cond_max = std::max(cond_max, o.cond_max);
  }
};

struct Context {
  const FitInputs* in;
  const std::vector<int>* lights;
  const BlinnPhongParams* lobe;
  const LinearFitOptions* options;
  ModelKind kind;
  core::Material* material;
  int first = -1, cond = -1, rgb = -1;
};

template <typename Sample>
const Sample* StackBase(const core::ImageStack& stack);
template <>
const uint16_t* StackBase<uint16_t>(const core::ImageStack& stack) { return stack.U16(0).data(); }
template <>
const float* StackBase<float>(const core::ImageStack& stack) { return stack.F32(0).data(); }

template <int M, bool kSrf, bool kLrgb, typename Sample, typename Acc>
void SolveBand(const Context& ctx, int y0, int y1, BandStats* stats) {
  constexpr int kA = M * (M + 1) / 2;
  constexpr int kC = kLrgb ? 1 : 3;
  constexpr int kSums = kA + kC * M;               // LRGB: then ΣI_R, ΣI_G, ΣI_B, ΣY
  constexpr int kStride = kSums + (kLrgb ? 4 : 0) + 1;  // last: valid sample count
  const FitInputs& in = *ctx.in;
  const int width = in.width;

  std::vector<int64_t> pix;
  pix.reserve(std::size_t(y1 - y0) * width);
  for (int y = y0; y < y1; ++y)
    for (int x = 0; x < width; ++x) {
      const int64_t p = int64_t(y) * width + x;
      if (in.mask[p]) pix.push_back(p);
    }
  if (pix.empty()) return;
  const std::size_t n_pix = pix.size();
  std::vector<Acc> acc(n_pix * kStride, Acc(0));

  constexpr bool kU16 = std::is_same_v<Sample, uint16_t>;
  const float scale = kU16 ? 1.0f / 65535.0f : 1.0f;
  const float sat_f = in.validity.saturation / scale;
  const float black_f = in.validity.black / scale;
  const Sample* base = StackBase<Sample>(*in.stack);
  const std::size_t ppi = in.stack->pixels_per_image();
  const bool const_geometry = in.light_model == core::LightModel::kDirectional && !in.per_pixel_view;

  float kd[3] = {0, 0, 0}, ks[3] = {0, 0, 0}, ne[3] = {1, 1, 1};
  bool shared_n = true;
  if (kSrf) {
    for (int c = 0; c < 3; ++c) {
      kd[c] = float(ctx.lobe->kd[c]);
      ks[c] = ctx.lobe->lobe ? float(ctx.lobe->ks[c]) : 0.0f;
      ne[c] = float(ctx.lobe->n[c]);
    }
    shared_n = ne[0] == ne[1] && ne[1] == ne[2];
  }
  // Below this N·H the specular term is < e^-20 ≈ 2e-9 of ks: skip exp/log there (most
  // samples for a sharp lobe; the hot loop's cost is otherwise the pow).
  float spec_cut[3];
  for (int c = 0; c < 3; ++c) spec_cut[c] = std::exp(-20.0f / std::max(1.0f, ne[c]));

  for (int k : *ctx.lights) {
    const Sample* img = base + std::size_t(k) * ppi * 3;
    const float g[3] = {in.gain[k][0] * scale, in.gain[k][1] * scale, in.gain[k][2] * scale};
    float l[3] = {0, 0, 1}, v[3] = {0, 0, 1}, h[3] = {0, 0, 1}, b[M] = {};
    if (const_geometry) {
      in.LightAt(k, 0, l);
      in.ViewAt(0, v);
      core::HalfVector(l, v, h);
      if constexpr (kSrf) {
        b[0] = h[0], b[1] = h[1], b[2] = h[2];
      } else {
        LinearBasis(ctx.kind, l, b);
      }
    }
    for (std::size_t i = 0; i < n_pix; ++i) {
      const int64_t p = pix[i];
      const Sample* s = img + 3 * p;
      const float s0 = float(s[0]), s1 = float(s[1]), s2 = float(s[2]);
      const float mx = std::max(s0, std::max(s1, s2));
      if (mx >= sat_f || mx <= black_f) continue;
      if (!const_geometry) {
        in.LightAt(k, p, l);
        in.ViewAt(p, v);
        core::HalfVector(l, v, h);
        if constexpr (kSrf) {
          b[0] = h[0], b[1] = h[1], b[2] = h[2];
        } else {
          LinearBasis(ctx.kind, l, b);
        }
      }
      float t[3];
      const float ic[3] = {s0 * g[0], s1 * g[1], s2 * g[2]};
      Acc* a = &acc[i * kStride];
      if constexpr (kSrf) {
        const float* nrm = &in.normals[3 * p];
        const float nl = nrm[0] * l[0] + nrm[1] * l[1] + nrm[2] * l[2];
        if (!(nl > 0.0f)) continue;
        const float nh = nrm[0] * h[0] + nrm[1] * h[1] + nrm[2] * h[2];
        if (shared_n) {
          const float spec = nh > spec_cut[0] ? core::ClampedPow(nh, ne[0]) : 0.0f;
          for (int c = 0; c < 3; ++c) t[c] = ic[c] - (kd[c] * nl + ks[c] * spec);
        } else {
          for (int c = 0; c < 3; ++c)
            t[c] = ic[c] - (kd[c] * nl + (nh > spec_cut[c] ? ks[c] * core::ClampedPow(nh, ne[c]) : 0.0f));
        }
      } else if constexpr (kLrgb) {
        t[0] = (ic[0] + ic[1] + ic[2]) * (1.0f / 3.0f);
        a[kSums + 0] += ic[0], a[kSums + 1] += ic[1], a[kSums + 2] += ic[2], a[kSums + 3] += t[0];
      } else {
        t[0] = ic[0], t[1] = ic[1], t[2] = ic[2];
      }
      int q = 0;
      for (int r = 0; r < M; ++r)
        for (int c2 = r; c2 < M; ++c2) a[q++] += Acc(b[r] * b[c2]);
      for (int c = 0; c < kC; ++c)
        for (int r = 0; r < M; ++r) a[kA + c * M + r] += Acc(b[r] * t[c]);
      a[kStride - 1] += Acc(1);
    }
  }

  // Solve per pixel.
  const double lambda = ctx.options->lambda;
  core::Material& mat = *ctx.material;
  const int nch = mat.channels();
  stats->samples += int64_t(n_pix) * int64_t(ctx.lights->size());
  for (std::size_t i = 0; i < n_pix; ++i) {
    const Acc* a = &acc[i * kStride];
    float* out = mat.data() + std::size_t(pix[i]) * nch;
    ++stats->pixels;
    const int64_t count = int64_t(a[kStride - 1]);
    stats->weighted += count;
    if (count == 0) {
      ++stats->no_data;
      if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
      if (kLrgb) out[ctx.rgb] = out[ctx.rgb + 1] = out[ctx.rgb + 2] = 0.0f;
      continue;  // coefficients stay 0
    }
    Eigen::Matrix<double, M, M> A;
    int q = 0;
    for (int r = 0; r < M; ++r)
      for (int c2 = r; c2 < M; ++c2) A(r, c2) = A(c2, r) = double(a[q++]);
    const double trace = A.trace();
    const Eigen::Matrix<double, M, M> A_data = A;  // conditioning of the data, before λ
    if (ctx.cond >= 0) {
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, M, M>> eig;
      if constexpr (M == 3) {
        eig.computeDirect(A_data, Eigen::EigenvaluesOnly);
      } else {
        eig.compute(A_data, Eigen::EigenvaluesOnly);
      }
      const double lo = std::max(eig.eigenvalues().minCoeff(), 1e-300);
      const double hi = std::max(eig.eigenvalues().maxCoeff(), lo);
      double cond = std::log10(hi / lo);
      if (!std::isfinite(cond)) cond = kCondNoData;
      cond = std::min<double>(cond, kCondNoData);
      out[ctx.cond] = float(cond);
      stats->cond_sum += cond;
      stats->cond_max = std::max(stats->cond_max, cond);
      if (cond > ctx.options->ill_conditioned_log10) ++stats->ill;
    }
    const double lam = lambda * trace / M + 1e-12 * std::max(trace, 1.0);
    A.diagonal().array() += lam;
    Eigen::LLT<Eigen::Matrix<double, M, M>> llt(A);
    if (llt.info() != Eigen::Success) {
      ++stats->no_data;
      if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
      continue;
    }
    for (int c = 0; c < kC; ++c) {
      Eigen::Matrix<double, M, 1> rhs;
      for (int r = 0; r < M; ++r) rhs(r) = double(a[kA + c * M + r]);
      const Eigen::Matrix<double, M, 1> x = llt.solve(rhs);
      for (int r = 0; r < M; ++r) out[ctx.first + c * M + r] = std::isfinite(x(r)) ? float(x(r)) : 0.0f;
    }
    if constexpr (kLrgb) {
      const double sum_y = double(a[kSums + 3]);
      for (int c = 0; c < 3; ++c) {
        const double r = sum_y > 0 ? double(a[kSums + c]) / sum_y : 1.0;
        out[ctx.rgb + c] = std::isfinite(r) ? float(r) : 1.0f;
      }
    }
  }
}

template <int M, bool kSrf, bool kLrgb>
void SolveBandAny(const Context& ctx, int y0, int y1, BandStats* stats) {
  if (ctx.in->stack->storage() == core::StackStorage::kUInt16)
    SolveBand<M, kSrf, kLrgb, uint16_t, std::conditional_t<kSrf, float, double>>(ctx, y0, y1, stats);
  else
    SolveBand<M, kSrf, kLrgb, float, std::conditional_t<kSrf, float, double>>(ctx, y0, y1, stats);
}

}  // namespace

bool LinearFitOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(lambda >= 0 && lambda <= 1)) return fail("lambda = " + std::to_string(lambda) + ": expected in [0, 1]");
  if (band_rows < 1) return fail("band_rows = " + std::to_string(band_rows) + ": expected >= 1");
  if (threads < 0) return fail("threads = " + std::to_string(threads) + ": expected >= 0");
  return true;
}

std::string LinearFitSummary::BriefReport() const {
  if (!run) return "linear fit: not run";
  std::ostringstream s;
  s << "linear fit: " << pixels << " pixels, " << samples << " pixel-samples (" << weighted_samples
    << " weighted), " << no_data_pixels << " without data, " << ill_conditioned_pixels
    << " ill-conditioned, cond log10 mean " << cond_log10_mean << " max " << cond_log10_max << ", "
    << seconds << " s";
  return s.str();
}

core::Material NewMaterial(ModelKind kind, const FitInputs& in) {
  core::Material mat(in.width, in.height, MaterialChannels(kind));
  mat.model = ModelName(kind);
  const int nch = mat.channels();
  for (int64_t p = 0; p < in.pixels(); ++p) {
    float* out = mat.data() + std::size_t(p) * nch;
    out[0] = in.mask[p] ? 1.0f : 0.0f;
    for (int a = 0; a < 3; ++a) out[1 + a] = in.normals[3 * p + a];
  }
  mat.params["view"] = {in.view.x(), in.view.y(), in.view.z()};
  mat.params["light_model"] = core::ToString(in.light_model);
  if (in.camera) {
    const auto& intr = in.camera->intrinsics;
    const Eigen::Matrix3d r = in.camera->cam_from_sample.rotation();
    const Eigen::Vector3d t = in.camera->cam_from_sample.translation();
    nlohmann::json rot = nlohmann::json::array();
    for (int i = 0; i < 3; ++i) rot.push_back({r(i, 0), r(i, 1), r(i, 2)});
    mat.params["camera"] = {{"fx", intr.fx}, {"fy", intr.fy}, {"cx", intr.cx}, {"cy", intr.cy},
                            {"cam_from_sample", {{"rotation", rot}, {"translation_mm", {t.x(), t.y(), t.z()}}}}};
  }
  return mat;
}

LinearFitSummary FitLinear(const FitInputs& inputs, const std::vector<int>& lights,
                           const BlinnPhongParams* lobe, const LinearFitOptions& options,
                           core::Material* material) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto kind = ParseModelName(material->model);
  PHOTORIG_CHECK(kind.has_value());
  PHOTORIG_CHECK(LinearTerms(*kind) > 0);
  PHOTORIG_CHECK(*kind != ModelKind::kPhongSrf || lobe != nullptr);
  const auto start = std::chrono::steady_clock::now();
  Context ctx{&inputs, &lights, lobe, &options, *kind, material};
  const auto names = MaterialChannels(*kind);
  ctx.first = material->RequireChannel(names[4]);
  if (*kind == ModelKind::kPhongSrf) ctx.cond = material->RequireChannel("cond");
  if (*kind == ModelKind::kPtmLrgb) ctx.rgb = material->RequireChannel("rgb.R");

  const int rows = inputs.row_end - inputs.row_begin;
  const int bands = rows <= 0 ? 0 : (rows + options.band_rows - 1) / options.band_rows;
  std::vector<BandStats> per_worker(ResolveThreads(options.threads));
  ParallelFor(bands, options.threads, [&](int band, int worker) {
    const int y0 = inputs.row_begin + band * options.band_rows;
    const int y1 = std::min(inputs.row_end, y0 + options.band_rows);
    BandStats* st = &per_worker[worker];
    switch (*kind) {
      case ModelKind::kPhongSrf: SolveBandAny<3, true, false>(ctx, y0, y1, st); break;
      case ModelKind::kPtm: SolveBandAny<6, false, false>(ctx, y0, y1, st); break;
      case ModelKind::kPtmLrgb: SolveBandAny<6, false, true>(ctx, y0, y1, st); break;
      case ModelKind::kHsh2: SolveBandAny<4, false, false>(ctx, y0, y1, st); break;
      case ModelKind::kHsh3: SolveBandAny<9, false, false>(ctx, y0, y1, st); break;
      default: break;  // no per-pixel linear terms (phong) or fitted by FitResidual
    }
  });
  BandStats total;
  for (const auto& s : per_worker) total.Add(s);
  LinearFitSummary summary;
  summary.run = true;
  summary.pixels = total.pixels;
  summary.samples = total.samples;
  summary.weighted_samples = total.weighted;
  summary.no_data_pixels = total.no_data;
  summary.ill_conditioned_pixels = total.ill;
  const int64_t solved = total.pixels - total.no_data;
  summary.cond_log10_mean = solved > 0 ? total.cond_sum / double(solved) : 0.0;
  summary.cond_log10_max = total.cond_max;
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace photorig::fit
