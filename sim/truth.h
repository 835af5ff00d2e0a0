#pragma once
// OUT/truth/ of a simulation (docs/simulator.md, "OUT/truth/"): truth.json, calibration.json
// (the true geometry as calibration/ would write it), flat_field.exr and material.exr.

#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

#include "core/material.h"
#include "rig-config/rig.h"
#include "sim/scene.h"
#include "sim/sensor.h"

namespace photorig::sim {

inline constexpr const char* kTruthFormat = "photorig.simtruth/1";

// Sensor value scale: Scene::Render's images are at this exposure.
inline constexpr double kReferenceExposureUs = 8000;

// A hand-held board view of the capture set: its state and the print's pose.
struct BoardViewTruth {
  std::string state;
  Eigen::Isometry3d cam_from_board;
};

// The ground-truth material as a model of the catalogue every tool reads (render, eval, view,
// export): phong+srf+albedo with the global lobe (kd 0, ks, n), the per-pixel albedo a.*, the
// residual s.* and the normals, plus the relief's "height" (mm); the true camera in params so
// that the view varies per pixel as in the simulated frames. Not modelled: self-shadowing, and
// the simulator's zero response below the horizon (N.L <= 0). The values are in the capture
// set's units, as a fit of it gives them (params "truth"/"scale": the factor from the true kd,
// s and ks): `light_exposure_us` is the median exposure of the light frames.
inline constexpr const char* kTruthModel = "phong+srf+albedo";
std::vector<std::string> TruthMaterialChannels();
core::Material TruthMaterial(const Scene& scene, double light_exposure_us);

// Writes the four files into `dir` (which exists); `light_exposure_us` as for TruthMaterial.
void WriteTruth(const rigconfig::Rig& rig, const Scene& scene, const SensorOptions& sensor,
                const std::vector<BoardViewTruth>& board_views, double light_exposure_us,
                const std::filesystem::path& dir);

}  // namespace photorig::sim
