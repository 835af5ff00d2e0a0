#pragma once
// The simulated sample's material: a spatially varying surface with a known answer.
//
//   f*(P, L, V) = f_r(P) + s(P) · H         (the paper's model, eq. 2 + eq. 5)
//   f_r(P)     = kd(P) max(N.L, 0) + ks max(N.H, 0)^n   (core/blinn_phong.h)
//
// kd(P) is an albedo texture (two colours mixed by smooth value noise), ks and n are global,
// s(P) is a smooth known residual field (per colour channel, a 3-vector), N(P) comes from a
// height field h(P) that also casts shadows onto itself — an effect the paper's model only
// approximates. Everything is defined on the sample plane in the sample frame (mm) and
// sampled on a regular texel grid (bilinear lookups).

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace photorig::sim {

struct MaterialSpec {
  std::string name = "textured";
  Eigen::Vector3d albedo_a{0.62, 0.42, 0.25};  // kd of the first colour, linear RGB, [0, 1]
  Eigen::Vector3d albedo_b{0.20, 0.32, 0.52};  // kd of the second colour
  double texture_scale_mm = 5.0;               // feature size of the colour pattern, > 0
  Eigen::Vector3d ks{0.30, 0.30, 0.30};        // specular albedo, [0, 10]
  double exponent = 60;                        // Blinn-Phong n, [1, 10^4]
  double s_amplitude = 0.04;                   // max |s| component, [0, 1]
  double height_amplitude_mm = 0.5;            // bump height, [0, 10]
  double bump_radius_mm = 0.6;                 // bump size (Gaussian sigma), > 0
  double bump_density_per_mm2 = 0.3;           // bumps per mm², [0, 10]

  bool IsValid(std::string* why) const;
};

// Built-in materials: "textured" (default), "matte" (no specular, no residual), "glossy"
// (sharp lobe), "flat" (textured, no height field, so no self-shadowing).
std::vector<std::string> MaterialPresetNames();
// A preset by name, or a JSON file with any of MaterialSpec's fields (same names; vectors as
// [r, g, b]). InputError naming the file/key, or listing the presets.
MaterialSpec LoadMaterialSpec(const std::string& name_or_file);

// The material sampled on a texel grid covering the sample region (plus a margin).
class MaterialField {
 public:
  // `centre_mm`/`size_mm`: the sample region; `texel_mm` > 0; seed fixes the pattern.
  MaterialField(const MaterialSpec& spec, const Eigen::Vector2d& centre_mm, const Eigen::Vector2d& size_mm,
                double texel_mm, uint64_t seed);

  const MaterialSpec& spec() const { return spec_; }
  // Bilinear lookups at a point of the plane (sample frame, mm); clamped at the grid edge.
  Eigen::Vector3f Albedo(double x, double y) const;
  float Height(double x, double y) const;
  // s for channel c (0..2), a 3-vector in the sample frame.
  Eigen::Vector3f S(double x, double y, int c) const;
  // Unit normal from the height field's central differences.
  Eigen::Vector3f Normal(double x, double y) const;
  float max_height() const { return max_height_; }
  float min_height() const { return min_height_; }
  double texel_mm() const { return texel_; }

  // True when the straight segment from the surface point (x, y, h(x, y)) toward `light`
  // (sample frame, mm) passes below the height field (self-shadowing).
  bool Shadowed(double x, double y, const Eigen::Vector3d& light) const;

 private:
  float Lookup(const std::vector<float>& grid, int channels, int c, double x, double y) const;

  MaterialSpec spec_;
  double x0_ = 0, y0_ = 0, texel_ = 0.1;
  int nx_ = 0, ny_ = 0;
  std::vector<float> albedo_;  // nx × ny × 3
  std::vector<float> height_;  // nx × ny
  std::vector<float> s_;       // nx × ny × 9 (channel-major: R.xyz, G.xyz, B.xyz)
  float max_height_ = 0, min_height_ = 0;
};

}  // namespace photorig::sim
