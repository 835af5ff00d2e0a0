#pragma once
// The simulated rig: the true camera, LEDs, AprilTag board, mirror spheres and sample built
// from a rig description, and the renderer that images it under any set of lit LEDs.
//
// Frames: sample (= rig) frame, mm, z toward the camera; camera frame as OpenCV.
// Radiometry: Render() returns linear RGB relative to the sensor's full scale (1.0 =
// saturation) before noise: value = scale · vignetting(u, v) · Σ_k I_k (d_k0 / d_k)² f_k,
// where I_k is LED k's true RGB intensity, d_k its distance to the shaded point, d_k0 its
// distance to the sample origin (so I_k is the intensity at the sample centre) and f_k the
// surface's response (material f*, or the matte print of the board, or the chrome spheres).

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/calibration_file.h"
#include "core/image.h"
#include "rig-config/rig.h"
#include "sim/material.h"

namespace photorig::sim {

struct SceneOptions {
  uint64_t seed = 1;
  // Differences between the rig description (nominal) and the truth, 1σ; 0 = exact.
  double intrinsics_sigma = 0.01;      // relative error of fx, fy; cx, cy get 100× this in px
  double pose_sigma_mm = 1.0;          // camera position error, mm
  double pose_sigma_deg = 0.3;         // camera rotation error, degrees
  double led_position_sigma_mm = 1.0;  // LED position error, mm
  double led_intensity_sigma = 0.05;   // relative per-LED (and per-channel, /3) intensity error
  // Radiometry.
  double radiometric_scale = 0.55;  // sensor value of f = 1 at the centre, exposure_us = 8000 µs, gain 1
  double vignetting = 0.25;         // value falls by this fraction at the image corners, [0, 0.9]
  double ambient = 0.0;             // uniform ambient light (adds ambient·kd), sensor units
  // Targets and sample.
  double led_radius_mm = 4.0;       // LEDs as glowing spheres (what the mirror spheres reflect)
  double sphere_reflectance = 0.8;  // chrome
  // Black glass spheres instead (a marble, as DIY domes use): the reflectance is Fresnel's for
  // a dielectric of index 1.5 (4 % facing the camera, 100 % at the limb), and the spheres
  // mirror the lit plane around them (reflected rays that go down see the plane's albedo lit
  // by the LEDs) and cast shadows on it — the rim band that makes a glass sphere's outline
  // fade into a bright floor.
  bool sphere_glass = false;
  // The lens's point-spread function on the mirror spheres' reflections (Gaussian, 1σ, px;
  // 0 = none): an LED's reflection is hundreds of times over full scale, so the PSF's tail
  // spreads it over a few pixels, as a real lens does. The diffuse surfaces, whose blur is
  // below a pixel, are left sharp. [0, 5].
  double highlight_psf_sigma_px = 0.7;
  double board_white = 0.85;        // albedo of the board's paper
  double board_black = 0.04;        // albedo of the printed ink
  double background_albedo = 0.25;  // everything else on the plane
  double texel_mm = 0.1;            // material texel
  int supersampling = 4;            // n × n samples per pixel on board pixels, [1, 16]
  // n × n samples per pixel on the pixels that see a mirror sphere, [1, 16]: an LED 300 mm
  // away reflects as a spot of ~0.35 px radius, which 4 × 4 point samples place only to
  // ~0.04 px (8 × 8: ~0.012 px) — and a tenth of a pixel there is 0.2° in its ray.
  int sphere_supersampling = 8;
  int threads = 0;  // 0 = hardware concurrency
  MaterialSpec material;

  bool IsValid(std::string* why) const;
};

// One true LED.
struct TrueLed {
  int id = 0;
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();  // sample frame
  Eigen::Vector3d nominal_position_mm = Eigen::Vector3d::Zero();
  Eigen::Vector3d intensity = Eigen::Vector3d::Ones();  // RGB at the sample centre (relative)
  Eigen::Vector3d nominal_intensity = Eigen::Vector3d::Ones();
};

// One printed tag: id and its black square's corners (sample frame, z = 0) in the order
// AprilTag reports them (apriltag_detection_t::p[0..3]).
struct TrueTag {
  int id = 0;
  int row = 0, col = 0;
  std::array<Eigen::Vector3d, 4> corners_mm;
};

// What a pixel sees (at its centre).
enum class Surface : uint8_t { kNone = 0, kBackground, kBoard, kSample, kSphere };

class Scene {
 public:
  Scene(const rigconfig::Rig& rig, const SceneOptions& options);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  const rigconfig::Rig& rig() const { return rig_; }
  const SceneOptions& options() const { return options_; }
  int width() const { return camera_.intrinsics.width; }
  int height() const { return camera_.intrinsics.height; }
  const core::CameraGeometry& camera() const { return camera_; }
  const std::vector<TrueLed>& leds() const { return leds_; }
  const std::vector<TrueTag>& tags() const { return tags_; }
  const MaterialField& material() const { return *material_; }
  // Sensor value scale for an exposure (µs) and the rig's gain.
  double ExposureScale(double exposure_us) const;

  // Linear RGB image (width × height × 3) of the LEDs at the given indices into leds(), lit
  // together, for an exposure; without noise, unclamped.
  core::Image Render(const std::vector<int>& led_indices, double exposure_us) const;

  // Per-pixel truth maps in image space (sample pixels only; others 0 and mask 0):
  // channels albedo.RGB, s.R.xyz, s.G.xyz, s.B.xyz, normal.xyz, height, mask.
  static std::vector<std::string> TruthChannelNames();
  core::Image TruthMaps() const;
  core::Image Vignetting() const;  // 1 channel
  const std::vector<Surface>& surfaces() const { return surface_; }

  // Where a mirror sphere's centre projects; where LED k's highlight on sphere s lies, by the
  // analytic reflection (the point whose normal bisects the directions to camera and LED),
  // in the sample frame and in pixels. nullopt when the point is hidden.
  Eigen::Vector3d SphereHighlightPoint(int sphere, int led) const;
  std::optional<Eigen::Vector2d> SphereHighlightPixel(int sphere, int led) const;

  // A hand-held view of the rig's printed board (as a user holds a print of it in front of
  // the camera to calibrate the intrinsics): the board frame is the rig frame's board
  // coordinates (the print at z = 0, +z its front), placed at `cam_from_board`. Evenly lit:
  // the print's white reads `white_level` (sensor units) before vignetting; pixels off the
  // print see a dim background. Supersampled; without noise. Needs a board (CHECK).
  core::Image RenderBoardView(const Eigen::Isometry3d& cam_from_board, double white_level) const;
  // `count` poses of the hand-held board, deterministic from `seed`: tilts uniformly spread
  // over [min_tilt_deg, max_tilt_deg] about axes all round the board, in-plane rolls up to
  // ±15°, centres spread over a 3 × 3 grid of the frame, each as near the camera as keeps
  // the whole print inside the image (with a margin of 3% of the width).
  std::vector<Eigen::Isometry3d> HandHeldBoardPoses(int count, double min_tilt_deg, double max_tilt_deg,
                                                    uint64_t seed) const;

 private:
  struct Pixel;
  void BuildGBuffer();
  Eigen::Vector3f BoardAlbedo(double x, double y) const;  // the print at a point of the plane
  Eigen::Vector3f PlaneAlbedo(double x, double y, Surface* surface) const;
  bool InSample(double x, double y) const;

  rigconfig::Rig rig_;
  SceneOptions options_;
  core::CameraGeometry camera_;
  Eigen::Vector3d camera_centre_;
  std::vector<TrueLed> leds_;
  std::vector<TrueTag> tags_;
  std::unique_ptr<MaterialField> material_;
  // Board print lookup: per grid cell, the tag's 10×10 pattern (true = white) or empty.
  std::vector<std::vector<uint8_t>> tag_patterns_;  // rows × cols, each 100 entries or empty
  // G-buffer.
  std::vector<Surface> surface_;
  std::vector<Eigen::Vector3f> point_;   // sample-frame point at the pixel centre
  std::vector<Eigen::Vector3f> albedo_;  // supersampled albedo (board, background, sample)
  std::vector<float> vignetting_;
  // Sphere pixels: sub-sample reflected rays (origin, direction) per sphere pixel, and where
  // in the pixel the sub-sample lies (offset from the pixel centre, pixels, in (−0.5, 0.5)):
  // the PSF is centred there, so a glint smaller than a pixel keeps its sub-pixel position.
  struct SphereSample {
    std::size_t pixel;
    Eigen::Vector3f origin, direction;
    Eigen::Vector2f offset;
    float reflectance = 0;                                   // sphere_glass: Fresnel's at this sample
    Eigen::Vector3f plane_point = Eigen::Vector3f::Zero();   // sphere_glass: where the ray meets z = 0
    Eigen::Vector3f plane_albedo = Eigen::Vector3f::Zero();  // zero: the ray does not meet the plane
  };
  // Whether the segment from `p` to `led` passes through a mirror sphere (its shadow).
  bool SphereShadow(const Eigen::Vector3d& p, const Eigen::Vector3d& led) const;
  std::vector<SphereSample> sphere_samples_;
};

// The sample's response f* for one colour channel — the renderer's shading, exposed for the
// physics tests: BlinnPhong(N, L, V; kd, ks, n) + s·H (core/blinn_phong.h), clamped at 0
// (a surface does not emit). Unit vectors, sample frame; 0 when N·L <= 0.
double SampleResponse(const Eigen::Vector3d& normal, const Eigen::Vector3d& light, const Eigen::Vector3d& view,
                      double kd, double ks, double exponent, const Eigen::Vector3d& s);

// Projects the rig's camera mount to cam_from_sample (no perturbation).
Eigen::Isometry3d CamFromSampleOfMount(const rigconfig::CameraMount& mount);

}  // namespace photorig::sim
