#pragma once
// Synthetic multi-light stacks with known ground truth for the fit tests: a flat or spherical
// sample under directional lights, rendered with core/blinn_phong.h (the formula under test
// elsewhere), optional per-pixel s maps (eq. 5), noise, clipping.

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <random>
#include <vector>

#include "core/blinn_phong.h"
#include "core/dataset.h"
#include "core/image.h"
#include "core/image_io.h"

namespace photorig::fit::testing {

struct SyntheticOptions {
  int width = 48;
  int height = 40;
  int lights = 40;
  double min_elevation_deg = 15;  // lights on a spiral between this and 85°
  double max_elevation_deg = 85;
  bool sphere = false;  // a sphere filling the frame (mask = disc) instead of flat
  double kd[3] = {0.45, 0.35, 0.25};
  double ks[3] = {0.30, 0.30, 0.30};
  double n = 40;
  double s_amplitude = 0.0;  // s maps: zero-mean per-pixel pattern of this amplitude
  double noise = 0.0;        // Gaussian σ on the normalised radiance
  bool u16 = true;           // 16-bit storage (else float)
  unsigned seed = 7;
  // Replaces the lights (unit directions) when non-empty.
  std::vector<Eigen::Vector3d> directions;
  // Replaces the shading: returns RGB for (x, y, k, L) when set.
  std::function<Eigen::Vector3d(int, int, int, const Eigen::Vector3d&)> shade;
};

struct Synthetic {
  core::Dataset dataset;
  core::ImageStack stack;
  std::vector<uint8_t> mask;
  std::vector<Eigen::Vector3d> normals;  // per pixel
  std::vector<Eigen::Vector3d> s[3];     // per channel per pixel
};

inline std::vector<Eigen::Vector3d> SpiralLights(int count, double min_el_deg, double max_el_deg) {
  std::vector<Eigen::Vector3d> out;
  for (int k = 0; k < count; ++k) {
    const double t = count > 1 ? double(k) / (count - 1) : 0.5;
    const double el = (min_el_deg + t * (max_el_deg - min_el_deg)) * M_PI / 180.0;
    const double az = k * 2.399963;  // golden angle
    out.emplace_back(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
  }
  return out;
}

inline Synthetic MakeSynthetic(const SyntheticOptions& o) {
  Synthetic syn;
  const std::vector<Eigen::Vector3d> dirs =
      o.directions.empty() ? SpiralLights(o.lights, o.min_elevation_deg, o.max_elevation_deg) : o.directions;
  const int k_count = static_cast<int>(dirs.size());
  core::Dataset& d = syn.dataset;
  d.format = core::DatasetFormat::kLp;
  d.root = "synthetic";
  d.exposure_scale.assign(k_count, 1.0);
  d.info.width = o.width;
  d.info.height = o.height;
  d.info.channels = 3;
  d.info.bits_per_sample = o.u16 ? 16 : 32;
  for (int k = 0; k < k_count; ++k) {
    core::Light l;
    l.direction_in_sample = dirs[k].normalized();
    d.lights.lights.push_back(l);
    d.images.push_back("synthetic_" + std::to_string(k) + ".png");
  }
  syn.stack =
      core::ImageStack(k_count, o.width, o.height, 3, o.u16 ? core::StackStorage::kUInt16 : core::StackStorage::kFloat);
  const std::size_t npix = std::size_t(o.width) * o.height;
  syn.mask.assign(npix, 1);
  syn.normals.assign(npix, Eigen::Vector3d::UnitZ());
  for (auto& s : syn.s) s.assign(npix, Eigen::Vector3d::Zero());
  const double cx = o.width / 2.0, cy = o.height / 2.0, r = std::min(o.width, o.height) / 2.0 - 1;
  for (int y = 0; y < o.height; ++y)
    for (int x = 0; x < o.width; ++x) {
      const std::size_t p = std::size_t(y) * o.width + x;
      if (o.sphere) {
        const double u = (x + 0.5 - cx) / r, v = -(y + 0.5 - cy) / r;  // y up
        if (u * u + v * v >= 0.95) {
          syn.mask[p] = 0;
          continue;
        }
        syn.normals[p] = Eigen::Vector3d(u, v, std::sqrt(1 - u * u - v * v));
      }
      // Zero-mean pattern: products of sines over the frame.
      const double a = std::sin(2 * M_PI * x / o.width * 3), b = std::cos(2 * M_PI * y / o.height * 2);
      for (int c = 0; c < 3; ++c)
        syn.s[c][p] = o.s_amplitude * Eigen::Vector3d(a * (c + 1) / 3.0, b * (3 - c) / 3.0, a * b);
    }
  std::mt19937 rng(o.seed);
  std::normal_distribution<double> noise(0.0, 1.0);
  const Eigen::Vector3d view = Eigen::Vector3d::UnitZ();
  for (int k = 0; k < k_count; ++k) {
    const Eigen::Vector3d l = dirs[k].normalized();
    const Eigen::Vector3d h = core::HalfVector<double>(l, view);
    for (int y = 0; y < o.height; ++y)
      for (int x = 0; x < o.width; ++x) {
        const std::size_t p = std::size_t(y) * o.width + x;
        Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
        if (syn.mask[p]) {
          if (o.shade) {
            rgb = o.shade(x, y, k, l);
          } else {
            for (int c = 0; c < 3; ++c)
              rgb[c] = core::BlinnPhong<double>(syn.normals[p], l, view, o.kd[c], o.ks[c], o.n) +
                       (core::Dot3(syn.normals[p].data(), l.data()) > 0 ? syn.s[c][p].dot(h) : 0.0);
          }
          for (int c = 0; c < 3; ++c) rgb[c] += o.noise * noise(rng);
        }
        for (int c = 0; c < 3; ++c) {
          const double v = std::min(1.0, std::max(0.0, rgb[c]));
          if (o.u16)
            syn.stack.U16(k).at(x, y, c) = static_cast<uint16_t>(std::lround(v * 65535.0));
          else
            syn.stack.F32(k).at(x, y, c) = static_cast<float>(v);
        }
      }
  }
  return syn;
}

// Writes a synthetic stack as image files ("img K" + `ext`: 16-bit PNG, or 8-bit sRGB at
// bits = 8, unless `encode` says otherwise) with set.lp, and mask.png when the mask is not full (or always). Returns
// `dir`.
enum class MaskFile { kWhenPartial, kAlways };
inline std::filesystem::path WriteSyntheticSet(const Synthetic& syn, const std::filesystem::path& dir,
                                               const std::string& ext = ".png", int bits = 16,
                                               MaskFile mask = MaskFile::kWhenPartial,
                                               core::WriteOptions::Encode encode = core::WriteOptions::Encode::kAuto) {
  std::filesystem::create_directories(dir);
  std::vector<core::LpEntry> entries;
  const auto& st = syn.stack;
  for (int k = 0; k < st.count(); ++k) {
    core::Image img(st.width(), st.height(), 3);
    for (int y = 0; y < st.height(); ++y)
      for (int x = 0; x < st.width(); ++x)
        for (int c = 0; c < 3; ++c) img.at(x, y, c) = st.Value(k, x, y, c);
    const std::string name = "img " + std::to_string(k) + ext;  // a space, as .lp files allow
    core::WriteOptions wo;
    wo.bits = bits;
    wo.encode = encode;
    core::WriteImage(dir / name, img.view(), wo);
    core::LpEntry e;
    e.file = name;
    e.direction = syn.dataset.lights.lights[k].direction_in_sample;
    entries.push_back(e);
  }
  core::WriteLp(dir / "set.lp", entries);
  if (mask == MaskFile::kAlways || std::find(syn.mask.begin(), syn.mask.end(), 0) != syn.mask.end()) {
    core::Image m(st.width(), st.height(), 1);
    for (std::size_t p = 0; p < syn.mask.size(); ++p) m.data()[p] = syn.mask[p];
    core::WriteOptions wo;
    wo.bits = 8;
    wo.encode = core::WriteOptions::Encode::kLinear;
    core::WriteImage(dir / "mask.png", m.view(), wo);
  }
  return dir;
}

}  // namespace photorig::fit::testing
