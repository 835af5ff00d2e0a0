#pragma once
// FitInputs: everything a model fit, the metrics and the normal estimation read, prepared
// once from a dataset: the decoded stack (16-bit or float), the mask and its bounding rows,
// per-light gains (exposure and per-light RGB intensity divided out), light geometry
// (directional, or LED positions with per-pixel sample-plane points), the view (orthographic
// or per pixel from a calibrated camera) and per-pixel normals.
//
// Radiometry: a stored sample v (normalised, v in [0,1] for 16-bit storage) becomes the
// normalised linear radiance I = v * gain[k][c] that every model fits and every metric uses.

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "core/calibration_file.h"
#include "core/dataset.h"
#include "core/image.h"
#include "core/lights.h"

namespace photorig::fit {

struct SampleValidity {
  // A sample whose largest stored channel is >= this is saturated (zero weight, not scored).
  float saturation = 0.995f;
  // Whether a sample, its three stored channels, is saturated.
  bool Saturated(const float* stored) const {
    return std::max(stored[0], std::max(stored[1], stored[2])) >= saturation;
  }
  // A sample whose largest stored channel is <= this is black (cast shadow or no signal):
  // zero weight in fits, still scored by the metrics.
  float black = 0.002f;
};

struct FitInputs {
  const core::ImageStack* stack = nullptr;  // not owned; K images of width × height × 3
  // First image row the stack holds: 0 for whole images; a streaming caller may point `stack`
  // at a band of rows [stack_row0, stack_row0 + stack->height()) and fit only those rows.
  int stack_row0 = 0;
  int width = 0;
  int height = 0;
  std::vector<uint8_t> mask;  // width*height, 1 = sample
  int row_begin = 0;          // mask's bounding rows [row_begin, row_end)
  int row_end = 0;
  int64_t mask_pixels = 0;

  // Per light (dataset order, K entries).
  std::vector<std::array<float, 3>> gain;     // stored sample × gain = radiance
  std::vector<Eigen::Vector3f> light_dir;     // unit, sample frame (directional model)
  std::vector<Eigen::Vector3f> light_pos_mm;  // LED positions (point model only)
  core::LightModel light_model = core::LightModel::kDirectional;
  std::string light_model_note;  // e.g. why a point set fell back to directional

  // View: orthographic `view` unless per_pixel_view, then `views` (3 floats a pixel).
  Eigen::Vector3f view = Eigen::Vector3f::UnitZ();
  bool per_pixel_view = false;
  std::vector<float> views;
  // Sample-plane point per pixel (mm, 3 floats a pixel) for point lights.
  std::vector<float> points_mm;
  std::optional<core::CameraGeometry> camera;

  // Per-pixel unit normals (3 floats a pixel, sample frame); (0,0,1) for a flat sample.
  std::vector<float> normals;
  bool flat_normals = true;

  SampleValidity validity;
  // The stored samples were decoded from sRGB codes (an 8-bit set read with the sRGB transfer):
  // the file's codes are sRGB8(stored); else they are the stored values (ErrorStats::sse_code).
  bool stored_srgb = false;

  int count() const { return stack ? stack->count() : 0; }
  int64_t pixels() const { return int64_t(width) * height; }

  // Unit light direction for light k at pixel index p (= y*width + x).
  void LightAt(int k, int64_t p, float* l) const {
    if (light_model == core::LightModel::kPoint) {
      const float* q = &points_mm[3 * p];
      const Eigen::Vector3f& s = light_pos_mm[k];
      float d[3] = {s.x() - q[0], s.y() - q[1], s.z() - q[2]};
      const float inv = 1.0f / std::max(1e-12f, std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]));
      l[0] = d[0] * inv, l[1] = d[1] * inv, l[2] = d[2] * inv;
    } else {
      l[0] = light_dir[k].x(), l[1] = light_dir[k].y(), l[2] = light_dir[k].z();
    }
  }
  void ViewAt(int64_t p, float* v) const {
    if (per_pixel_view) {
      v[0] = views[3 * p], v[1] = views[3 * p + 1], v[2] = views[3 * p + 2];
    } else {
      v[0] = view.x(), v[1] = view.y(), v[2] = view.z();
    }
  }
  const float* NormalAt(int64_t p) const { return &normals[3 * p]; }

  // Stored (normalised) value of light k, pixel p, channel c (any storage; not for hot loops).
  float Stored(int k, int64_t p, int c) const {
    const std::size_t i =
        (std::size_t(k) * stack->pixels_per_image() + std::size_t(p - int64_t(stack_row0) * width)) * 3 + c;
    return stack->storage() == core::StackStorage::kUInt16 ? stack->U16(0).data()[i] * (1.0f / 65535.0f)
                                                           : stack->F32(0).data()[i];
  }
  // Stored values of the three channels of light k at pixel p, with one index (scoring loops).
  void StoredRgb(int k, int64_t p, float* s) const {
    const std::size_t i =
        (std::size_t(k) * stack->pixels_per_image() + std::size_t(p - int64_t(stack_row0) * width)) * 3;
    if (stack->storage() == core::StackStorage::kUInt16) {
      const uint16_t* q = stack->U16(0).data() + i;
      for (int c = 0; c < 3; ++c) s[c] = q[c] * (1.0f / 65535.0f);
    } else {
      const float* q = stack->F32(0).data() + i;
      for (int c = 0; c < 3; ++c) s[c] = q[c];
    }
  }
};

struct PrepareInputsOptions {
  SampleValidity validity;
  bool use_point_lights = true;  // per-pixel L from LED positions when the data allows it
};

// Builds FitInputs around an already-loaded stack (all dataset lights, dataset order, 3
// channels). Normals are set flat; see normals.h to replace them.
FitInputs PrepareInputs(const core::Dataset& dataset, const core::ImageStack& stack, std::vector<uint8_t> mask,
                        const PrepareInputsOptions& options = {});

// Refuses what cannot be fitted and says what would make the result degenerate, over the
// fitted lights `fit` (docs/fit.md, "What is refused"). InputError (key "lights", "mask" or
// "images") when: fewer than 3 lights are fitted; fewer than 3 of them are above the sample's
// horizon (z > 0); the mask selects no pixel; no masked sample of a fitted light carries
// signal (all black or saturated). Returns warnings (also logged) when over 5% of the masked
// pixels (sampled, at most 65536) have fewer than 3 usable lights, or under 5% of their
// samples carry signal.
std::vector<std::string> CheckFittable(const FitInputs& in, const std::vector<int>& fit);

// Lights 0, K, 2K, ... (holdout K >= 2) are held out; returns {fit, held_out} index lists.
// holdout 0 (or 1) = no held-out lights.
void SplitHoldout(int count, int holdout, std::vector<int>* fit, std::vector<int>* held_out);

// Masked pixel indices within [row_begin, row_end), `wanted` of them spread evenly (all when
// wanted >= the mask's size): the pixel samples of the lobe fits and the cross-validation.
std::vector<int64_t> EvenMaskedPixels(const FitInputs& in, int64_t wanted);

// SplitHoldout, then every `light_stride`-th of the remaining lights is fitted (--light-stride).
void ChooseLights(int count, int holdout, int light_stride, std::vector<int>* fit, std::vector<int>* held_out);

}  // namespace photorig::fit
