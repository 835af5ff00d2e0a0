#include "fit/metrics.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"
#include "core/image_io.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

// Linear [0,1] (16-bit index) → 8-bit sRGB code.
const uint8_t* Srgb8Table() {
  static const std::vector<uint8_t> table = [] {
    std::vector<uint8_t> t(65536);
    for (int i = 0; i < 65536; ++i) t[i] = static_cast<uint8_t>(std::lround(255.0f * core::LinearToSrgb(i / 65535.0f)));
    return t;
  }();
  return table.data();
}

inline int Srgb8(const uint8_t* table, float v) {
  const float c = std::min(1.0f, std::max(0.0f, v));
  return table[static_cast<int>(c * 65535.0f + 0.5f)];
}

// std::lround(255 v) on [0, 255] (half away from zero), without the library call: y − ⌊y⌋ is
// exact in float there.
inline int Code8(float v) {
  const float y = 255.0f * std::min(1.0f, std::max(0.0f, v));
  const int r = static_cast<int>(y);
  return y - float(r) >= 0.5f ? r + 1 : r;
}

}  // namespace

double ErrorStats::Psnr() const {
  if (samples == 0) return 0.0;
  const double mse = sse / double(samples);
  if (!(mse > 1e-20)) return 200.0;
  return std::min(200.0, 10.0 * std::log10(1.0 / mse));
}

double ErrorStats::Rmse8() const { return samples > 0 ? std::sqrt(sse8 / double(samples)) : 0.0; }

nlohmann::json ErrorStats::ToJson() const {
  nlohmann::json j = {{"rel_mse", RelMse()},
                      {"psnr_db", Psnr()},
                      {"rmse_srgb8", Rmse8()},
                      {"rmse_code8", RmseCode()},
                      {"samples", samples}};
  if (light >= 0) j["light"] = light;
  return j;
}

std::vector<int64_t> ScoredPixels(const FitInputs& in, int pixel_stride) {
  std::vector<int64_t> pix;
  int64_t seen = 0;
  for (int64_t p = int64_t(in.row_begin) * in.width; p < int64_t(in.row_end) * in.width; ++p)
    if (in.mask[p] && (seen++ % std::max(1, pixel_stride)) == 0) pix.push_back(p);
  return pix;
}

bool ScoresInFileCodes(const FitInputs& inputs, int bits_per_sample) {
  return !inputs.stored_srgb && bits_per_sample <= 8;
}

namespace {

// The measured side of light k's stored sample s (three channels).
MeasuredSamples::Sample Measure(const FitInputs& in, int k, const float* s) {
  static const uint8_t* const table = Srgb8Table();
  MeasuredSamples::Sample m;
  m.scored = !in.validity.Saturated(s);
  for (int c = 0; c < 3; ++c) {
    m.radiance[c] = s[c] * in.gain[k][c];
    m.srgb8[c] = uint8_t(Srgb8(table, m.radiance[c]));
    m.code[c] = uint8_t(in.stored_srgb ? Srgb8(table, s[c]) : Code8(s[c]));
  }
  return m;
}

// Adds the prediction rgb of a scored sample m of a light with `gain`: AddSample's statistics.
void AddMeasured(const MeasuredSamples::Sample& m, const std::array<float, 3>& gain, bool stored_srgb, const float* rgb,
                 ErrorStats* st) {
  static const uint8_t* const table = Srgb8Table();
  for (int c = 0; c < 3; ++c) {
    const double meas = m.radiance[c];
    const double pred = std::isfinite(rgb[c]) ? rgb[c] : 0.0;
    st->sse += (meas - pred) * (meas - pred);
    st->ssr += meas * meas;
    const double d8 = int(m.srgb8[c]) - Srgb8(table, float(pred));
    st->sse8 += d8 * d8;
    const float g = gain[c], pred_stored = g > 0 ? float(pred) / g : 0.0f;
    const double dc = int(m.code[c]) - (stored_srgb ? Srgb8(table, pred_stored) : Code8(pred_stored));
    st->sse_code += dc * dc;
  }
  st->samples += 3;
}

}  // namespace

bool AddSample(const FitInputs& in, int k, int64_t p, const float* rgb, ErrorStats* st) {
  float s[3];
  in.StoredRgb(k, p, s);
  const MeasuredSamples::Sample m = Measure(in, k, s);
  if (!m.scored) return false;
  AddMeasured(m, in.gain[k], in.stored_srgb, rgb, st);
  return true;
}

MeasuredSamples::MeasuredSamples(const FitInputs& in, std::vector<int64_t> pixels)
    : pixels_(std::move(pixels)), gain_(in.gain), stored_srgb_(in.stored_srgb) {
  samples_.resize(std::size_t(in.count()) * pixels_.size());
  for (int k = 0; k < in.count(); ++k)
    for (std::size_t j = 0; j < pixels_.size(); ++j) {
      float s[3];
      in.StoredRgb(k, pixels_[j], s);
      samples_[std::size_t(k) * pixels_.size() + j] = Measure(in, k, s);
    }
}

bool MeasuredSamples::Add(int k, std::size_t j, const float* rgb, ErrorStats* st) const {
  const Sample& m = At(k, j);
  if (!m.scored) return false;
  AddMeasured(m, gain_[k], stored_srgb_, rgb, st);
  return true;
}

namespace {

// ScoreLights' loop over `pix`: skip(k, j) says a sample is not scored (its rendering is
// skipped unless predictions are kept), add(k, j, rgb, stats) scores one.
template <typename Skip, typename Add>
std::vector<ErrorStats> ScoreAt(const Reconstructor& model, const FitInputs& in, const std::vector<int64_t>& pix,
                                const std::vector<int>& lights, int threads, float* predictions,
                                const std::vector<int>* slot, Skip skip, Add add) {
  PHOTORIG_CHECK(!predictions || slot);
  std::vector<ErrorStats> out(lights.size());
  ParallelFor(static_cast<int>(lights.size()), threads, [&](int i, int) {
    const int k = lights[i];
    ErrorStats st;
    st.light = k;
    float* keep = predictions ? predictions + std::size_t((*slot)[k]) * pix.size() * 3 : nullptr;
    for (std::size_t j = 0; j < pix.size(); ++j) {
      const int64_t p = pix[j];
      if (!keep && skip(k, j)) continue;  // a saturated sample is not scored: skip its rendering
      float l[3], v[3], rgb[3];
      in.LightAt(k, p, l);
      in.ViewAt(p, v);
      const int x = static_cast<int>(p % in.width), y = static_cast<int>(p / in.width);
      model.RenderPixel(x, y, l, v, rgb);
      if (keep)
        for (int c = 0; c < 3; ++c) keep[j * 3 + c] = std::isfinite(rgb[c]) ? rgb[c] : 0.0f;
      add(k, j, rgb, &st);
    }
    out[i] = st;
  });
  return out;
}

}  // namespace

std::vector<ErrorStats> ScoreLights(const Reconstructor& model, const FitInputs& in, const std::vector<int>& lights,
                                    int threads, int pixel_stride, float* predictions, const std::vector<int>* slot) {
  const std::vector<int64_t> pix = ScoredPixels(in, pixel_stride);
  return ScoreAt(
      model, in, pix, lights, threads, predictions, slot,
      [&](int k, std::size_t j) {
        float s[3];
        in.StoredRgb(k, pix[j], s);
        return in.validity.Saturated(s);
      },
      [&](int k, std::size_t j, const float* rgb, ErrorStats* st) { AddSample(in, k, pix[j], rgb, st); });
}

std::vector<ErrorStats> ScoreLights(const Reconstructor& model, const FitInputs& in, const MeasuredSamples& measured,
                                    const std::vector<int>& lights, int threads, float* predictions,
                                    const std::vector<int>* slot) {
  return ScoreAt(
      model, in, measured.pixels(), lights, threads, predictions, slot,
      [&](int k, std::size_t j) { return measured.Saturated(k, j); },
      [&](int k, std::size_t j, const float* rgb, ErrorStats* st) { measured.Add(k, j, rgb, st); });
}

ErrorStats Combine(const std::vector<ErrorStats>& per_light) {
  ErrorStats total;
  for (const auto& s : per_light) total.Add(s);
  return total;
}

nlohmann::json MetricsJson(const std::vector<ErrorStats>& fit, const std::vector<ErrorStats>& held) {
  nlohmann::json j;
  j["fit"] = Combine(fit).ToJson();
  j["held_out"] = Combine(held).ToJson();
  nlohmann::json per = nlohmann::json::array();
  for (const auto& s : fit) {
    auto e = s.ToJson();
    e["set"] = "fit";
    per.push_back(e);
  }
  for (const auto& s : held) {
    auto e = s.ToJson();
    e["set"] = "held_out";
    per.push_back(e);
  }
  j["per_light"] = per;
  return j;
}

}  // namespace photorig::fit
