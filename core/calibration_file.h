#pragma once
// calibration.json ("photorig.calibration/1", docs/formats.md): what calibration/ measures
// and fit/ consumes — intrinsics, the camera's pose over the sample, one light per LED,
// per-LED RGB intensity, a flat-field image beside it, and the residual errors.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/lights.h"

namespace photorig::core {

inline constexpr const char* kCalibrationFormat = "photorig.calibration/1";

// Pinhole intrinsics with OpenCV's distortion (k1 k2 p1 p2 [k3 [k4 k5 k6]]), pixels.
struct CameraIntrinsics {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::vector<double> distortion;         // OpenCV order; empty = none
  std::string distortion_model = "none";  // "none", "radial2", "radial3", "brown5", "rational8"

  // Pixel → normalised undistorted camera ray (x, y, 1), by fixed-point iteration.
  Eigen::Vector3d Unproject(double u, double v) const;
  // Camera-frame point → pixel, with distortion.
  Eigen::Vector2d Project(const Eigen::Vector3d& point_in_cam) const;
};

// The camera over the sample: intrinsics and cam_from_sample (mm).
struct CameraGeometry {
  CameraIntrinsics intrinsics;
  Eigen::Isometry3d cam_from_sample = Eigen::Isometry3d::Identity();

  Eigen::Vector3d CameraCentreInSample() const;
  // Where pixel (u, v) looks at the sample plane z = 0, in the sample frame (mm).
  // nullopt when the ray misses the plane (parallel or behind the camera).
  std::optional<Eigen::Vector3d> PointOnSample(double u, double v) const;
  // Unit view direction V (surface → camera) at pixel (u, v), sample frame.
  Eigen::Vector3d ViewDirInSample(double u, double v) const;
};

struct LedCalibration {
  int id = 0;
  Eigen::Vector3d direction_in_sample = Eigen::Vector3d::UnitZ();  // unit
  std::optional<Eigen::Vector3d> position_in_sample_mm;
  std::optional<double> position_sigma_mm;              // 1σ of the triangulated position
  Eigen::Vector3f intensity = Eigen::Vector3f::Ones();  // RGB, relative (mean 1)
  double confidence = 1.0;                              // 0..1
  std::string source;                                   // "rig", "sphere", "spheres", "given"
};

struct Calibration {
  std::optional<CameraGeometry> camera;
  LightModel light_model = LightModel::kDirectional;
  std::string light_model_reason;  // why directional or near (see calibration/)
  std::vector<LedCalibration> leds;
  std::string flat_field;  // optional image path, relative to the json file
  // Optional image path, relative to the json file: the sample region as the camera sees it
  // (non-zero = a pixel whose whole footprint lies on the sample), the default mask of a fit.
  std::string sample_mask;
  nlohmann::json errors = nlohmann::json::object();  // residuals, per view/LED

  // The lights, in LED order of `ids` (InputError naming the id when one is missing).
  LightSet Lights(const std::vector<int>& ids, const std::filesystem::path& source) const;
};

Calibration ReadCalibration(const std::filesystem::path& path);
// The same for a parsed document; `source` names it in errors.
Calibration CalibrationFromJson(const nlohmann::json& doc, const std::filesystem::path& source);
void WriteCalibration(const std::filesystem::path& path, const Calibration& calibration);
nlohmann::json ToJson(const Calibration& calibration);

}  // namespace photorig::core
