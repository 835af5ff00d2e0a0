#pragma once
// Camera intrinsics from several views of a planar target (OpenCV's calibrateCamera), with
// per-view reprojection errors, rejection of bad views and a distortion model chosen on
// held-out views.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "calibration/board.h"
#include "calibration/tags.h"
#include "core/calibration_file.h"

namespace photorig::calibration {

// 2D–3D correspondences of one view of a planar target (object z = 0, mm).
struct ViewObservations {
  std::string name;                        // image file or label, for reports
  std::vector<Eigen::Vector2d> image_px;   // pixels
  std::vector<Eigen::Vector3d> object_mm;  // board frame
  int size() const { return static_cast<int>(image_px.size()); }
};

// Correspondences of the detected tags that belong to `board` (unknown ids are ignored).
ViewObservations BoardObservations(const std::vector<TagDetection>& detections, const TagBoard& board,
                                   const std::string& name = "");

struct ChessboardOptions {
  Chessboard board;
  // Sub-pixel refinement window half-size, pixels, [1, 30].
  int subpixel_window = 11;
  // Use OpenCV's adaptive threshold + normalisation (robust to uneven light).
  bool adaptive_threshold = true;
  bool IsValid(std::string* why) const;
};
// Finds the inner corners (sub-pixel) of a chessboard; nullopt when not all are found.
std::optional<ViewObservations> DetectChessboard(const GreyImage& grey, const ChessboardOptions& options,
                                                 const std::string& name = "");

struct IntrinsicsOptions {
  // Distortion models to compare, simplest first: "none" (0 coeffs), "radial2" (k1 k2),
  // "radial3" (k1 k2 0 0 k3), "brown5" (k1 k2 p1 p2 k3), "rational8" (k1..k6 + p1 p2).
  std::vector<std::string> models = {"none", "radial2", "radial3", "brown5"};
  // Force one model (skips the comparison) when not empty.
  std::string force_model;
  // fx = fy (square pixels).
  bool fix_aspect_ratio = false;
  // Views whose RMS reprojection error exceeds max(reject_factor × median, reject_min_px)
  // are dropped (one at a time, worst first, recalibrating each time).
  double reject_factor = 3.0;  // > 1
  double reject_min_px = 2.0;  // > 0 (a view must be clearly broken, not merely noisier)
  // Views needed after rejection, ≥ 1 (one view works only with an initial guess).
  int min_views = 3;
  // Points per view, ≥ 4.
  int min_points_per_view = 8;
  // A more complex model is chosen only when it lowers the held-out RMS by this fraction
  // and the paired per-point improvement of the held-out squared errors is significant:
  // t = mean / standard error ≥ min_t_statistic (2 ≈ 98% one-sided).
  double min_improvement = 0.01;  // [0, 1)
  double min_t_statistic = 2.0;   // ≥ 0
  // Optional initial guess (e.g. the rig description's); used as a starting point and, with
  // fewer than three views, to keep the principal point fixed.
  std::optional<core::CameraIntrinsics> guess;

  bool IsValid(std::string* why) const;
};

struct ModelScore {
  std::string model;
  double train_rms_px = 0;    // on all kept views
  double holdout_rms_px = 0;  // k-fold over views: each view predicted by the others
  double t_vs_simpler = 0;    // paired t of the held-out improvement over the model before it
};

struct IntrinsicsSummary {
  bool usable = false;
  std::string message = "not run";
  core::CameraIntrinsics intrinsics;
  double rms_px = 0;                    // overall RMS reprojection error, kept views
  std::vector<std::string> view_names;  // all views given
  std::vector<double> view_rms_px;      // per view (rejected views: against the final model)
  std::vector<bool> view_kept;
  std::vector<Eigen::Isometry3d> cam_from_board;  // per view (identity when rejected)
  std::vector<ModelScore> scores;
  std::string model_reason;  // why this distortion model

  std::string BriefReport() const;
};

IntrinsicsSummary CalibrateIntrinsics(const std::vector<ViewObservations>& views, int width, int height,
                                      const IntrinsicsOptions& options = {});

// Number of distortion coefficients of a model name, or -1 when unknown.
int DistortionCoefficientCount(const std::string& model);

}  // namespace photorig::calibration
