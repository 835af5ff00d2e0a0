#pragma once
// `photorig calibrate CAPTURE_DIR`: everything from one capture set — the board frame gives
// the pose (and, with extra board images, the intrinsics), the mirror spheres in the light
// frames give a ray per LED and sphere, the rays give directions or near-light positions
// (the model the data requires), the sample gives per-LED intensities, a "white" frame
// gives the flat field. Writes calibration.json beside capture.json (or at `output`), an
// optional .lp, and the report.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "calibration/board.h"
#include "calibration/intrinsics.h"
#include "calibration/lights.h"
#include "calibration/pose.h"
#include "calibration/sphere_refine.h"
#include "calibration/spheres.h"
#include "calibration/tags.h"
#include "core/calibration_file.h"

namespace photorig::calibration {

struct CalibrateCaptureOptions {
  std::filesystem::path output;  // calibration.json path; empty = beside capture.json
  // Progress over the stages on stderr (core/progress.h: a bar on a terminal, lines in a pipe).
  bool progress = false;
  std::filesystem::path board_file;                      // board definition; empty = the rig's board
  std::vector<std::filesystem::path> intrinsics_images;  // extra board views for the intrinsics
  // Other capture sets whose "board_view" frames (hand-held board views) join the
  // intrinsics views — e.g. an intrinsics session captured once per lens. The capture set's
  // own "board_view" frames are always used.
  std::vector<std::filesystem::path> intrinsics_captures;
  std::optional<core::CameraIntrinsics> intrinsics;  // given intrinsics (skips estimation)
  std::filesystem::path lp_output;                   // also write an .lp (image-aligned frame); empty = no
  std::filesystem::path report_dir;                  // empty = <output dir>/calibration-report
  bool write_report = true;
  // The light model, forced instead of chosen by the reduced-χ² test; empty = chosen.
  std::optional<core::LightModel> force_light_model;
  // Diffuse reference for the per-LED intensities: kBoard (the board's white paper around
  // the sample), kSample (the sample's robust median, which lends part of a glossy sample's
  // lobe to the LEDs whose mirror direction falls on it) or kAuto (the board when at least
  // 500 paper pixels are in view, else the sample). Names: auto, board, sample.
  enum class IntensityReference { kAuto, kBoard, kSample };
  IntensityReference intensity_reference = IntensityReference::kAuto;
  double highlight_sigma_px = 0.1;  // assumed 1σ of a highlight position, pixels, > 0
  double min_confidence = 0.2;      // highlights below this are not used, [0, 1]
  TagDetectorOptions tags;
  IntrinsicsOptions intrinsics_options;
  PoseOptions pose;
  HighlightOptions highlight;
  // Each sphere's centre direction from its outline in the board frame (the pose gives only
  // its distance): a tenth of a pixel of pose error at the sphere moves the normals, and so
  // the reflected rays, by far more than the highlight's own error. false = the pose only.
  bool sphere_outline = true;
  SphereOutlineOptions outline;
  // The spheres' centres refined jointly with the LED positions from all reflections, when
  // two or more spheres see enough LEDs (calibration/sphere_refine.h): on the simulated rig
  // with LEDs at 300 mm the positions' median error falls from 0.6–2.2 mm to 0.6–0.9 mm
  // (four seeds). false = the outline's (or the pose's) centres as they are.
  bool refine_spheres = true;
  SphereRefineOptions sphere_refine;
  LightModelOptions light_model;

  bool IsValid(std::string* why) const;
};

struct CalibrateCaptureSummary {
  bool usable = false;
  std::string message = "not run";
  std::filesystem::path calibration_file;
  core::Calibration calibration;
  IntrinsicsSummary intrinsics;
  PoseSummary pose;
  LightModelChoice light_model;
  SphereRefineSummary sphere_refine;  // not run unless refine_spheres and two or more spheres
  int tags_found = 0;                 // on the board frame (the sample plane)
  int board_views = 0;                // intrinsics views given (board_view frames, images, the board frame)
  int highlights_used = 0;
  int highlights_missing = 0;
  std::vector<std::string> notes;

  std::string BriefReport() const;
};

// InputError for a malformed capture set or options; the calibration is written only when
// the pose was found.
CalibrateCaptureSummary CalibrateCapture(const std::filesystem::path& capture_dir,
                                         const CalibrateCaptureOptions& options = {});

}  // namespace photorig::calibration
