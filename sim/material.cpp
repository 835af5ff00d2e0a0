#include "sim/material.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"

namespace photorig::sim {

bool MaterialSpec::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  auto in01 = [](const Eigen::Vector3d& v, double hi) {
    return v.allFinite() && v.minCoeff() >= 0 && v.maxCoeff() <= hi;
  };
  if (!in01(albedo_a, 1) || !in01(albedo_b, 1)) return fail("albedo_a/albedo_b must be in [0, 1]");
  if (!(texture_scale_mm > 0)) return fail("texture_scale_mm must be > 0");
  if (!in01(ks, 10)) return fail("ks must be in [0, 10]");
  if (!(exponent >= 1 && exponent <= 1e4))
    return fail("exponent must be in [1, 10000], got " + std::to_string(exponent));
  if (!(s_amplitude >= 0 && s_amplitude <= 1)) return fail("s_amplitude must be in [0, 1]");
  if (!(height_amplitude_mm >= 0 && height_amplitude_mm <= 10)) return fail("height_amplitude_mm must be in [0, 10]");
  if (!(bump_radius_mm > 0)) return fail("bump_radius_mm must be > 0");
  if (!(bump_density_per_mm2 >= 0 && bump_density_per_mm2 <= 10))
    return fail("bump_density_per_mm2 must be in [0, 10]");
  return true;
}

std::vector<std::string> MaterialPresetNames() { return {"textured", "matte", "glossy", "flat"}; }

namespace {

bool Preset(const std::string& name, MaterialSpec* spec) {
  MaterialSpec m;
  m.name = name;
  if (name == "textured") {
  } else if (name == "matte") {
    m.ks = Eigen::Vector3d::Zero();
    m.exponent = 1;
    m.s_amplitude = 0;
  } else if (name == "glossy") {
    m.ks = Eigen::Vector3d(0.6, 0.6, 0.6);
    m.exponent = 300;
    m.s_amplitude = 0.02;
  } else if (name == "flat") {
    m.height_amplitude_mm = 0;
  } else {
    return false;
  }
  *spec = m;
  return true;
}

// Smooth value noise in [-1, 1] on a lattice of pitch `scale` (cubic Hermite interpolation).
class ValueNoise {
 public:
  ValueNoise(double x0, double y0, double w, double h, double scale, std::mt19937_64* rng)
      : x0_(x0), y0_(y0), scale_(scale) {
    nx_ = static_cast<int>(std::ceil(w / scale)) + 3;
    ny_ = static_cast<int>(std::ceil(h / scale)) + 3;
    std::uniform_real_distribution<double> u(-1, 1);
    v_.resize(std::size_t(nx_) * ny_);
    for (auto& x : v_) x = u(*rng);
  }
  double operator()(double x, double y) const {
    const double fx = std::clamp((x - x0_) / scale_ + 1, 0.0, nx_ - 1.001);
    const double fy = std::clamp((y - y0_) / scale_ + 1, 0.0, ny_ - 1.001);
    const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
    double tx = fx - ix, ty = fy - iy;
    tx = tx * tx * (3 - 2 * tx);
    ty = ty * ty * (3 - 2 * ty);
    auto at = [&](int i, int j) { return v_[std::size_t(j) * nx_ + i]; };
    return (at(ix, iy) * (1 - tx) + at(ix + 1, iy) * tx) * (1 - ty) +
           (at(ix, iy + 1) * (1 - tx) + at(ix + 1, iy + 1) * tx) * ty;
  }

 private:
  double x0_, y0_, scale_;
  int nx_ = 0, ny_ = 0;
  std::vector<double> v_;
};

}  // namespace

MaterialSpec LoadMaterialSpec(const std::string& name_or_file) {
  MaterialSpec spec;
  if (Preset(name_or_file, &spec)) return spec;
  std::error_code ec;
  if (!std::filesystem::is_regular_file(name_or_file, ec)) {
    std::string names;
    for (const auto& n : MaterialPresetNames()) names += (names.empty() ? "" : ", ") + n;
    throw core::InputError(core::InputLocation{name_or_file, 0, 0, "--material"},
                           "no such file, and not a material preset; expected a JSON file or one of: " + names);
  }
  const std::filesystem::path path(name_or_file);
  const nlohmann::json j = core::JsonReader::Parse(core::ReadFile(path), path);
  core::JsonReader r(j, path);
  if (!j.is_object()) r.Fail("an object with material fields");
  static const std::vector<std::string> kKeys = {"name",
                                                 "albedo_a",
                                                 "albedo_b",
                                                 "texture_scale_mm",
                                                 "ks",
                                                 "exponent",
                                                 "s_amplitude",
                                                 "height_amplitude_mm",
                                                 "bump_radius_mm",
                                                 "bump_density_per_mm2"};
  for (const auto& item : j.items()) {
    if (std::find(kKeys.begin(), kKeys.end(), item.key()) == kKeys.end()) {
      std::string list;
      for (const auto& k : kKeys) list += (list.empty() ? "" : ", ") + k;
      core::JsonReader(item.value(), path, "/" + item.key())
          .Fail("a known key (" + list + "), not '" + item.key() + "'");
    }
  }
  spec.name = r.String("name", path.stem().string());
  if (r.Has("albedo_a")) spec.albedo_a = r.At("albedo_a").Vec3();
  if (r.Has("albedo_b")) spec.albedo_b = r.At("albedo_b").Vec3();
  if (r.Has("ks")) spec.ks = r.At("ks").Vec3();
  spec.texture_scale_mm = r.Number("texture_scale_mm", spec.texture_scale_mm);
  spec.exponent = r.Number("exponent", spec.exponent);
  spec.s_amplitude = r.Number("s_amplitude", spec.s_amplitude);
  spec.height_amplitude_mm = r.Number("height_amplitude_mm", spec.height_amplitude_mm);
  spec.bump_radius_mm = r.Number("bump_radius_mm", spec.bump_radius_mm);
  spec.bump_density_per_mm2 = r.Number("bump_density_per_mm2", spec.bump_density_per_mm2);
  std::string why;
  if (!spec.IsValid(&why)) throw core::InputError(core::InputLocation{path.string(), 0, 0, ""}, why);
  return spec;
}

MaterialField::MaterialField(const MaterialSpec& spec, const Eigen::Vector2d& centre_mm, const Eigen::Vector2d& size_mm,
                             double texel_mm, uint64_t seed)
    : spec_(spec), texel_(texel_mm) {
  std::string why;
  PHOTORIG_CHECK(spec.IsValid(&why));
  PHOTORIG_CHECK_GT(texel_mm, 0.0);
  const double margin = 4 * spec.bump_radius_mm + 2 * texel_mm;
  const double w = size_mm.x() + 2 * margin, h = size_mm.y() + 2 * margin;
  x0_ = centre_mm.x() - w / 2;
  y0_ = centre_mm.y() - h / 2;
  nx_ = static_cast<int>(std::ceil(w / texel_mm)) + 1;
  ny_ = static_cast<int>(std::ceil(h / texel_mm)) + 1;
  PHOTORIG_CHECK_LE(double(nx_) * ny_, 1e8);

  std::mt19937_64 rng(seed ^ 0x6d617465726961ULL);
  const ValueNoise colour(x0_, y0_, w, h, spec.texture_scale_mm, &rng);
  const ValueNoise grain(x0_, y0_, w, h, spec.texture_scale_mm / 6, &rng);
  std::vector<ValueNoise> s_noise;
  for (int i = 0; i < 9; ++i) s_noise.emplace_back(x0_, y0_, w, h, spec.texture_scale_mm * 2, &rng);

  // Bumps: Gaussian domes and dents, with random centres, sizes and signs.
  struct Bump {
    double x, y, sigma, a;
  };
  std::vector<Bump> bumps;
  if (spec.height_amplitude_mm > 0) {
    const int count = static_cast<int>(std::round(spec.bump_density_per_mm2 * w * h));
    std::uniform_real_distribution<double> ux(x0_, x0_ + w), uy(y0_, y0_ + h), us(0.6, 1.4), ua(-0.4, 1.0);
    for (int i = 0; i < count; ++i) {
      bumps.push_back({ux(rng), uy(rng), spec.bump_radius_mm * us(rng), spec.height_amplitude_mm * ua(rng)});
    }
  }

  albedo_.assign(std::size_t(nx_) * ny_ * 3, 0.0f);
  height_.assign(std::size_t(nx_) * ny_, 0.0f);
  s_.assign(std::size_t(nx_) * ny_ * 9, 0.0f);
  for (int j = 0; j < ny_; ++j) {
    const double y = y0_ + j * texel_;
    for (int i = 0; i < nx_; ++i) {
      const double x = x0_ + i * texel_;
      const std::size_t k = std::size_t(j) * nx_ + i;
      // A fairly sharp mix of the two colours plus fine grain: edges for the fit to keep.
      double t = 0.5 + 1.6 * colour(x, y);
      t = std::clamp(t, 0.0, 1.0);
      t = t * t * (3 - 2 * t);
      const double g = 1.0 + 0.08 * grain(x, y);
      for (int c = 0; c < 3; ++c) {
        albedo_[k * 3 + c] =
            static_cast<float>(std::clamp(((1 - t) * spec.albedo_a[c] + t * spec.albedo_b[c]) * g, 0.0, 1.0));
      }
      for (int c = 0; c < 9; ++c) s_[k * 9 + c] = static_cast<float>(spec.s_amplitude * s_noise[c](x, y));
    }
  }
  for (const Bump& b : bumps) {
    const double reach = 3.5 * b.sigma;
    const int i0 = std::max(0, int((b.x - reach - x0_) / texel_)),
              i1 = std::min(nx_ - 1, int((b.x + reach - x0_) / texel_) + 1);
    const int j0 = std::max(0, int((b.y - reach - y0_) / texel_)),
              j1 = std::min(ny_ - 1, int((b.y + reach - y0_) / texel_) + 1);
    for (int j = j0; j <= j1; ++j) {
      for (int i = i0; i <= i1; ++i) {
        const double dx = x0_ + i * texel_ - b.x, dy = y0_ + j * texel_ - b.y;
        height_[std::size_t(j) * nx_ + i] +=
            static_cast<float>(b.a * std::exp(-(dx * dx + dy * dy) / (2 * b.sigma * b.sigma)));
      }
    }
  }
  const auto [mn, mx] = std::minmax_element(height_.begin(), height_.end());
  min_height_ = *mn;
  max_height_ = *mx;
}

float MaterialField::Lookup(const std::vector<float>& grid, int channels, int c, double x, double y) const {
  const double fx = std::clamp((x - x0_) / texel_, 0.0, nx_ - 1.0001);
  const double fy = std::clamp((y - y0_) / texel_, 0.0, ny_ - 1.0001);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  const float tx = static_cast<float>(fx - ix), ty = static_cast<float>(fy - iy);
  auto at = [&](int i, int j) { return grid[(std::size_t(j) * nx_ + i) * channels + c]; };
  return (at(ix, iy) * (1 - tx) + at(ix + 1, iy) * tx) * (1 - ty) +
         (at(ix, iy + 1) * (1 - tx) + at(ix + 1, iy + 1) * tx) * ty;
}

Eigen::Vector3f MaterialField::Albedo(double x, double y) const {
  return {Lookup(albedo_, 3, 0, x, y), Lookup(albedo_, 3, 1, x, y), Lookup(albedo_, 3, 2, x, y)};
}

float MaterialField::Height(double x, double y) const { return Lookup(height_, 1, 0, x, y); }

Eigen::Vector3f MaterialField::S(double x, double y, int c) const {
  return {Lookup(s_, 9, 3 * c, x, y), Lookup(s_, 9, 3 * c + 1, x, y), Lookup(s_, 9, 3 * c + 2, x, y)};
}

Eigen::Vector3f MaterialField::Normal(double x, double y) const {
  const double d = texel_;
  const float gx = (Height(x + d, y) - Height(x - d, y)) / float(2 * d);
  const float gy = (Height(x, y + d) - Height(x, y - d)) / float(2 * d);
  return Eigen::Vector3f(-gx, -gy, 1.0f).normalized();
}

bool MaterialField::Shadowed(double x, double y, const Eigen::Vector3d& light) const {
  if (max_height_ - min_height_ <= 0) return false;
  const double h0 = Height(x, y);
  const Eigen::Vector3d d = light - Eigen::Vector3d(x, y, h0);
  const double horizontal = std::hypot(d.x(), d.y());
  if (horizontal < 1e-9) return false;
  const double slope = d.z() / horizontal;  // rise per mm along the ground
  if (slope <= 0) return true;
  const double reach = std::min((max_height_ - h0) / slope, horizontal);
  const double ux = d.x() / horizontal, uy = d.y() / horizontal;
  // Step half a texel; start one step out so the point does not shadow itself.
  const double step = 0.5 * texel_;
  for (double t = step; t <= reach; t += step) {
    if (Height(x + ux * t, y + uy * t) > h0 + slope * t + 1e-4) return true;
  }
  return false;
}

}  // namespace photorig::sim
