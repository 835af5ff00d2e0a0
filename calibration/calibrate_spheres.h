#pragma once
// `photorig calibrate spheres FOLDER`: the lights of a DIY dome's folder of photographs (one
// LED per frame, no board, no capture.json) from the mirror spheres in view. The spheres are
// searched on a reduced decode of every frame (JPEG DCT scaling) and their outlines refined
// at full resolution; every LED's highlight is found on every sphere with a confidence, and a
// highlight that is missing, clipped by the rim, doubled or off the dome's rings of elevation
// is flagged by the frame's name. One sphere gives a direction per LED (orthographic, as
// ReLight); two or more give rays that the light-model test of the capture-set calibration
// (ChooseLightModel: reduced χ²) turns into directions or near-light positions — in mm with
// the spheres' diameter and a focal length (EXIF or options), in units of the sphere radius
// with a focal length only, in pixels of an orthographic view with neither; positions in any
// unit give every pixel its own light direction between the spheres. Writes
// calibration.json beside the images (core::OpenDataset then opens the folder with it), the
// sample mask (spheres and background left out), calibration.lp, ReLight's calibration.dome
// and an HTML report.

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "calibration/lights.h"
#include "calibration/sphere_refine.h"
#include "calibration/spheres.h"
#include "core/calibration_file.h"

namespace photorig::calibration {

struct CalibrateSpheresOptions {
  std::filesystem::path output;       // calibration.json; empty = <folder>/calibration.json
  std::vector<SphereCircle> spheres;  // given circles (full-resolution pixels); empty = search
  int max_spheres = 4;                // search: at most this many spheres, [1, 16]
  double sphere_diameter_mm = 0;      // the spheres' true diameter, mm; 0 = unknown
  double focal_mm = 0;                // lens focal length, mm; 0 = from EXIF
  double sensor_width_mm = 0;         // sensor width, mm; 0 = from EXIF (focal-plane resolution)
  // A light with no usable highlight on any sphere is interpolated from its neighbours in
  // capture order (the previous and next resolved lights) only when this is set; otherwise it
  // is left out of the calibration (flagged by name either way).
  bool fill_missing = false;
  // The search decodes every frame reduced (1, 2, 4 or 8) so that its long side is at most
  // this many pixels, [64, 8192].
  int search_max_side_px = 1000;
  // Highlights below this confidence — FindHighlight's without its uniqueness factor, which is
  // judged apart (doubled_uniqueness) — count as missing, [0, 1].
  double min_confidence = 0.2;
  // A highlight is "doubled" when the brightest pixel outside its spot reaches more than
  // 1 − this of its contrast: a second glint of comparable brightness (two LEDs lit, a reflection
  // off a second surface), [0, 1). A black glass sphere's faint back-surface reflection, dust and
  // scratches stay below (on simplertidome_marble_sphere they reach about half the contrast).
  double doubled_uniqueness = 0.2;
  // Highlights are searched inside this fraction of the radius, (0, 1] (overrides
  // highlight.inner_fraction): a sphere's outer rim mirrors the lit floor around it at grazing
  // angles — a bright band that is no LED (on simplertidome_marble_sphere it starts at ~0.87 R
  // and, searched to 0.97 R, made 30 of 40 highlights "doubled" or ambiguous). ReLight searches
  // inside 0.77 R.
  double highlight_inner_fraction = 0.86;
  // A highlight whose blob reaches within this many pixels of the search boundary is flagged
  // "clipped" (the boundary cuts the glint: its centre is biased inward), >= 0.
  double clipped_margin_px = 1.0;
  // A direction whose elevation lies further than this from every other light's is flagged
  // "off the expected ring" (DIY domes place their LEDs on rings of equal elevation), degrees, > 0.
  double ring_tolerance_deg = 3.0;
  double highlight_sigma_px = 0.15;  // 1σ of a highlight position for the light-model test, px, > 0
  // Mask: each sphere's disc grown by this fraction of its radius is left out, [0, 1].
  double mask_sphere_margin = 0.08;
  // Mask: a pixel is background when its brightest value over the lights stays below this
  // fraction of the frame's 99th percentile of those maxima, [0, 1) ...
  double mask_dark_fraction = 0.12;
  // ... or when it barely varies over the lights: (max − min) / max below this, [0, 1).
  double mask_min_variation = 0.15;
  bool write_mask = true;
  bool write_report = true;
  std::filesystem::path report_dir;  // empty = <output dir>/calibration-report
  bool refine_spheres = true;        // RefineSphereCentres with two or more spheres
  // A searched sphere whose rim the black-glass model explains better than a metal's
  // (FitRimModel) gets that model's limb radius instead of the steepest step's.
  bool glass_limb = true;
  int threads = 0;  // 0 = all cores
  HighlightOptions highlight;
  SphereRefineOptions sphere_refine;
  LightModelOptions light_model;
  bool IsValid(std::string* why) const;
};

// A highlight flagged for the user, by frame name.
struct HighlightFlag {
  int image = 0;
  std::string file;
  int sphere = 0;
  std::string kind;    // "missing", "clipped", "doubled", "off-ring", "dropped", "filled"
  std::string detail;  // what was measured
};

struct FoundSphere {
  SphereCircle circle;  // full-resolution pixels
  bool given = false;
  double outline_rms_px = 0;  // refined outline points about the circle
  int outline_points = 0;
  std::vector<Highlight> highlights;                // per image (full-resolution pixels)
  std::vector<bool> used;                           // per image: the highlight gave a measurement
  std::vector<Eigen::Vector3d> directions;          // per image: image-aligned, unit (zero when not found)
  std::optional<Eigen::Vector3d> centre_in_cam_mm;  // with a known geometry
};

struct CalibrateSpheresSummary {
  bool usable = false;
  std::string message = "not run";
  std::vector<std::string> images;  // frame names, in LED order
  int width = 0, height = 0;
  int search_factor = 1;
  std::vector<FoundSphere> spheres;
  std::vector<HighlightFlag> flags;
  double focal_px = 0;  // 0 = unknown
  std::string focal_source;
  LightModelChoice light_model;
  // The unit of the LED positions and sphere centres with two or more spheres: "mm" (diameter
  // and focal length known), "sphere radius" (focal length only) or "pixel" (orthographic, no
  // focal length); empty with one sphere.
  std::string position_unit;
  SphereRefineSummary sphere_refine;
  core::Calibration calibration;
  std::vector<int> lights;   // image index of each calibrated LED (calibration.leds order)
  double mask_fraction = 0;  // of the frame
  std::filesystem::path calibration_file, lp_file, dome_file, mask_file, report_html;
  std::vector<std::string> notes;
  std::string BriefReport() const;
};

// The frames of a DIY folder: image files sorted by name, leaving out ReLight's sphere crops
// (sphere_N.png), masks and photorig's outputs. InputError when the folder holds fewer than
// two, or frames of different sizes (naming the file and both sizes).
std::vector<std::filesystem::path> ListFolderFrames(const std::filesystem::path& folder, int* width = nullptr,
                                                    int* height = nullptr);

// InputError (naming the folder or file, and what was expected) for: no sphere found, a sphere
// reaching past the frame's edge, frames of different sizes, options out of range.
CalibrateSpheresSummary CalibrateSpheres(const std::filesystem::path& folder,
                                         const CalibrateSpheresOptions& options = {});

}  // namespace photorig::calibration
