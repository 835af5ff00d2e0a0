#pragma once
// Template definition of LobeCost (included by lobe_fit.h).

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
      for (int c = 0; c < 3; ++c) sum[c] += ch > cut[c] ? core::BlinnPhongFromCosines(cl, ch, kd[c], ks[c], n[c]) : kd[c] * cl;
    }
  }
  const T inv(1.0 / count);
  for (int c = 0; c < 3; ++c) residual[c] = sum[c] * inv - T(target[c]);
  return true;
}

}  // namespace photorig::fit
