#pragma once
// 8-bit quantisation of display-material coefficients, shared by the web, .ptm and .rti
// writers: a group of channels (one web plane; one PTM/HSH term over R, G, B in the legacy
// files) shares a scale s and a bias b, and stores c = round(255 (v / s + b)) clamped to
// [0, 255]; v = (c / 255 - b) s (relight's and OpenLIME's convention, ShaderRTI.js).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "core/material.h"

namespace photorig::fit::exporter {

struct QuantGroup {
  std::vector<int> channels;  // material channel indices sharing scale and bias
  float scale = 1.0f;
  float bias = 0.0f;
};

inline uint8_t Quantize(float v, const QuantGroup& g) {
  const float c = std::round(255.0f * (v / g.scale + g.bias));
  return static_cast<uint8_t>(std::clamp(c, 0.0f, 255.0f));
}
inline float Dequantize(uint8_t c, const QuantGroup& g) { return (c / 255.0f - g.bias) * g.scale; }

// Chooses the group's scale and bias from its values over the masked pixels: the range
// [lo, hi] between the `clip` and 1 - `clip` quantiles (clip = 0: min and max), widened to
// hold 0 when `keep_zero` (so that off-mask pixels, all 0, are exact).
inline void ChooseRange(const core::Material& m, const std::vector<uint8_t>& mask, double clip, bool keep_zero,
                        QuantGroup* g) {
  std::vector<float> v;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      if (!mask[std::size_t(y) * m.width() + x]) continue;
      for (int c : g->channels) v.push_back(m.at(x, y, c));
    }
  float lo = 0.0f, hi = 0.0f;
  if (!v.empty()) {
    const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(clip * double(v.size())));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    lo = v[k];
    std::nth_element(v.begin(), v.begin() + (v.size() - 1 - k), v.end());
    hi = v[v.size() - 1 - k];
  }
  if (keep_zero) lo = std::min(lo, 0.0f), hi = std::max(hi, 0.0f);
  if (!(hi - lo > 1e-6f)) hi = lo + 1e-6f;
  g->scale = hi - lo;
  g->bias = -lo / g->scale;
}

}  // namespace photorig::fit::exporter
