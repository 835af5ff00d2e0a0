#pragma once
// Light calibration: LED positions from the rig description, directions from mirror-sphere
// reflections, near-light positions by least-squares ray triangulation (two or more
// spheres, or one sphere at known positions), and the choice between the directional and
// the near-light model.

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/calibration_file.h"
#include "core/lights.h"

namespace photorig::calibration {

// One reflected ray toward an LED, sample frame: from the highlight's surface point.
struct LightRay {
  Eigen::Vector3d origin_mm = Eigen::Vector3d::Zero();   // where the ray leaves (the sphere surface)
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();  // unit, toward the LED
  double sigma_rad = 1e-3;                               // angular 1σ of the direction, > 0
  double weight = 1.0;                                   // e.g. the highlight's confidence, (0, 1]
};

struct NearLightEstimate {
  bool ok = false;
  Eigen::Vector3d position_mm = Eigen::Vector3d::Zero();
  double sigma_mm = 0;       // 1σ along the worst-determined axis (usually the depth)
  double rms_angle_deg = 0;  // angles between the rays and the directions to the estimate
  double chi2 = 0;           // Σ (angle / σ)² over rays (2 per ray, minus 3)
  int rays = 0;
};

// The point nearest (in the least-squares sense, each ray weighted by w/(ρσ)², ρ its
// distance to the point) to all rays; needs ≥ 2 rays that are not parallel. Its covariance
// is the inverse of Σ (I − ddᵀ)·w/(ρσ)², scaled up by χ²/dof when the rays disagree more
// than their σ says.
NearLightEstimate TriangulateRays(const std::vector<LightRay>& rays);

// A weighted mean direction of rays (unit) and the RMS angle of the rays around it, degrees.
Eigen::Vector3d MeanDirection(const std::vector<LightRay>& rays, double* rms_deg = nullptr);

struct LightModelOptions {
  // A model "explains the measurements" when its reduced χ² (with the rays' σ) is below this.
  double max_reduced_chi2 = 2.0;  // > 0
  // The near model must lower χ² by at least this factor to be chosen over directional.
  double min_chi2_ratio = 2.0;  // ≥ 1
  // For lights from positions only (the rig, no measurements): near is chosen when the
  // direction to an LED varies over the sample by more than this, degrees.
  double max_direction_spread_deg = 0.5;  // > 0
  bool IsValid(std::string* why) const;
};

struct LightModelChoice {
  core::LightModel model = core::LightModel::kDirectional;
  std::string reason = "not run";
  double directional_reduced_chi2 = 0;
  double near_reduced_chi2 = 0;
  double directional_rms_deg = 0;
  double near_rms_deg = 0;
  int leds_compared = 0;

  // calibration.json's errors.light_model (the test's figures).
  nlohmann::json ToJson() const;
};

// From measured rays per LED (rays[k] = all rays seen for LED k; LEDs with fewer than two
// rays, or rays all from one point, do not count).
LightModelChoice ChooseLightModel(const std::vector<std::vector<LightRay>>& rays,
                                  const LightModelOptions& options = {});
// From LED positions alone (the rig description): the worst spread of the direction to each
// LED over the sample rectangle (corners of `sample_size_mm` around `sample_centre_mm`).
LightModelChoice ChooseLightModelFromPositions(const std::vector<Eigen::Vector3d>& positions_mm,
                                               const Eigen::Vector2d& sample_centre_mm,
                                               const Eigen::Vector2d& sample_size_mm,
                                               const LightModelOptions& options = {});

// Angle between two directions, degrees.
double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// Converts directions between the image-aligned frame of .lp files (x right, y up, z toward
// the camera) and a camera frame (x right, y down, z forward).
inline Eigen::Vector3d ImageAlignedFromCam(const Eigen::Vector3d& v) { return {v.x(), -v.y(), -v.z()}; }

}  // namespace photorig::calibration
