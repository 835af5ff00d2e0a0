#pragma once
// The anisotropic Ward lobe (G. Ward, "Measuring and modeling anisotropic reflection",
// SIGGRAPH 1992) in ONE place: the Ceres cost functor (T = ceres::Jet, fit/ward_fit.h), the
// CPU renderer (fit::Reconstructor), the viewer's GLSL (held to it by the parity test) and the
// tests call these templates. The paper's future work (srf-paper.txt, "Conclusion"): brushed
// metal, hair, CDs — highlights stretched along a tangent direction.
//
// Observed radiance for unit normal N, light L, view V (sample frame, pointing away from the
// surface), per colour channel, with tangent X and bitangent Y = N × X:
//
//   H    = normalize(L + V)
//   f_w  = kd·max(N·L,0) + ks·sqrt(N·L / max(N·V, kMinCosView))
//                             · exp(−((H·X / αx)² + (H·Y / αy)²) / (H·N)²)     (N·L > 0, N·H > 0)
//
// This is Ward's BRDF ρs·exp(−tan²θh(cos²φh/αx² + sin²φh/αy²)) / (4π αx αy sqrt(cosθi cosθo))
// times cosθi (the radiance the camera sees), with the constant 1/(4π αx αy) folded into ks:
// ks is the peak of the specular term for N·L = N·V at H = N, the same meaning as the
// Blinn-Phong ks (core/blinn_phong.h). For αx = αy = α the lobe is isotropic and close to
// Blinn-Phong with n ≈ 2/α² (cos^n θ ≈ exp(−n θ²/2), exp(−tan²θ/α²) ≈ exp(−θ²/α²)).
//
// The tangent: one global anisotropy axis angle φ in the sample plane, t = (cos φ, sin φ, 0),
// projected onto the plane ⊥ N (X = normalize(t − (t·N) N)); for a flat sample X = t. Where N
// is (nearly) parallel to t the frame falls back to the axis φ + 90°. φ and φ + π are the same
// lobe.
//
// Guards: N·L <= 0 gives 0 (no lobe from below the horizon, as Blinn-Phong); N·H <= 0 gives a
// specular 0; α is expected in [kMinWardAlpha, kMaxWardAlpha] (ClampWardAlpha and the smooth
// WardAlphaFromParameter keep it there); the exponent is capped at kMaxWardExponent so exp
// never underflows into a NaN derivative.

#include <cmath>

#include "core/blinn_phong.h"

namespace photorig::core {

inline constexpr double kMinWardAlpha = 2e-3;   // roughness, lower bound (a mirror-like lobe)
inline constexpr double kMaxWardAlpha = 1.0;    // roughness, upper bound (nearly diffuse)
inline constexpr double kMinCosView = 0.05;     // N·V floor in the sqrt (grazing views)
inline constexpr double kMaxWardExponent = 60;  // exp(−60) ≈ 1e−26: the lobe is 0 beyond it

// Tangent X and bitangent Y = N × X of the global anisotropy angle φ (radians) at normal n.
template <typename T>
inline void WardTangentFrame(const T* n, const T& phi, T* x, T* y) {
  using std::cos;
  using std::sin;
  using std::sqrt;
  T t[3] = {cos(phi), sin(phi), T(0)};
  T d = Dot3(t, n);
  T px[3] = {t[0] - d * n[0], t[1] - d * n[1], t[2] - d * n[2]};
  T norm2 = Dot3(px, px);
  if (!(norm2 > T(1e-8))) {  // N along t: use the perpendicular axis
    t[0] = -sin(phi), t[1] = cos(phi), t[2] = T(0);
    d = Dot3(t, n);
    px[0] = t[0] - d * n[0], px[1] = t[1] - d * n[1], px[2] = t[2] - d * n[2];
    norm2 = Dot3(px, px);
  }
  const T inv = T(1) / sqrt(norm2);
  x[0] = px[0] * inv, x[1] = px[1] * inv, x[2] = px[2] * inv;
  y[0] = n[1] * x[2] - n[2] * x[1];
  y[1] = n[2] * x[0] - n[0] * x[2];
  y[2] = n[0] * x[1] - n[1] * x[0];
}

// The specular shape (without ks) from the frame components of H and the two cosines.
template <typename T>
inline T WardSpecularShape(const T& hx, const T& hy, const T& hn, const T& n_dot_l, const T& n_dot_v, const T& alpha_x,
                           const T& alpha_y) {
  using std::exp;
  using std::sqrt;
  if (!(n_dot_l > T(0)) || !(hn > T(0))) return T(0);
  const T ax = hx / alpha_x, ay = hy / alpha_y;
  T e = (ax * ax + ay * ay) / (hn * hn);
  if (e > T(kMaxWardExponent)) return T(0);
  const T nv = n_dot_v > T(kMinCosView) ? n_dot_v : T(kMinCosView);
  return sqrt(n_dot_l / nv) * exp(-e);
}

// f_w for one colour channel at unit normal, light and view (3 elements each).
template <typename T>
inline T Ward(const T* normal, const T* light, const T* view, const T& kd, const T& ks, const T& alpha_x,
              const T& alpha_y, const T& phi) {
  const T nl = Dot3(normal, light);
  if (!(nl > T(0))) return T(0);
  T half[3], x[3], y[3];
  HalfVector(light, view, half);
  WardTangentFrame(normal, phi, x, y);
  return kd * nl + ks * WardSpecularShape(Dot3(half, x), Dot3(half, y), Dot3(half, normal), nl, Dot3(normal, view),
                                          alpha_x, alpha_y);
}

// α clamped to [kMinWardAlpha, kMaxWardAlpha] (NaN becomes kMaxWardAlpha).
template <typename T>
inline T ClampWardAlpha(const T& alpha) {
  if (!(alpha < T(kMaxWardAlpha))) return T(kMaxWardAlpha);
  if (alpha < T(kMinWardAlpha)) return T(kMinWardAlpha);
  return alpha;
}

// Smooth reparametrisation for LM: α = kMin·(kMax/kMin)^sigmoid(u), log-uniform over the range.
template <typename T>
inline T WardAlphaFromParameter(const T& u) {
  using std::exp;
  const T sigmoid = T(1) / (T(1) + exp(-u));
  return T(kMinWardAlpha) * exp(sigmoid * T(std::log(kMaxWardAlpha / kMinWardAlpha)));
}

inline double WardParameterFromAlpha(double alpha) {
  double t = std::log(ClampWardAlpha(alpha) / kMinWardAlpha) / std::log(kMaxWardAlpha / kMinWardAlpha);
  t = t < 1e-9 ? 1e-9 : (t > 1 - 1e-9 ? 1 - 1e-9 : t);
  return std::log(t / (1.0 - t));
}

}  // namespace photorig::core
