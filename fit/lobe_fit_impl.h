#pragma once
// Template definition of LobeCost (included by lobe_fit.h).

#include <cmath>

#include "core/blinn_phong.h"

namespace photorig::fit {

template <int kNParams>
template <typename T>
bool LobeCost<kNParams>::operator()(const T* kd, const T* ks, const T* u, T* residual) const {
  using std::exp;
  T n[3], cut[3];
  for (int c = 0; c < 3; ++c) {
    n[c] = core::ExponentFromParameter(u[kNParams == 1 ? 0 : c]);
    // Below this N·H the specular term is < e^-20 ≈ 2e-9 of ks (and its derivatives as small):
    // no exp/log there, as in the residual stage. Most samples of a sharp lobe.
    cut[c] = exp(T(-20.0) / n[c]);
  }
  T sum[3] = {T(0), T(0), T(0)};
  for (int i = 0; i < count; ++i) {
    if (!(nl[i] > 0.0f)) continue;  // below the horizon: f_r = 0
    const T cl(static_cast<double>(nl[i]));
    const T ch(static_cast<double>(nh[i]));
    if (kNParams == 1) {
      if (ch > cut[0]) {
        const T spec = core::ClampedPow(ch, n[0]);
        for (int c = 0; c < 3; ++c) sum[c] += kd[c] * cl + ks[c] * spec;
      } else {
        for (int c = 0; c < 3; ++c) sum[c] += kd[c] * cl;
      }
    } else {
      for (int c = 0; c < 3; ++c)
        sum[c] += ch > cut[c] ? core::BlinnPhongFromCosines(cl, ch, kd[c], ks[c], n[c]) : kd[c] * cl;
    }
  }
  const T inv(1.0 / count);
  for (int c = 0; c < 3; ++c) residual[c] = sum[c] * inv - T(target[c]);
  return true;
}

// Per channel from the exponent's LM parameter u: n = ExponentFromParameter(u), dn/du, and
// the N·H below which the lobe is < e^-20 of ks (skipped, as operator() skips it).
template <int kNParams>
void LobeExponents(const double* u, double* n, double* cut, double* dn_du) {
  for (int c = 0; c < 3; ++c) {
    const double uc = u[kNParams == 1 ? 0 : c];
    const double sigmoid = 1.0 / (1.0 + std::exp(-uc));
    n[c] = core::ExponentFromParameter(uc);
    dn_du[c] = n[c] * std::log(core::kMaxExponent) * sigmoid * (1.0 - sigmoid);
    cut[c] = std::exp(-20.0 / n[c]);
  }
}

template <int kNParams>
void LobeCost<kNParams>::Evaluate(const double* kd, const double* ks, const double* u, double* residual,
                                  double* jacobian_kd, double* jacobian_ks, double* jacobian_u) const {
  double n[3], cut[3], dn_du[3];
  LobeExponents<kNParams>(u, n, cut, dn_du);
  // As operator(): Σ over the lit samples of kd·N·L + ks·(N·H)^n (0 below the cut).
  double sum[3] = {0, 0, 0}, diffuse = 0, spec[3] = {0, 0, 0}, spec_log[3] = {0, 0, 0};
  for (int i = 0; i < count; ++i) {
    if (!(nl[i] > 0.0f)) continue;
    const double cl = static_cast<double>(nl[i]), ch = static_cast<double>(nh[i]);
    diffuse += cl;
    if (kNParams == 1) {
      if (ch > cut[0]) {
        const double log_h = log_nh ? log_nh[i] : std::log(ch), p = std::exp(n[0] * log_h);
        for (int c = 0; c < 3; ++c) sum[c] += kd[c] * cl + ks[c] * p;
        spec[0] += p, spec_log[0] += p * log_h;
      } else {
        for (int c = 0; c < 3; ++c) sum[c] += kd[c] * cl;
      }
    } else {
      for (int c = 0; c < 3; ++c) {
        if (ch > cut[c]) {
          const double log_h = log_nh ? log_nh[i] : std::log(ch), p = std::exp(n[c] * log_h);
          sum[c] += kd[c] * cl + ks[c] * p;
          spec[c] += p, spec_log[c] += p * log_h;
        } else {
          sum[c] += kd[c] * cl;
        }
      }
    }
  }
  const double inv = 1.0 / count;
  for (int c = 0; c < 3; ++c) residual[c] = sum[c] * inv - target[c];
  for (int c = 0; c < 3; ++c) {
    const int e = kNParams == 1 ? 0 : c;
    for (int j = 0; j < 3; ++j) {
      if (jacobian_kd) jacobian_kd[3 * c + j] = j == c ? diffuse * inv : 0.0;
      if (jacobian_ks) jacobian_ks[3 * c + j] = j == c ? spec[e] * inv : 0.0;
    }
    if (jacobian_u) {
      for (int j = 0; j < kNParams; ++j) jacobian_u[kNParams * c + j] = 0.0;
      jacobian_u[kNParams * c + e] = ks[c] * spec_log[e] * dn_du[c] * inv;
    }
  }
}

template <int kNParams>
void PooledLobeBatch<kNParams>::Evaluate(const double* kd, const double* ks, const double* u, double* residuals,
                                         double* jacobian_kd, double* jacobian_ks, double* jacobian_u) const {
  double n[3], cut[3], dn_du[3];
  LobeExponents<kNParams>(u, n, cut, dn_du);
  for (int i = 0; i < count; ++i) {
    const double cl = nl[i], ch = nh[i];
    const bool lit = cl > 0.0;  // below the horizon f_r = 0
    for (int c = 0; c < 3; ++c) {
      const int row = 3 * i + c;
      double spec = 0.0, dspec_dn = 0.0;
      if (lit && ch > cut[c]) {
        const double log_h = log_nh ? log_nh[i] : std::log(ch);
        spec = std::exp(n[c] * log_h);
        dspec_dn = spec * log_h;
      }
      residuals[row] = (lit ? kd[c] * cl + ks[c] * spec : 0.0) - targets[row];
      if (jacobian_kd) {
        for (int j = 0; j < 3; ++j) jacobian_kd[row * 3 + j] = 0.0;
        jacobian_kd[row * 3 + c] = lit ? cl : 0.0;
      }
      if (jacobian_ks) {
        for (int j = 0; j < 3; ++j) jacobian_ks[row * 3 + j] = 0.0;
        jacobian_ks[row * 3 + c] = spec;
      }
      if (jacobian_u) {
        for (int j = 0; j < kNParams; ++j) jacobian_u[row * kNParams + j] = 0.0;
        jacobian_u[row * kNParams + (kNParams == 1 ? 0 : c)] = ks[c] * dspec_dn * dn_du[c];
      }
    }
  }
}

}  // namespace photorig::fit
