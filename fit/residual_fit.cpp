#include "fit/residual_fit.h"

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cmath>

#include "core/blinn_phong.h"
#include "core/error.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

constexpr int kMaxTerms = 6;
constexpr int kSym = kMaxTerms * (kMaxTerms + 1) / 2;
constexpr int kStride = kSym + 3 * kMaxTerms + 1;  // normal matrix, 3 right-hand sides, count

struct BandStats {
  int64_t pixels = 0, samples = 0, weighted = 0, no_data = 0;
};

}  // namespace

LinearFitSummary FitResidual(const FitInputs& in, const std::vector<int>& lights, const BlinnPhongParams* lobe,
                             const LinearFitOptions& options, core::Material* material) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto kind_opt = ParseModelName(material->model);
  PHOTORIG_CHECK(kind_opt.has_value());
  const ModelKind kind = *kind_opt;
  PHOTORIG_CHECK(IsResidualModel(kind));
  PHOTORIG_CHECK(!UsesLobe(kind) || lobe != nullptr);
  const auto start = std::chrono::steady_clock::now();
  const int m = LinearTerms(kind);
  PHOTORIG_CHECK(m >= 1 && m <= kMaxTerms);
  const int first = material->RequireChannel(core::TermChannels(kind)[0]);
  const core::Basis basis = core::ModelInfo(kind).basis;
  const bool uses_lobe = UsesLobe(kind);
  const int nch = material->channels();

  float kd[3] = {0, 0, 0}, ks[3] = {0, 0, 0}, ne[3] = {1, 1, 1};
  if (uses_lobe)
    for (int c = 0; c < 3; ++c) {
      kd[c] = float(lobe->kd[c]);
      ks[c] = lobe->lobe ? float(lobe->ks[c]) : 0.0f;
      ne[c] = float(lobe->n[c]);
    }
  const bool u16 = in.stack->storage() == core::StackStorage::kUInt16;
  const uint16_t* base16 = u16 ? in.stack->U16(0).data() : nullptr;
  const float* base32 = u16 ? nullptr : in.stack->F32(0).data();
  const std::size_t ppi = in.stack->pixels_per_image();
  const int64_t row_off = int64_t(in.stack_row0) * in.width;  // the stack may start at a later row

  const int rows = in.row_end - in.row_begin;
  const int bands = rows <= 0 ? 0 : (rows + options.band_rows - 1) / options.band_rows;
  std::vector<BandStats> per_worker(ResolveThreads(options.threads));
  ParallelFor(bands, options.threads, [&](int band, int worker) {
    const int y0 = in.row_begin + band * options.band_rows;
    const int y1 = std::min(in.row_end, y0 + options.band_rows);
    std::vector<int64_t> pix;
    for (int y = y0; y < y1; ++y)
      for (int x = 0; x < in.width; ++x) {
        const int64_t p = int64_t(y) * in.width + x;
        if (in.mask[p]) pix.push_back(p);
      }
    if (pix.empty()) return;
    std::vector<double> acc(pix.size() * kStride, 0.0);
    for (int k : lights) {
      const float scale = u16 ? 1.0f / 65535.0f : 1.0f;
      const float g[3] = {in.gain[k][0] * scale, in.gain[k][1] * scale, in.gain[k][2] * scale};
      for (std::size_t i = 0; i < pix.size(); ++i) {
        const int64_t p = pix[i];
        const std::size_t at = (std::size_t(k) * ppi + std::size_t(p - row_off)) * 3;
        float s[3];
        for (int c = 0; c < 3; ++c) s[c] = u16 ? float(base16[at + c]) : base32[at + c];
        const float mx = std::max(s[0], std::max(s[1], s[2])) * scale;
        if (mx >= in.validity.saturation || mx <= in.validity.black) continue;
        float l[3], v[3], h[3], b[kMaxTerms];
        in.LightAt(k, p, l);
        in.ViewAt(p, v);
        core::HalfVector(l, v, h);
        const float* nrm = in.NormalAt(p);
        const float nl = core::Dot3(nrm, l);
        if (!(nl > 0.0f)) continue;
        const float nh = core::Dot3(nrm, h);
        core::PixelBasis(basis, nrm, l, h, b);
        double* a = &acc[i * kStride];
        int q = 0;
        for (int r = 0; r < m; ++r)
          for (int c2 = r; c2 < m; ++c2) a[q++] += double(b[r]) * b[c2];
        float spec[3] = {0, 0, 0};
        if (uses_lobe) {  // one power for the channels that share n (all, by default)
          spec[0] = core::ClampedPow(nh, ne[0]);
          for (int c = 1; c < 3; ++c) spec[c] = ne[c] == ne[0] ? spec[0] : core::ClampedPow(nh, ne[c]);
        }
        for (int c = 0; c < 3; ++c) {
          float t = s[c] * g[c];
          if (uses_lobe) t -= kd[c] * nl + ks[c] * spec[c];
          for (int r = 0; r < m; ++r) a[kSym + c * kMaxTerms + r] += double(b[r]) * t;
        }
        a[kStride - 1] += 1.0;
      }
    }
    BandStats& st = per_worker[worker];
    st.samples += int64_t(pix.size()) * int64_t(lights.size());
    for (std::size_t i = 0; i < pix.size(); ++i) {
      const double* a = &acc[i * kStride];
      float* out = material->data() + std::size_t(pix[i]) * nch;
      ++st.pixels;
      st.weighted += int64_t(a[kStride - 1]);
      if (a[kStride - 1] == 0) {
        ++st.no_data;
        continue;
      }
      Eigen::MatrixXd A(m, m);
      int q = 0;
      for (int r = 0; r < m; ++r)
        for (int c2 = r; c2 < m; ++c2) A(r, c2) = A(c2, r) = a[q++];
      const double trace = A.trace();
      A.diagonal().array() += options.lambda * trace / m + 1e-12 * std::max(trace, 1.0);
      Eigen::LLT<Eigen::MatrixXd> llt(A);
      if (llt.info() != Eigen::Success) {
        ++st.no_data;
        continue;
      }
      for (int c = 0; c < 3; ++c) {
        Eigen::VectorXd rhs(m);
        for (int r = 0; r < m; ++r) rhs(r) = a[kSym + c * kMaxTerms + r];
        const Eigen::VectorXd x = llt.solve(rhs);
        for (int r = 0; r < m; ++r) out[first + c * m + r] = std::isfinite(x(r)) ? float(x(r)) : 0.0f;
      }
    }
  });
  LinearFitSummary summary;
  summary.run = true;
  for (const auto& s : per_worker) {
    summary.pixels += s.pixels, summary.samples += s.samples;
    summary.weighted_samples += s.weighted, summary.no_data_pixels += s.no_data;
  }
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace photorig::fit
