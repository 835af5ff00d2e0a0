#pragma once
// OUT/truth/ of a simulation (docs/simulator.md, "OUT/truth/"): truth.json, calibration.json
// (the true geometry as calibration/ would write it), flat_field.exr and material.exr.

#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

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

// Writes the four files into `dir` (which exists).
void WriteTruth(const rigconfig::Rig& rig, const Scene& scene, const SensorOptions& sensor,
                const std::vector<BoardViewTruth>& board_views, const std::filesystem::path& dir);

}  // namespace photorig::sim
