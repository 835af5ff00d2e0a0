#pragma once
// The camera's pose over the sample from one view of a board lying on the sample plane
// (board frame = sample frame): PnP (IPPE for planes), then Levenberg–Marquardt refinement;
// and from it the view direction V per pixel in the sample frame.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include "calibration/intrinsics.h"
#include "core/calibration_file.h"
#include "core/image.h"

namespace photorig::calibration {

struct PoseOptions {
  // Points whose reprojection error exceeds this after a first solve are dropped and the
  // pose solved again (a mis-detected corner), pixels, > 0.
  double outlier_px = 3.0;
  // Points needed, ≥ 4.
  int min_points = 4;
  bool IsValid(std::string* why) const;
};

struct PoseSummary {
  bool usable = false;
  std::string message = "not run";
  Eigen::Isometry3d cam_from_sample = Eigen::Isometry3d::Identity();
  double rms_px = 0;
  int points_used = 0;
  int points_rejected = 0;
  // 1σ of the rotation (degrees) and translation (mm) from the Gauss–Newton covariance
  // scaled by the residual variance.
  double rotation_sigma_deg = 0;
  double translation_sigma_mm = 0;
  std::vector<double> residual_px;  // per point given (after the final solve)

  std::string BriefReport() const;
};

PoseSummary EstimatePose(const ViewObservations& view, const core::CameraIntrinsics& intrinsics,
                         const PoseOptions& options = {});

// V (surface → camera, unit, sample frame) for every pixel: a 3-channel float image of
// intrinsics.width × intrinsics.height.
core::Image ViewDirectionMap(const core::CameraGeometry& camera);

// The sample rectangle (centre and size in mm on the plane z = 0 of the sample frame) as the
// camera sees it: a 1-channel image of intrinsics.width × intrinsics.height, 1 where the
// pixel's whole footprint (its four corners, pixel centres at integers) lies inside the
// rectangle, 0 elsewhere — so no pixel mixes the sample with the board around it.
core::Image SampleMask(const core::CameraGeometry& camera, const Eigen::Vector2d& centre_mm,
                       const Eigen::Vector2d& size_mm);

// Angle between two rotations, degrees.
double RotationAngleDeg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

}  // namespace photorig::calibration
