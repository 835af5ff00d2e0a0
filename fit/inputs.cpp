#include "fit/inputs.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "core/error.h"
#include "core/log.h"

namespace photorig::fit {

FitInputs PrepareInputs(const core::Dataset& dataset, const core::ImageStack& stack, std::vector<uint8_t> mask,
                        const PrepareInputsOptions& options) {
  PHOTORIG_CHECK_EQ(stack.count(), dataset.size());
  PHOTORIG_CHECK_EQ(stack.channels(), 3);
  FitInputs in;
  in.stack = &stack;
  in.width = stack.width();
  in.height = stack.height();
  in.validity = options.validity;
  in.stored_srgb = dataset.info.transfer == core::Transfer::kSrgb;
  PHOTORIG_CHECK_EQ(static_cast<int64_t>(mask.size()), in.pixels());
  in.mask = std::move(mask);
  in.row_begin = in.height;
  in.row_end = 0;
  for (int y = 0; y < in.height; ++y) {
    int64_t row_count = 0;
    for (int x = 0; x < in.width; ++x) row_count += in.mask[std::size_t(y) * in.width + x] != 0;
    if (row_count > 0) {
      in.row_begin = std::min(in.row_begin, y);
      in.row_end = y + 1;
      in.mask_pixels += row_count;
    }
  }
  if (in.mask_pixels == 0) in.row_begin = in.row_end = 0;

  const int k_count = stack.count();
  in.gain.resize(k_count);
  in.light_dir.resize(k_count);
  for (int k = 0; k < k_count; ++k) {
    const core::Light& light = dataset.lights.lights[k];
    // 16-bit stacks carry no exposure scale (LoadStack applies it to float storage only).
    const double exposure = stack.storage() == core::StackStorage::kUInt16 && !dataset.exposure_scale.empty()
                                ? dataset.exposure_scale[k]
                                : 1.0;
    for (int c = 0; c < 3; ++c) {
      const double intensity = std::max(1e-9, static_cast<double>(light.intensity[c]));
      in.gain[k][c] = static_cast<float>(exposure / intensity);
    }
    in.light_dir[k] = light.direction_in_sample.normalized().cast<float>();
  }

  in.camera = dataset.camera;
  if (dataset.camera) {
    in.per_pixel_view = true;
    in.views.resize(3 * in.pixels());
    for (int y = 0; y < in.height; ++y)
      for (int x = 0; x < in.width; ++x) {
        const Eigen::Vector3d v = dataset.camera->ViewDirInSample(x + 0.5, y + 0.5);
        float* out = &in.views[3 * (std::size_t(y) * in.width + x)];
        out[0] = float(v.x()), out[1] = float(v.y()), out[2] = float(v.z());
      }
  }

  if (dataset.lights.model == core::LightModel::kPoint && options.use_point_lights) {
    bool all_positions = true;
    for (const auto& l : dataset.lights.lights) all_positions &= l.position_in_sample_mm.has_value();
    if (!all_positions) {
      in.light_model_note = "point lights without positions for every LED: directional used";
    } else if (!dataset.camera) {
      in.light_model_note = "point lights but no camera calibration (pixel to mm mapping unknown): directional used";
    } else {
      in.light_model = core::LightModel::kPoint;
      in.light_pos_mm.resize(k_count);
      for (int k = 0; k < k_count; ++k)
        in.light_pos_mm[k] = dataset.lights.lights[k].position_in_sample_mm->cast<float>();
      in.points_mm.assign(3 * in.pixels(), 0.0f);
      for (int y = 0; y < in.height; ++y)
        for (int x = 0; x < in.width; ++x) {
          const auto q = dataset.camera->PointOnSample(x + 0.5, y + 0.5);
          float* out = &in.points_mm[3 * (std::size_t(y) * in.width + x)];
          if (q) out[0] = float(q->x()), out[1] = float(q->y()), out[2] = float(q->z());
        }
      in.light_model_note = "point lights: per-pixel L from LED positions";
    }
  } else if (dataset.lights.model == core::LightModel::kPoint) {
    in.light_model_note = "point lights: directional approximation requested";
  } else {
    in.light_model_note = "directional lights";
  }

  in.normals.assign(3 * in.pixels(), 0.0f);
  for (int64_t p = 0; p < in.pixels(); ++p) in.normals[3 * p + 2] = 1.0f;
  in.flat_normals = true;
  return in;
}

std::vector<std::string> CheckFittable(const FitInputs& in, const std::vector<int>& fit) {
  const auto refuse = [](const char* key, const std::string& message) {
    throw core::InputError({"", 0, 0, key}, message);
  };
  if (fit.size() < 3)
    refuse("lights", std::to_string(fit.size()) +
                         " light(s) to fit; a fit needs at least 3 (fewer --holdout/--light-stride, or more lights)");
  if (in.mask_pixels == 0) refuse("mask", "the mask selects no pixel; expected a mask with white sample pixels");
  int above = 0;
  for (int k : fit)
    above += in.light_model == core::LightModel::kPoint ? in.light_pos_mm[k].z() > 0 : in.light_dir[k].z() > 0;
  if (above < 3)
    refuse("lights", "only " + std::to_string(above) + " of the " + std::to_string(fit.size()) +
                         " fitted lights are above the sample's horizon (z > 0); a fit needs at least 3");
  const std::vector<int64_t> pixels = EvenMaskedPixels(in, 65536);
  int64_t usable_samples = 0, few_lights = 0;
  for (int64_t p : pixels) {
    int usable = 0;
    for (int k : fit) {
      const float mx = std::max({in.Stored(k, p, 0), in.Stored(k, p, 1), in.Stored(k, p, 2)});
      float l[3];
      in.LightAt(k, p, l);
      if (mx > in.validity.black && mx < in.validity.saturation && l[2] > 0) ++usable;
    }
    usable_samples += usable;
    few_lights += usable < 3;
  }
  const double samples = double(pixels.size()) * double(fit.size());
  if (usable_samples == 0)
    refuse("images", "no masked sample of the " + std::to_string(fit.size()) +
                         " fitted lights carries signal (every one is black, saturated or lit from below the "
                         "horizon): nothing to fit");
  std::vector<std::string> warnings;
  const double few = double(few_lights) / double(pixels.size());
  if (few > 0.05) {
    std::ostringstream m;
    m << 100.0 * few << "% of the masked pixels have fewer than 3 usable lights (not black, not saturated, above "
      << "the horizon): their material is a guess";
    warnings.push_back(m.str());
  }
  if (usable_samples / samples < 0.05) {
    std::ostringstream m;
    m << "only " << 100.0 * usable_samples / samples << "% of the masked samples carry signal (the others are black "
      << "or saturated)";
    warnings.push_back(m.str());
  }
  for (const auto& w : warnings) PHOTORIG_LOG(kWarning) << "fit: " << w;
  return warnings;
}

void SplitHoldout(int count, int holdout, std::vector<int>* fit, std::vector<int>* held_out) {
  fit->clear();
  held_out->clear();
  for (int k = 0; k < count; ++k) {
    if (holdout >= 2 && k % holdout == 0)
      held_out->push_back(k);
    else
      fit->push_back(k);
  }
}

std::vector<int64_t> EvenMaskedPixels(const FitInputs& in, int64_t wanted) {
  std::vector<int64_t> all;
  all.reserve(in.mask_pixels);
  for (int64_t p = int64_t(in.row_begin) * in.width; p < int64_t(in.row_end) * in.width; ++p)
    if (in.mask[p]) all.push_back(p);
  if (int64_t(all.size()) <= wanted) return all;
  std::vector<int64_t> out;
  out.reserve(wanted);
  const double step = double(all.size()) / wanted;
  for (int64_t i = 0; i < wanted; ++i) out.push_back(all[std::size_t(i * step + step / 2)]);
  return out;
}

void ChooseLights(int count, int holdout, int light_stride, std::vector<int>* fit, std::vector<int>* held_out) {
  std::vector<int> all_fit;
  SplitHoldout(count, holdout, &all_fit, held_out);
  fit->clear();
  for (std::size_t i = 0; i < all_fit.size(); ++i)
    if (int(i) % light_stride == 0) fit->push_back(all_fit[i]);
}

}  // namespace photorig::fit
