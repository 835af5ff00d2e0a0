#pragma once
// Per-LED RGB intensity and the flat field.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "calibration/board.h"
#include "core/calibration_file.h"
#include "core/image.h"
#include "core/lights.h"

namespace photorig::calibration {

struct IntensityOptions {
  // Samples outside (dark_limit, saturation) are not used (shadows, clipped highlights).
  double dark_limit = 0.002;
  double saturation = 0.98;
  bool IsValid(std::string* why) const;
};

// Per-LED RGB intensity (relative, mean over LEDs and channels = 1) from images of a uniform
// diffuse target — or of the sample itself, taking the robust median: the median over the
// masked pixels of value / (N·L) (× d² for near lights, d in mm from the pixel's point on
// the sample plane, mm). `points_mm` gives the sample-plane point of each masked pixel
// (same order as `pixels`); for directional lights it may be empty.
struct IntensityInput {
  std::vector<int> pixels;                 // indices y·width + x of the pixels used
  std::vector<Eigen::Vector3d> points_mm;  // per pixel, sample frame (near lights)
};
std::vector<Eigen::Vector3f> EstimateIntensities(const std::vector<const core::Image*>& images,
                                                 const core::LightSet& lights, const IntensityInput& input,
                                                 const IntensityOptions& options = {});

// The white paper of a board lying on the sample plane, as a diffuse reference for
// EstimateIntensities: pixels (on a grid of about `max_pixels` over the frame) whose centre and
// four footprint corners land on white paper inside the board's printed extent, at least
// `margin_mm` from the tags' black cells, from its edge and from the rectangle `hole_centre_mm`
// ± `hole_size_mm`/2 (the sample). Unlike the sample, paper has no specular lobe to lend
// to the intensities of the LEDs whose mirror direction falls on it.
IntensityInput BoardPaperPixels(const core::CameraGeometry& camera, const TagBoard& board,
                                const Eigen::Vector2d& hole_centre_mm, const Eigen::Vector2d& hole_size_mm,
                                int max_pixels = 20000, double margin_mm = 0.5);

struct FlatFieldOptions {
  // Even polynomial in the distance from the centre: 1 + a1 r² + a2 r⁴ + a3 r⁶ (r normalised
  // by the half diagonal), fitted by least squares to a white-target image.
  int terms = 3;  // [1, 3]
  bool IsValid(std::string* why) const;
};
struct FlatFieldSummary {
  bool usable = false;
  std::string message = "not run";
  core::Image flat;                  // 1 channel, max 1
  std::vector<double> coefficients;  // a1..a_terms
  double rms_residual = 0;           // relative to the fitted model
  std::string BriefReport() const;
};
// A smooth vignetting model fitted to a white-target capture (any channel count).
FlatFieldSummary FitFlatField(const core::Image& white, const FlatFieldOptions& options = {});

}  // namespace photorig::calibration
