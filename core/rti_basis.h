#pragma once
// The light bases of the RTI baselines in ONE place (as core/blinn_phong.h is for the lobe):
// fit/ (FitLinear, fit::Reconstructor) and viewer/ (material_layout, the CPU side of the
// shaders) call these; the viewer's GLSL copies are held to them by the parity test.
//
//  PTM (Malzbender et al. 2001), biquadratic in the light's (x, y):
//    b = (Lx², Ly², Lx·Ly, Lx, Ly, 1)                                          6 terms
//  Hemispherical harmonics (Gautron et al. 2004) of order 2 (4 terms) or 3 (9 terms) in
//  θ, φ of the light; θ is clamped to [0, 90°] (0 below the horizon is NOT imposed).
//
// `l` is a unit light direction in the sample frame (z = the sample's normal).

#include <algorithm>
#include <cmath>

namespace photorig::core {

inline void PtmBasis(const float* l, float* b) {
  const float u = l[0], v = l[1];
  b[0] = u * u, b[1] = v * v, b[2] = u * v, b[3] = u, b[4] = v, b[5] = 1.0f;
}

inline void HshBasis(int order, const float* l, float* h) {
  constexpr float kPi = 3.14159265358979f;
  const float z = std::min(1.0f, std::max(0.0f, l[2]));  // cos θ, θ clamped to [0, 90°]
  const float phi = std::atan2(l[1], l[0]);
  const float t = std::sqrt(std::max(0.0f, z - z * z));
  h[0] = 1.0f / std::sqrt(2.0f * kPi);
  h[1] = std::sqrt(6.0f / kPi) * std::cos(phi) * t;
  h[2] = std::sqrt(3.0f / (2.0f * kPi)) * (-1.0f + 2.0f * z);
  h[3] = std::sqrt(6.0f / kPi) * std::sin(phi) * t;
  if (order < 3) return;
  h[4] = std::sqrt(30.0f / kPi) * std::cos(2.0f * phi) * (-z + z * z);
  h[5] = std::sqrt(30.0f / kPi) * std::cos(phi) * (-1.0f + 2.0f * z) * t;
  h[6] = std::sqrt(5.0f / (2.0f * kPi)) * (1.0f - 6.0f * z + 6.0f * z * z);
  h[7] = std::sqrt(30.0f / kPi) * std::sin(phi) * (-1.0f + 2.0f * z) * t;
  h[8] = std::sqrt(30.0f / kPi) * (-z + z * z) * std::sin(2.0f * phi);
}

}  // namespace photorig::core
