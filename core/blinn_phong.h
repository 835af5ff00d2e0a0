#pragma once
// The Blinn-Phong lobe of the seed paper (eq. 2) and the SRF reconstruction (eq. 5), in ONE
// place: the Ceres cost functors (T = ceres::Jet), the CPU renderer, the simulator and the
// tests all call these templates; the viewer's GLSL is held to them by a parity test.
//
//   H   = normalize(L + V)
//   f_r = kd * max(N.L, 0) + ks * max(N.H, 0)^n          (specular term 0 when N.L <= 0)
//   f*  = f_r + s . H                                     (per colour channel, s in R^3)
//
// Vectors are given in one frame (the sample frame: z = outward normal toward the camera);
// L and V point FROM the surface point TO the light / camera and are unit length.
//
// Guards (each one is tested):
//  - N.H <= 0 gives a specular term of exactly 0 (no 0 * log 0, no pow(negative, n));
//  - below-horizon lights (N.L <= 0) give f_r = 0: no diffuse and no specular term (a lobe
//    lit from below the surface is unphysical; a grazing light can still have N.H > 0);
//  - L = -V (degenerate half vector) gives H = 0 and therefore f_r's specular term 0;
//  - n is expected in [kMinExponent, kMaxExponent]; ClampExponent() and the smooth
//    ExponentFromParameter() keep it there.
//
// Works for any T that supports +, -, *, /, comparison with T, sqrt, exp and log found by
// ADL or std (double, float, ceres::Jet). Plain arrays (const T* of 3) or Eigen vectors.

#include <Eigen/Core>
#include <cmath>

namespace photorig::core {

inline constexpr double kMinExponent = 1.0;    // Blinn-Phong n, lower bound
inline constexpr double kMaxExponent = 1.0e4;  // Blinn-Phong n, upper bound

template <typename T>
inline T Dot3(const T* a, const T* b) {
  return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

// H = (L + V) / |L + V|. Returns false (and H = 0) when L + V is (numerically) zero.
template <typename T>
inline bool HalfVector(const T* light, const T* view, T* half) {
  using std::sqrt;
  const T hx = light[0] + view[0];
  const T hy = light[1] + view[1];
  const T hz = light[2] + view[2];
  const T norm2 = hx * hx + hy * hy + hz * hz;
  if (!(norm2 > T(1e-24))) {
    half[0] = half[1] = half[2] = T(0);
    return false;
  }
  const T inv = T(1) / sqrt(norm2);
  half[0] = hx * inv;
  half[1] = hy * inv;
  half[2] = hz * inv;
  return true;
}

// max(cosine, 0)^n without evaluating log(0): exactly 0 for cosine <= 0; exp(n log c) else.
// The derivative with respect to n and c is finite everywhere (0 at cosine <= 0).
template <typename T>
inline T ClampedPow(const T& cosine, const T& exponent) {
  using std::exp;
  using std::log;
  if (!(cosine > T(0))) return T(0);
  return exp(exponent * log(cosine));
}

// f_r from the two cosines (the fast path when N.L and N.H are known).
template <typename T>
inline T BlinnPhongFromCosines(const T& n_dot_l, const T& n_dot_h, const T& kd, const T& ks, const T& exponent) {
  if (!(n_dot_l > T(0))) return T(0);
  return kd * n_dot_l + ks * ClampedPow(n_dot_h, exponent);
}

// f_r for unit normal, light and view vectors (3 elements each).
template <typename T>
inline T BlinnPhong(const T* normal, const T* light, const T* view, const T& kd, const T& ks, const T& exponent) {
  T half[3];
  HalfVector(light, view, half);
  return BlinnPhongFromCosines(Dot3(normal, light), Dot3(normal, half), kd, ks, exponent);
}

// Eigen overloads (any fixed 3-vector expression with scalar T).
template <typename T>
inline Eigen::Matrix<T, 3, 1> HalfVector(const Eigen::Matrix<T, 3, 1>& light, const Eigen::Matrix<T, 3, 1>& view) {
  Eigen::Matrix<T, 3, 1> half;
  HalfVector(light.data(), view.data(), half.data());
  return half;
}

template <typename T>
inline T BlinnPhong(const Eigen::Matrix<T, 3, 1>& normal, const Eigen::Matrix<T, 3, 1>& light,
                    const Eigen::Matrix<T, 3, 1>& view, const T& kd, const T& ks, const T& exponent) {
  return BlinnPhong(normal.data(), light.data(), view.data(), kd, ks, exponent);
}

// Eq. 5: f* = f_r + s . H for one colour channel (s and H have 3 elements).
template <typename T>
inline T SrfReconstruct(const T& f_r, const T* s, const T* half) {
  return f_r + Dot3(s, half);
}

// n clamped to [kMinExponent, kMaxExponent] (NaN becomes kMinExponent).
template <typename T>
inline T ClampExponent(const T& exponent) {
  if (!(exponent > T(kMinExponent))) return T(kMinExponent);
  if (exponent > T(kMaxExponent)) return T(kMaxExponent);
  return exponent;
}

// Smooth reparametrisation used by the LM fit: n = kMax^sigmoid(u), so n runs over
// (1, 1e4) log-uniformly for u in R and never leaves the range.
template <typename T>
inline T ExponentFromParameter(const T& u) {
  using std::exp;
  using std::log;
  const T sigmoid = T(1) / (T(1) + exp(-u));
  return exp(sigmoid * T(std::log(kMaxExponent)));
}

// Inverse of ExponentFromParameter for n in [kMinExponent, kMaxExponent] (clamped inside by
// a small margin so the result is finite).
inline double ParameterFromExponent(double exponent) {
  const double lo = 1e-9, hi = 1.0 - 1e-9;
  double t = std::log(ClampExponent(exponent)) / std::log(kMaxExponent);
  t = t < lo ? lo : (t > hi ? hi : t);
  return std::log(t / (1.0 - t));
}

}  // namespace photorig::core
