#pragma once
// Light sets: one entry per image of a multi-light set.
//
// Frame: the dataset's sample frame. For .lp and DiLiGenT sets (and uncalibrated captures)
// that is the image-aligned frame of those formats: x right, y up, z toward the camera.
// For calibrated captures it is the sample frame of calibration.json (z = outward normal).
// Directions point from the surface to the light and are unit length.

#include <Eigen/Core>
#include <optional>
#include <vector>

namespace photorig::core {

enum class LightModel {
  kDirectional,  // one direction per light, the same for every pixel
  kPoint,        // an LED position (mm, sample frame) per light; L varies per pixel
};
const char* ToString(LightModel model);

// Normalises a finite direction without overflow (scales by its largest component first).
// Returns false, leaving *v unchanged, for a zero or non-finite vector.
bool NormalizeDirection(Eigen::Vector3d* v);

struct Light {
  Eigen::Vector3d direction_in_sample = Eigen::Vector3d::UnitZ();  // unit; for kPoint: toward the
                                                                   // light from the sample origin
  std::optional<Eigen::Vector3d> position_in_sample_mm;            // set for kPoint
  Eigen::Vector3f intensity = Eigen::Vector3f::Ones();             // RGB radiant intensity (relative)
};

struct LightSet {
  LightModel model = LightModel::kDirectional;
  std::vector<Light> lights;

  int size() const { return static_cast<int>(lights.size()); }
  // Elevation above the sample plane, degrees, in [-90, 90].
  double ElevationDegrees(int k) const;
  // A copy keeping only the lights whose indices are given, in that order.
  LightSet Subset(const std::vector<int>& indices) const;
};

}  // namespace photorig::core
