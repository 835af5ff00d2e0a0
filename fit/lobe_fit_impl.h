#pragma once
// Template definition of LobeCost (included by lobe_fit.h).

#include "core/blinn_phong.h"

namespace photorig::fit {

template <int kNParams>
template <typename T>
bool LobeCost<kNParams>::operator()(const T* kd, const T* ks, const T* u, T* residual) const {
  T n[3];
  for (int c = 0; c < 3; ++c) n[c] = core::ExponentFromParameter(u[kNParams == 1 ? 0 : c]);
  T sum[3] = {T(0), T(0), T(0)};
  for (int i = 0; i < count; ++i) {
    const T cl(static_cast<double>(nl[i]));
    const T ch(static_cast<double>(nh[i]));
    if (kNParams == 1) {
      if (!(cl > T(0))) continue;
      const T spec = core::ClampedPow(ch, n[0]);
      for (int c = 0; c < 3; ++c) sum[c] += kd[c] * cl + ks[c] * spec;
    } else {
      for (int c = 0; c < 3; ++c) sum[c] += core::BlinnPhongFromCosines(cl, ch, kd[c], ks[c], n[c]);
    }
  }
  const T inv(1.0 / count);
  for (int c = 0; c < 3; ++c) residual[c] = sum[c] * inv - T(target[c]);
  return true;
}

}  // namespace photorig::fit
