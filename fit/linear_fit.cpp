#include "fit/linear_fit.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <sstream>
#include <type_traits>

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
const uint16_t* StackBase<uint16_t>(const core::ImageStack& stack) {
  return stack.U16(0).data();
}
template <>
const float* StackBase<float>(const core::ImageStack& stack) {
  return stack.F32(0).data();
}

// log10 of the condition number of a symmetric positive semi-definite 3×3 matrix, without
// trigonometry (Eigen's computeDirect costs more than the rest of a pixel's solve): the
// largest eigenvalue by Newton's method on the characteristic polynomial from trace(A) (an
// upper bound, so the iteration decreases monotonically onto it), then the other two from
// the deflated quadratic x² − (p − λmax)·x + det/λmax.
double Log10Cond3(const Eigen::Matrix3d& a) {
  const double p = a.trace();
  const double q = a(0, 0) * a(1, 1) - a(0, 1) * a(0, 1) + a(0, 0) * a(2, 2) - a(0, 2) * a(0, 2) + a(1, 1) * a(2, 2) -
                   a(1, 2) * a(1, 2);
  const double r = a.determinant();
  if (!(p > 0)) return kCondNoData;
  double x = p;
  for (int it = 0; it < 100; ++it) {
    const double f = ((x - p) * x + q) * x - r;
    const double df = (3 * x - 2 * p) * x + q;
    if (!(df > 0)) break;
    const double step = f / df;
    x -= step;
    if (std::fabs(step) <= 1e-15 * p) break;
  }
  const double hi = x;
  const double b = std::max(0.0, p - hi), c = std::max(0.0, r / hi);
  const double mid = 0.5 * (b + std::sqrt(std::max(0.0, b * b - 4 * c)));
  const double lo = mid > 0 ? c / mid : 0.0;
  return std::log10(hi / std::max(lo, 1e-300));
}

// Solves one pixel's accumulated normal equations `a` (layout of SolveBand: the upper
// triangle of AᵀWA, kC right-hand sides of M, LRGB sums, then the valid-sample count) and
// writes its coefficients (and cond / rgb) to the material.
template <int M, bool kLrgb, typename Acc>
void SolvePixel(const Context& ctx, const Acc* a, int64_t pixel, BandStats* stats) {
  constexpr int kA = M * (M + 1) / 2;
  constexpr int kC = kLrgb ? 1 : 3;
  constexpr int kSums = kA + kC * M;
  constexpr int kStride = kSums + (kLrgb ? 4 : 0) + 1;
  core::Material& mat = *ctx.material;
  float* out = mat.data() + std::size_t(pixel) * mat.channels();
  ++stats->pixels;
  const int64_t count = int64_t(a[kStride - 1]);
  stats->weighted += count;
  if (count == 0) {
    ++stats->no_data;
    if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
    if (kLrgb) out[ctx.rgb] = out[ctx.rgb + 1] = out[ctx.rgb + 2] = 0.0f;
    return;  // coefficients stay 0
  }
  Eigen::Matrix<double, M, M> A;
  int q = 0;
  for (int r = 0; r < M; ++r)
    for (int c2 = r; c2 < M; ++c2) A(r, c2) = A(c2, r) = double(a[q++]);
  const double trace = A.trace();
  if (ctx.cond >= 0) {
    // Conditioning of the data, before λ.
    double cond;
    if constexpr (M == 3) {
      cond = Log10Cond3(A);
    } else {
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, M, M>> eig(A, Eigen::EigenvaluesOnly);
      const double lo = std::max(eig.eigenvalues().minCoeff(), 1e-300);
      const double hi = std::max(eig.eigenvalues().maxCoeff(), lo);
      cond = std::log10(hi / lo);
    }
    if (!std::isfinite(cond)) cond = kCondNoData;
    cond = std::min<double>(cond, kCondNoData);
    out[ctx.cond] = float(cond);
    stats->cond_sum += cond;
    stats->cond_max = std::max(stats->cond_max, cond);
    if (cond > ctx.options->ill_conditioned_log10) ++stats->ill;
  }
  const double lam = ctx.options->lambda * trace / M + 1e-12 * std::max(trace, 1.0);
  if constexpr (M == 3 && !kLrgb) {
    // The residual stage's 3×3 systems: Cholesky written out (Eigen's LLT steps in Eigen's
    // order, the same pivot test, without its set-up and L1 norm), one factorisation for the
    // three right-hand sides.
    const double l00s = A(0, 0) + lam;
    if (l00s <= 0) {
      ++stats->no_data;
      if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
      return;
    }
    const double l00 = std::sqrt(l00s);
    const double l10 = A(1, 0) / l00, l20 = A(2, 0) / l00;
    const double l11s = (A(1, 1) + lam) - l10 * l10;
    if (l11s <= 0) {
      ++stats->no_data;
      if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
      return;
    }
    const double l11 = std::sqrt(l11s);
    const double l21 = (A(2, 1) - l20 * l10) / l11;
    const double l22s = (A(2, 2) + lam) - (l20 * l20 + l21 * l21);
    if (l22s <= 0) {
      ++stats->no_data;
      if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
      return;
    }
    const double l22 = std::sqrt(l22s);
    for (int c = 0; c < kC; ++c) {
      const double b0 = double(a[kA + c * M]), b1 = double(a[kA + c * M + 1]), b2 = double(a[kA + c * M + 2]);
      const double y0 = b0 / l00;
      const double y1 = (b1 - l10 * y0) / l11;
      const double y2 = (b2 - l20 * y0 - l21 * y1) / l22;
      const double x2 = y2 / l22;
      const double x1 = (y1 - l21 * x2) / l11;
      const double x0 = (y0 - l20 * x2 - l10 * x1) / l00;
      const double x[3] = {x0, x1, x2};
      for (int r = 0; r < 3; ++r) out[ctx.first + c * M + r] = std::isfinite(x[r]) ? float(x[r]) : 0.0f;
    }
    return;
  }
  A.diagonal().array() += lam;
  Eigen::LLT<Eigen::Matrix<double, M, M>> llt(A);
  if (llt.info() != Eigen::Success) {
    ++stats->no_data;
    if (ctx.cond >= 0) out[ctx.cond] = kCondNoData;
    return;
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

// Masked pixels of rows [y0, y1) as runs of consecutive pixels: (first pixel index, length).
void MaskRuns(const FitInputs& in, int y0, int y1, std::vector<std::pair<int64_t, int>>* runs) {
  runs->clear();
  for (int y = y0; y < y1; ++y) {
    const uint8_t* m = &in.mask[std::size_t(y) * in.width];
    for (int x = 0; x < in.width;) {
      if (!m[x]) {
        ++x;
        continue;
      }
      int e = x + 1;
      while (e < in.width && m[e]) ++e;
      runs->emplace_back(int64_t(y) * in.width + x, e - x);
      x = e;
    }
  }
}

// Float vectors of 4 and 8 lanes (GCC/Clang vector extensions). The 4-lane kernel is plain
// SSE2 on x86-64 (NEON on ARM); the 8-lane one is compiled for AVX2 only (without FMA, so
// every product and sum is rounded exactly as in the 4-lane kernel and the scalar tail: the
// results are bit-identical whichever runs) and chosen at run time when the CPU has it.
typedef float V4 __attribute__((vector_size(16)));
typedef int32_t V4i __attribute__((vector_size(16)));
typedef float V8 __attribute__((vector_size(32)));
typedef int32_t V8i __attribute__((vector_size(32)));

// The inner loop of SolveSrfBandConst over one run of `len` pixels: weights (0 or 1, as a
// multiplier: no branch), δ and the normal-equation sums into acc[j] + i0 (6 of AᵀWA, 9
// right-hand sides, count). sizeof(V) / 4 pixels a step, then a scalar tail doing the same sums.
template <typename V, typename Vi, typename Sample>
__attribute__((always_inline)) inline void AccumulateImpl(const Sample* s, int len, const float* nl_in,
                                                          const float* const* spec, const float* g, const float* kd,
                                                          const float* hh, const float* h, float sat_f, float black_f,
                                                          float* const* acc, std::size_t i0) {
  constexpr int kLanes = int(sizeof(V) / sizeof(float));
  // Unaligned loads and accumulating stores (macros: a helper taking or returning an 8-lane
  // vector would be compiled for the default target and change the ABI).
#define PHOTORIG_LOADV(dst, src) \
  V dst;                         \
  std::memcpy(&dst, (src), sizeof dst)
#define PHOTORIG_ADDV(dst, v)               \
  do {                                      \
    PHOTORIG_LOADV(sum_, (dst));            \
    sum_ += (v);                            \
    std::memcpy((dst), &sum_, sizeof sum_); \
  } while (0)
  float* a[16];
  for (int j = 0; j < 16; ++j) a[j] = acc[j] + i0;
  int x = 0;
  const V zero = V{} + 0.0f, one = zero + 1.0f;
  const V vsat = zero + sat_f, vblack = zero + black_f;
  for (; x + kLanes <= len; x += kLanes) {
    const Sample* p = s + 3 * x;
    V c0, c1, c2;
    if constexpr (kLanes == 8 && std::is_same_v<Sample, uint16_t>) {
      // De-interleave 8 RGB pixels (24 u16) by widening to 32 bits and two-source shuffles
      // (vpermd/vpblendd under AVX2) instead of 24 scalar loads and inserts; the values are
      // the same (u16 → int → float is exact).
      typedef uint16_t U16x8 __attribute__((vector_size(16)));
      U16x8 w0, w1, w2;
      std::memcpy(&w0, p, sizeof w0);
      std::memcpy(&w1, p + 8, sizeof w1);
      std::memcpy(&w2, p + 16, sizeof w2);
      const Vi va = __builtin_convertvector(w0, Vi), vb = __builtin_convertvector(w1, Vi),
               vc = __builtin_convertvector(w2, Vi);
#if defined(__clang__)
#define PHOTORIG_SHUFFLE2(x, y, ...) __builtin_shufflevector(x, y, __VA_ARGS__)
#else
#define PHOTORIG_SHUFFLE2(x, y, ...) __builtin_shuffle(x, y, Vi{__VA_ARGS__})
#endif
      const Vi r = PHOTORIG_SHUFFLE2(PHOTORIG_SHUFFLE2(va, vb, 0, 3, 6, 9, 12, 15, 0, 0), vc, 0, 1, 2, 3, 4, 5, 10, 13);
      const Vi gr =
          PHOTORIG_SHUFFLE2(PHOTORIG_SHUFFLE2(va, vb, 1, 4, 7, 10, 13, 0, 0, 0), vc, 0, 1, 2, 3, 4, 8, 11, 14);
      const Vi bl =
          PHOTORIG_SHUFFLE2(PHOTORIG_SHUFFLE2(va, vb, 2, 5, 8, 11, 14, 0, 0, 0), vc, 0, 1, 2, 3, 4, 9, 12, 15);
#undef PHOTORIG_SHUFFLE2
      c0 = __builtin_convertvector(r, V);
      c1 = __builtin_convertvector(gr, V);
      c2 = __builtin_convertvector(bl, V);
    } else {
      for (int j = 0; j < kLanes; ++j)
        c0[j] = float(p[3 * j]), c1[j] = float(p[3 * j + 1]), c2[j] = float(p[3 * j + 2]);
    }
    const V m01 = c0 > c1 ? c0 : c1;
    const V mx = m01 > c2 ? m01 : c2;
    PHOTORIG_LOADV(nl, nl_in + x);
    PHOTORIG_LOADV(sp0, spec[0] + x);
    PHOTORIG_LOADV(sp1, spec[1] + x);
    PHOTORIG_LOADV(sp2, spec[2] + x);
    const Vi valid = (mx < vsat) & (mx > vblack) & (nl > zero);
    const V w = valid ? one : zero;
    const V t0 = w * (c0 * g[0] - (kd[0] * nl + sp0));
    const V t1 = w * (c1 * g[1] - (kd[1] * nl + sp1));
    const V t2 = w * (c2 * g[2] - (kd[2] * nl + sp2));
    for (int j = 0; j < 6; ++j) PHOTORIG_ADDV(a[j] + x, w * hh[j]);
    for (int r = 0; r < 3; ++r) {
      PHOTORIG_ADDV(a[6 + r] + x, h[r] * t0);
      PHOTORIG_ADDV(a[9 + r] + x, h[r] * t1);
      PHOTORIG_ADDV(a[12 + r] + x, h[r] * t2);
    }
    PHOTORIG_ADDV(a[15] + x, w);
  }
#undef PHOTORIG_LOADV
#undef PHOTORIG_ADDV
  for (; x < len; ++x) {
    const float c[3] = {float(s[3 * x]), float(s[3 * x + 1]), float(s[3 * x + 2])};
    const float mx = std::max(c[0], std::max(c[1], c[2]));
    const float nl = nl_in[x];
    const float w = mx < sat_f && mx > black_f && nl > 0.0f ? 1.0f : 0.0f;
    float t[3];
    for (int ch = 0; ch < 3; ++ch) t[ch] = w * (c[ch] * g[ch] - (kd[ch] * nl + spec[ch][x]));
    for (int j = 0; j < 6; ++j) a[j][x] += w * hh[j];
    for (int ch = 0; ch < 3; ++ch)
      for (int r = 0; r < 3; ++r) a[6 + 3 * ch + r][x] += h[r] * t[ch];
    a[15][x] += w;
  }
}

#define PHOTORIG_ACCUMULATE_ARGS                                                                           \
  const Sample *s, int len, const float *nl_in, const float *const *spec, const float *g, const float *kd, \
      const float *hh, const float *h, float sat_f, float black_f, float *const *acc, std::size_t i0
#define PHOTORIG_ACCUMULATE_PASS s, len, nl_in, spec, g, kd, hh, h, sat_f, black_f, acc, i0

template <typename Sample>
void Accumulate4(PHOTORIG_ACCUMULATE_ARGS) {
  AccumulateImpl<V4, V4i>(PHOTORIG_ACCUMULATE_PASS);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
template <typename Sample>
__attribute__((target("avx2"))) void Accumulate8(PHOTORIG_ACCUMULATE_ARGS) {
  AccumulateImpl<V8, V8i>(PHOTORIG_ACCUMULATE_PASS);
}
bool UseAvx2() {
  static const bool avx2 = [] {
    if (const char* env = std::getenv("PHOTORIG_NO_AVX2"); env && *env && *env != '0') return false;
    __builtin_cpu_init();
    return __builtin_cpu_supports("avx2") != 0;
  }();
  return avx2;
}
#endif

template <typename Sample>
void Accumulate(PHOTORIG_ACCUMULATE_ARGS) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (UseAvx2()) return Accumulate8<Sample>(PHOTORIG_ACCUMULATE_PASS);
#endif
  Accumulate4<Sample>(PHOTORIG_ACCUMULATE_PASS);
}
#undef PHOTORIG_ACCUMULATE_ARGS
#undef PHOTORIG_ACCUMULATE_PASS

// N·L and N·H of a run of pixels (normals as three arrays) for one light; whether any N·H
// exceeds `cut` (a specular term to evaluate). An int reduction, so that the loop vectorises;
// 8 lanes under AVX2 (no FMA: the same rounding as the default build).
__attribute__((always_inline)) inline bool CosinesImpl(const float* rx, const float* ry, const float* rz, int len,
                                                       const float* l, const float* h, float cut, float* nl_out,
                                                       float* nh_out) {
  const float l0 = l[0], l1 = l[1], l2 = l[2], h0 = h[0], h1 = h[1], h2 = h[2];
  int any = 0;
  for (int x = 0; x < len; ++x) {
    nl_out[x] = rx[x] * l0 + ry[x] * l1 + rz[x] * l2;
    const float nh = rx[x] * h0 + ry[x] * h1 + rz[x] * h2;
    nh_out[x] = nh;
    any |= nh > cut;
  }
  return any != 0;
}

bool Cosines4(const float* rx, const float* ry, const float* rz, int len, const float* l, const float* h, float cut,
              float* nl_out, float* nh_out) {
  return CosinesImpl(rx, ry, rz, len, l, h, cut, nl_out, nh_out);
}

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
__attribute__((target("avx2"))) bool Cosines8(const float* rx, const float* ry, const float* rz, int len,
                                              const float* l, const float* h, float cut, float* nl_out, float* nh_out) {
  return CosinesImpl(rx, ry, rz, len, l, h, cut, nl_out, nh_out);
}
#endif

bool Cosines(const float* rx, const float* ry, const float* rz, int len, const float* l, const float* h, float cut,
             float* nl_out, float* nh_out) {
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
  if (UseAvx2()) return Cosines8(rx, ry, rz, len, l, h, cut, nl_out, nh_out);
#endif
  return Cosines4(rx, ry, rz, len, l, h, cut, nl_out, nh_out);
}

// The paper's residual stage for directional lights and an orthographic view (H and the 6
// products H·Hᵀ are constants of each light): the same sums as SolveBand<3, true, ...> in
// the same order, but structure-of-arrays accumulators, masked runs read contiguously and
// the weights (0 or 1) applied as a multiplier, so the inner loop has no branch and
// vectorises. The specular pow is evaluated (scalar) only where N·H exceeds the cut-off.
template <typename Sample>
void SolveSrfBandConst(const Context& ctx, int y0, int y1, BandStats* stats) {
  const FitInputs& in = *ctx.in;
  // Tiles of at most kTile pixels (masked runs, long ones split): a tile's 16 accumulator
  // arrays (16 KiB) stay in L1 while every light streams through them.
  constexpr int kTile = 256;
  constexpr int kStride = 16;  // 6 (AᵀWA) + 9 (3 right-hand sides) + count, as SolveBand<3>
  std::vector<std::pair<int64_t, int>> runs, split;
  MaskRuns(in, y0, y1, &runs);
  for (const auto& r : runs)
    for (int x = 0; x < r.second; x += kTile) split.emplace_back(r.first + x, std::min(kTile, r.second - x));
  runs.swap(split);
  if (runs.empty()) return;
  // Accumulators and per-pixel normals, one array each (structure of arrays).
  std::vector<float> store((kStride + 3) * kTile);
  float* acc[kStride];
  for (int j = 0; j < kStride; ++j) acc[j] = store.data() + std::size_t(j) * kTile;
  float* nx = store.data() + std::size_t(kStride) * kTile;
  float* ny = nx + kTile;
  float* nz = ny + kTile;
  constexpr bool kU16 = std::is_same_v<Sample, uint16_t>;
  const float scale = kU16 ? 1.0f / 65535.0f : 1.0f;
  const float sat_f = in.validity.saturation / scale;
  const float black_f = in.validity.black / scale;
  const Sample* base = StackBase<Sample>(*in.stack);
  const int64_t row_off = int64_t(in.stack_row0) * in.width;  // the stack may start at a later row
  const std::size_t ppi = in.stack->pixels_per_image();
  float kd[3], ks[3], ne[3], cut[3];
  for (int c = 0; c < 3; ++c) {
    kd[c] = float(ctx.lobe->kd[c]);
    ks[c] = ctx.lobe->lobe ? float(ctx.lobe->ks[c]) : 0.0f;
    ne[c] = float(ctx.lobe->n[c]);
    // Below this N·H the specular term is < e^-20 ≈ 2e-9 of ks: no exp/log there.
    cut[c] = std::exp(-20.0f / std::max(1.0f, ne[c]));
  }
  const bool shared_n = ne[0] == ne[1] && ne[1] == ne[2];
  const float cut_min = std::min(cut[0], std::min(cut[1], cut[2]));
  // Per-run scratch: N·L, N·H and the specular term of each channel.
  const int longest = kTile;
  std::vector<float> scratch(5 * std::size_t(longest));
  float* s_nl = scratch.data();
  float* s_spec[3] = {s_nl + longest, s_nl + 2 * longest, s_nl + 3 * longest};
  float* s_nh = s_nl + 4 * longest;
  const std::vector<float> zeros(kTile, 0.0f);

  const std::vector<int>& lights = *ctx.lights;
  for (std::size_t r0 = 0; r0 < runs.size();) {
    std::size_t r1 = r0, n_pix = 0;
    while (r1 < runs.size() && n_pix + std::size_t(runs[r1].second) <= std::size_t(kTile)) n_pix += runs[r1++].second;
    const auto tile_begin = runs.begin() + r0, tile_end = runs.begin() + r1;
    r0 = r1;
    std::fill(store.begin(), store.begin() + std::size_t(kStride) * kTile, 0.0f);
    {
      std::size_t i = 0;
      for (auto r = tile_begin; r != tile_end; ++r)
        for (int x = 0; x < r->second; ++x, ++i) {
          const float* n = in.NormalAt(r->first + x);
          nx[i] = n[0], ny[i] = n[1], nz[i] = n[2];
        }
    }
    for (std::size_t li = 0; li < lights.size(); ++li) {
      const int k = lights[li];
      const Sample* img = base + std::size_t(k) * ppi * 3;
      // The next light's samples of this band, prefetched while this light is accumulated (the
      // images are ~2 MB apart: each run is a fresh stream the hardware prefetcher has not seen).
      const Sample* next_img = li + 1 < lights.size() ? base + std::size_t(lights[li + 1]) * ppi * 3 : nullptr;
      const float g[3] = {in.gain[k][0] * scale, in.gain[k][1] * scale, in.gain[k][2] * scale};
      float l[3], v[3], h[3];
      in.LightAt(k, 0, l);
      in.ViewAt(0, v);
      core::HalfVector(l, v, h);
      const float hh[6] = {h[0] * h[0], h[0] * h[1], h[0] * h[2], h[1] * h[1], h[1] * h[2], h[2] * h[2]};
      const float h2 = h[2], l2 = l[2];
      // A flat sample (N = (0,0,1) everywhere): N·L, N·H and so the specular terms are constants
      // of the light — the same values the per-pixel branch below computes, once instead of per pixel.
      const bool flat = in.flat_normals;
      float flat_spec[3] = {0.0f, 0.0f, 0.0f};
      bool flat_any_spec = false;
      if (flat && h2 > cut_min && l2 > 0.0f) {
        for (int c = 0; c < 3; ++c) {
          const int e = shared_n ? 0 : c;
          flat_spec[c] = h2 > cut[e] ? ks[c] * core::ClampedPow(h2, ne[e]) : 0.0f;
        }
        flat_any_spec = true;
      }
      std::size_t i0 = 0;
      for (auto run_it = tile_begin; run_it != tile_end; ++run_it) {
        const auto& run = *run_it;
        const int len = run.second;
        const Sample* s = img + 3 * (run.first - row_off);
        if (next_img) {
          const char* p = reinterpret_cast<const char*>(next_img + 3 * (run.first - row_off));
          for (std::size_t b = 0; b < 3 * sizeof(Sample) * std::size_t(len); b += 64) __builtin_prefetch(p + b, 0, 1);
        }
        const float* rx = nx + i0;
        const float* ry = ny + i0;
        const float* rz = nz + i0;
        // Cosines; the (rare) specular terms above the cut-off.
        bool any_spec = false;
        const float* spec[3] = {zeros.data(), zeros.data(), zeros.data()};
        if (flat) {
          std::fill_n(s_nl, len, l2);
          if (flat_any_spec)
            for (int c = 0; c < 3; ++c) std::fill_n(s_spec[c], len, flat_spec[c]), spec[c] = s_spec[c];
        } else {
          any_spec = Cosines(rx, ry, rz, len, l, h, cut_min, s_nl, s_nh);
          // Without a specular sample in the run, the terms are read from a zero buffer.
          if (any_spec) {
            for (int c = 0; c < 3; ++c) std::fill_n(s_spec[c], len, 0.0f), spec[c] = s_spec[c];
            for (int x = 0; x < len; ++x) {
              const float nh = s_nh[x];
              if (!(nh > cut_min) || !(s_nl[x] > 0.0f)) continue;
              if (shared_n) {
                const float sp = nh > cut[0] ? core::ClampedPow(nh, ne[0]) : 0.0f;
                for (int c = 0; c < 3; ++c) s_spec[c][x] = ks[c] * sp;
              } else {
                for (int c = 0; c < 3; ++c) s_spec[c][x] = nh > cut[c] ? ks[c] * core::ClampedPow(nh, ne[c]) : 0.0f;
              }
            }
          }
        }
        Accumulate(s, len, s_nl, spec, g, kd, hh, h, sat_f, black_f, acc, i0);
        i0 += std::size_t(len);
      }
    }

    stats->samples += int64_t(n_pix) * int64_t(lights.size());
    std::size_t i = 0;
    for (auto r = tile_begin; r != tile_end; ++r)
      for (int x = 0; x < r->second; ++x, ++i) {
        float a[kStride];
        for (int j = 0; j < kStride; ++j) a[j] = acc[j][i];
        SolvePixel<3, false>(ctx, a, r->first + x, stats);
      }
  }
}

template <int M, bool kSrf, bool kLrgb, typename Sample, typename Acc>
void SolveBand(const Context& ctx, int y0, int y1, BandStats* stats) {
  constexpr int kA = M * (M + 1) / 2;
  constexpr int kC = kLrgb ? 1 : 3;
  constexpr int kSums = kA + kC * M;                    // LRGB: then ΣI_R, ΣI_G, ΣI_B, ΣY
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
  const int64_t row_off = int64_t(in.stack_row0) * width;  // the stack may start at a later row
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
      const Sample* s = img + 3 * (p - row_off);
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
  stats->samples += int64_t(n_pix) * int64_t(ctx.lights->size());
  for (std::size_t i = 0; i < n_pix; ++i) SolvePixel<M, kLrgb>(ctx, &acc[i * kStride], pix[i], stats);
}

template <int M, bool kSrf, bool kLrgb>
void SolveBandAny(const Context& ctx, int y0, int y1, BandStats* stats) {
  if constexpr (kSrf) {
    const FitInputs& in = *ctx.in;
    if (in.light_model == core::LightModel::kDirectional && !in.per_pixel_view) {
      if (in.stack->storage() == core::StackStorage::kUInt16)
        SolveSrfBandConst<uint16_t>(ctx, y0, y1, stats);
      else
        SolveSrfBandConst<float>(ctx, y0, y1, stats);
      return;
    }
  }
  if (ctx.in->stack->storage() == core::StackStorage::kUInt16)
    SolveBand<M, kSrf, kLrgb, uint16_t, std::conditional_t<kSrf, float, double>>(ctx, y0, y1, stats);
  else
    SolveBand<M, kSrf, kLrgb, float, std::conditional_t<kSrf, float, double>>(ctx, y0, y1, stats);
}

// A light basis of M terms (core::IsLightBasis): per colour, or (luminance models such as
// ptm-lrgb) one luminance set times a per-pixel colour.
template <int M>
void SolveLightBasisBand(const Context& ctx, bool luminance, int y0, int y1, BandStats* stats) {
  if (luminance)
    SolveBandAny<M, false, true>(ctx, y0, y1, stats);
  else
    SolveBandAny<M, false, false>(ctx, y0, y1, stats);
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
  s << "linear fit: " << pixels << " pixels, " << samples << " pixel-samples (" << weighted_samples << " weighted), "
    << no_data_pixels << " without data, " << ill_conditioned_pixels << " ill-conditioned, cond log10 mean "
    << cond_log10_mean << " max " << cond_log10_max << ", " << seconds << " s";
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
    mat.params["camera"] = {{"fx", intr.fx},
                            {"fy", intr.fy},
                            {"cx", intr.cx},
                            {"cy", intr.cy},
                            {"cam_from_sample", {{"rotation", rot}, {"translation_mm", {t.x(), t.y(), t.z()}}}}};
  }
  return mat;
}

LinearFitSummary FitLinear(const FitInputs& inputs, const std::vector<int>& lights, const BlinnPhongParams* lobe,
                           const LinearFitOptions& options, core::Material* material) {
  std::string why;
  PHOTORIG_CHECK(options.IsValid(&why));
  const auto kind = ParseModelName(material->model);
  PHOTORIG_CHECK(kind.has_value());
  PHOTORIG_CHECK(LinearTerms(*kind) > 0);
  const core::MaterialModelInfo& info = core::ModelInfo(*kind);
  // s·H (the paper's eq. 4) is fitted on the Blinn-Phong lobe's residual; the extended models'
  // s·H is FitExtendedModel's.
  const bool srf = info.basis == core::Basis::kHalfVector;
  PHOTORIG_CHECK(!srf || (info.lobe == core::LobeKind::kBlinnPhong && lobe != nullptr));
  PHOTORIG_CHECK(srf || (core::IsLightBasis(info.basis) && info.lobe == core::LobeKind::kNone));
  const auto start = std::chrono::steady_clock::now();
  Context ctx{&inputs, &lights, lobe, &options, *kind, material};
  ctx.first = material->RequireChannel(core::TermChannels(*kind)[0]);
  if (srf) ctx.cond = material->RequireChannel("cond");
  if (info.luminance) ctx.rgb = material->RequireChannel("rgb.R");

  // Bands of at most band_rows rows, cut shorter so that each holds about 1/16 of a worker's
  // share of the masked pixels, so that the dynamic hand-out balances the workers whatever
  // the mask's shape. Each pixel's sums do not depend on its band.
  const int workers = ResolveThreads(options.threads);
  std::vector<std::pair<int, int>> bands;
  {
    int64_t masked = 0;
    std::vector<int64_t> row_pixels(std::max(0, inputs.row_end - inputs.row_begin), 0);
    for (int y = inputs.row_begin; y < inputs.row_end; ++y) {
      const uint8_t* m = &inputs.mask[std::size_t(y) * inputs.width];
      int64_t n = 0;
      for (int x = 0; x < inputs.width; ++x) n += m[x] != 0;
      row_pixels[y - inputs.row_begin] = n;
      masked += n;
    }
    const int64_t share = workers > 1 ? std::max<int64_t>(1024, masked / (16 * workers)) : masked + 1;
    for (int y0 = inputs.row_begin; y0 < inputs.row_end;) {
      int y1 = y0;
      int64_t n = 0;
      while (y1 < inputs.row_end && y1 - y0 < options.band_rows && (n == 0 || n < share))
        n += row_pixels[y1++ - inputs.row_begin];
      bands.emplace_back(y0, y1);
      y0 = y1;
    }
  }
  std::vector<BandStats> per_worker(workers);
  ParallelFor(static_cast<int>(bands.size()), options.threads, [&](int band, int worker) {
    const int y0 = bands[band].first;
    const int y1 = bands[band].second;
    // Statistics in a local, added to the worker's once per band: SolvePixel updates them for
    // every pixel, and the workers' entries share a cache line (written by both cores per
    // pixel, that line was what kept two threads at ~1.6x one).
    BandStats local;
    BandStats* st = &local;
    switch (info.basis) {
      case core::Basis::kHalfVector:
        SolveBandAny<3, true, false>(ctx, y0, y1, st);
        break;
      case core::Basis::kPtm:
        SolveLightBasisBand<6>(ctx, info.luminance, y0, y1, st);
        break;
      case core::Basis::kHsh2:
        SolveLightBasisBand<4>(ctx, info.luminance, y0, y1, st);
        break;
      case core::Basis::kHsh3:
        SolveLightBasisBand<9>(ctx, info.luminance, y0, y1, st);
        break;
      default:
        break;  // no per-pixel linear terms (phong) or fitted by FitResidual
    }
    per_worker[worker].Add(local);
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
