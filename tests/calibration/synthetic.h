#pragma once
// Test-only renderers with exact ground truth: a tag board seen by a pinhole camera, and a
// mirror sphere reflecting a small glowing LED. Independent of sim/ (the simulator has its
// own renderer; these keep the calibration tests self-contained).

#include <Eigen/Geometry>

#include "calibration/board.h"
#include "core/calibration_file.h"
#include "core/image.h"

namespace photorig::calibration::testing {

// 8-bit grey view of `board` (board frame = z = 0 plane) from `camera` (cam_from_sample
// = cam_from_board), `ss`×`ss` supersampling, paper 0.85 / ink 0.05 plus Gaussian noise.
GreyImage RenderBoardView(const TagBoard& board, const core::CameraGeometry& camera, int ss = 3,
                          double noise_sigma = 0.01, unsigned seed = 1);

// A float image (1 channel) of mirror spheres lit by an LED at led_in_sample (mm): each
// reflected ray's brightness is exp(−θ²/2σ²), θ the angle between the ray and the LED.
struct SphereTruth {
  Eigen::Vector3d centre_in_sample;
  double radius_mm;
};
core::Image RenderSpheres(const core::CameraGeometry& camera, const std::vector<SphereTruth>& spheres,
                          const Eigen::Vector3d& led_in_sample, double lobe_sigma_deg = 0.5, int ss = 4);

// A look-at pose: camera at `eye` looking at `target`, `up` toward the image top.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up);

}  // namespace photorig::calibration::testing
