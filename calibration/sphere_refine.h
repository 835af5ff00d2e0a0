#pragma once
// Joint refinement of the mirror spheres' centres from all their reflections: with near LEDs
// seen by two or more spheres, each LED's rays must meet at one point. A sphere whose centre is
// off by δ (a hundredth of a millimetre, ~0.04 px of outline, is typical) turns every ray it
// reflects by about 2δ/radius; the two spheres' errors differ, and the triangulated depth of an
// LED at distance D moves by D²/baseline times that difference — 2 mm at 300 mm for 0.01 mm
// with the bundled rigs' two 25 mm spheres 116 mm apart. The disagreement is seen across the
// LEDs (each LED's rays span a different plane), so the centres are refined jointly with the
// LED positions: each LED position is the triangulation of its rays (TriangulateRays), and
// the spheres' offsets minimise the rays' angular misses, with a prior on their size.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "core/calibration_file.h"

namespace photorig::calibration {

// One highlight: LED `led` (an index 0..L-1) seen on sphere `sphere` (0..S-1) at `pixel`.
struct SphereHighlightObservation {
  int led = 0;
  int sphere = 0;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();
  double sigma_rad = 1e-3;  // angular 1σ of the reflected ray (ReflectionAngleSigma), > 0
  double weight = 1.0;      // the highlight's confidence, (0, 1]
};

struct SphereRefineOptions {
  // 1σ of the prior on each centre's offset from its starting point, mm, > 0 (how far the
  // outline and pose may be off): the common part of the offsets, which turns all rays alike
  // and so is not seen by the triangulation, stays near 0.
  double offset_prior_mm = 0.05;
  int iterations = 10;  // Gauss–Newton iterations, [1, 100]
  // Only LEDs with rays from at least two spheres count; refine only with at least this many
  // such LEDs (each gives one equation more than it takes unknowns), >= 3.
  int min_leds = 6;
  // Offsets larger than this (mm) are refused (the centres stay as they were), > 0.
  double max_offset_mm = 0.5;
  bool IsValid(std::string* why) const;
};

struct SphereRefineSummary {
  bool applied = false;
  std::string message = "not run";
  std::vector<Eigen::Vector3d> offsets_in_cam_mm;  // per sphere, added to the centres
  int leds = 0;                                    // LEDs used
  double rms_before_deg = 0;                       // rays against their LEDs' triangulations
  double rms_after_deg = 0;
  std::string BriefReport() const;
};

// Refines `centres_in_cam` (mm, camera frame; radii in `radii_mm`) in place from the
// highlights; `camera` maps them to the sample frame. Leaves the centres unchanged (applied =
// false, with the reason) when too few LEDs are seen twice or the result is implausible.
SphereRefineSummary RefineSphereCentres(const core::CameraGeometry& camera, const std::vector<double>& radii_mm,
                                        const std::vector<SphereHighlightObservation>& highlights,
                                        std::vector<Eigen::Vector3d>* centres_in_cam,
                                        const SphereRefineOptions& options = {});

}  // namespace photorig::calibration
