#pragma once
// Metrics on identical inputs for every model: relative MSE Σ(I−Î)²/ΣI² over masked pixels
// and channels (the paper's "MSE"), PSNR with peak 1.0 in normalised linear units, and RMSE
// in 8-bit sRGB codes (clamped to [0,1], as RTI tools compare). I is the measured radiance
// (stored sample × gain), Î the model's Reconstructor::RenderPixel. Saturated samples are
// not scored (their true value is unknown); black samples are.

#include <array>
#include <cmath>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/image.h"
#include "fit/inputs.h"
#include "fit/models.h"

namespace photorig::fit {

struct ErrorStats {
  int light = -1;       // dataset index, -1 for an aggregate
  int64_t samples = 0;  // scored pixel-channel samples
  double sse = 0;       // Σ (I − Î)²
  double ssr = 0;       // Σ I²
  double sse8 = 0;      // Σ (sRGB8(I) − sRGB8(Î))²
  // Σ (code(I) − code(Î))² in the stored file's own codes on an 8-bit scale: code(I) =
  // round(255·E(I / gain)), E = the sRGB encode where the samples were decoded from sRGB, else
  // the identity; code(I) is the stored sample itself. Equal to sse8 for sRGB-decoded sets with
  // unit gains; comparable across --decode choices (what relight-cli reports: it fits codes).
  double sse_code = 0;

  double RelMse() const { return ssr > 0 ? sse / ssr : 0.0; }
  double Psnr() const;   // 10 log10(1 / (sse / samples)); capped at 200 dB
  double Rmse8() const;  // sqrt(sse8 / samples)
  double RmseCode() const { return samples > 0 ? std::sqrt(sse_code / double(samples)) : 0.0; }
  void Add(const ErrorStats& o) {
    samples += o.samples, sse += o.sse, ssr += o.ssr, sse8 += o.sse8, sse_code += o.sse_code;
  }
  nlohmann::json ToJson() const;
};

// The masked pixels ScoreLights visits: every `pixel_stride`-th masked pixel of rows
// row_begin .. row_end, in raster order.
std::vector<int64_t> ScoredPixels(const FitInputs& inputs, int pixel_stride = 1);
// Scores one sample as ScoreLights does: light k at pixel p predicted as rgb (linear, unit
// intensity, as Reconstructor::RenderPixel gives it; non-finite = 0). Returns false and adds
// nothing when the sample is saturated (such samples are never scored).
bool AddSample(const FitInputs& inputs, int k, int64_t p, const float* rgb, ErrorStats* stats);
// Whether a fit of `inputs` (decoded from samples of `bits_per_sample` bits) is judged in the
// file's own codes (ErrorStats::RmseCode, "rmse_code8") rather than in sRGB8: an 8-bit set read
// as linear codes, whose codes are the display values. The selection's RMSE and the fit page's.
bool ScoresInFileCodes(const FitInputs& inputs, int bits_per_sample);

// Per-light statistics for `lights`, every `pixel_stride`-th masked pixel (1 = all). With
// `predictions`, also the predictions (non-finite = 0), saturated samples included:
// predictions[(slot[k] · pixels + j) · 3 + c] for light k and the j-th ScoredPixels pixel, slot
// indexed by dataset light.
std::vector<ErrorStats> ScoreLights(const Reconstructor& model, const FitInputs& inputs, const std::vector<int>& lights,
                                    int threads, int pixel_stride = 1, float* predictions = nullptr,
                                    const std::vector<int>* slot = nullptr);

// AddSample's measured side — the radiance, whether the sample is scored, its sRGB8 and file
// codes — for every light at fixed pixels, computed once: the selection scores the same samples
// for every candidate, fold and blend. Add(k, j, rgb) is AddSample(inputs, k, pixels()[j], rgb),
// bit for bit, with half its table lookups and none of its reads of the stack.
class MeasuredSamples {
 public:
  MeasuredSamples(const FitInputs& inputs, std::vector<int64_t> pixels);
  const std::vector<int64_t>& pixels() const { return pixels_; }
  bool Saturated(int k, std::size_t j) const { return !At(k, j).scored; }
  bool Add(int k, std::size_t j, const float* rgb, ErrorStats* stats) const;

  // One sample's measured side (AddSample computes it on the fly).
  struct Sample {
    float radiance[3];  // stored × gain
    uint8_t srgb8[3];   // of the radiance
    uint8_t code[3];    // the stored sample in the file's own codes
    bool scored;        // not saturated
  };

 private:
  const Sample& At(int k, std::size_t j) const { return samples_[std::size_t(k) * pixels_.size() + j]; }

  std::vector<int64_t> pixels_;
  std::vector<std::array<float, 3>> gain_;
  bool stored_srgb_ = false;
  std::vector<Sample> samples_;
};
// ScoreLights over `measured`'s pixels (ScoredPixels of `inputs` at stride 1 or any other
// choice), scoring through MeasuredSamples::Add.
std::vector<ErrorStats> ScoreLights(const Reconstructor& model, const FitInputs& inputs,
                                    const MeasuredSamples& measured, const std::vector<int>& lights, int threads,
                                    float* predictions = nullptr, const std::vector<int>* slot = nullptr);
ErrorStats Combine(const std::vector<ErrorStats>& per_light);
// The report's "metrics" object: overall "fit" and "held_out" statistics and "per_light"
// entries tagged with their set (docs/formats.md, "Fit report").
nlohmann::json MetricsJson(const std::vector<ErrorStats>& fit, const std::vector<ErrorStats>& held);

}  // namespace photorig::fit
