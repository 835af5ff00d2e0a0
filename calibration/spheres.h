#pragma once
// Mirror spheres: find the sphere's circle in the image, find the LED's highlight on it
// (sub-pixel, adaptive threshold, robust to saturated blobs, grazing and missing highlights,
// with a confidence), and reflect the view ray to a light direction — orthographic (when
// the camera is unknown) or with the perspective-correct sphere geometry.

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

#include "core/calibration_file.h"
#include "core/image.h"

namespace photorig::calibration {

// The sphere's outline in the image (pixels; pixel centres at integers).
struct SphereCircle {
  Eigen::Vector2d centre_px = Eigen::Vector2d::Zero();
  double radius_px = 0;
};

// Least-squares circle through the boundary of a mask (non-zero = sphere), sub-pixel:
// boundary points are where the mask crosses 0.5 between neighbours. nullopt when the
// mask has fewer than 10 boundary points.
std::optional<SphereCircle> CircleFromMask(const core::ImageView<const float>& mask);

// Least-squares circle through points (algebraic fit, then Gauss–Newton on the geometric
// distance); nullopt for fewer than 5 points or a degenerate set.
std::optional<SphereCircle> FitCircleToPoints(const std::vector<Eigen::Vector2d>& points);

struct FindSphereOptions {
  // Radius range searched, pixels; 0 = from the image size (1/20 to 1/2 of the short side).
  double min_radius_px = 0;
  double max_radius_px = 0;
  // Outline polarity: +1 the sphere is darker than its surround (a black or chrome sphere on
  // a lit target), −1 brighter, 0 either (the strongest edge).
  int polarity = 0;
  bool IsValid(std::string* why) const;
};
// Finds the most prominent circle (Hough on the gradient, then a sub-pixel edge fit) in an
// image where the sphere stands out from its background — e.g. the per-pixel maximum over
// the light images. nullopt when none is found.
std::optional<SphereCircle> FindSphere(const core::Image& image, const FindSphereOptions& options = {});

// The image of a sphere of `radius_mm` centred at `centre_in_cam` (mm, camera frame): the
// outline is a cone's section; returned as its best-fitting circle.
SphereCircle ProjectSphere(const core::CameraIntrinsics& intrinsics, const Eigen::Vector3d& centre_in_cam,
                           double radius_mm);
// Inverse: the sphere's centre (camera frame, mm) from its outline circle and true radius,
// exact for a perspective camera (the outline rays form a cone around the centre's ray).
Eigen::Vector3d SphereCentreFromCircle(const core::CameraIntrinsics& intrinsics, const SphereCircle& circle,
                                       double radius_mm);

struct SphereOutlineOptions {
  // Edges are searched along rays from the predicted centre, within ± this fraction of the
  // predicted radius, (0, 0.5].
  double search_fraction = 0.15;
  int rays = 360;              // [16, 4096]
  double blur_sigma_px = 1.0;  // pre-smoothing of the luminance, [0, 5]
  // Accepted only when at least this fraction of the rays gave a kept edge point, (0, 1],
  // and the kept points lie within this RMS of the fitted cone, pixels, > 0 (no sphere in
  // view, or a cluttered surround, fails these).
  double min_kept_fraction = 0.6;
  double max_rms_px = 0.3;
  bool IsValid(std::string* why) const;
};

struct SphereOutline {
  bool ok = false;
  std::string note;                                        // why not ok
  std::vector<Eigen::Vector2d> edge_px;                    // sub-pixel outline points kept
  int rejected = 0;                                        // edge points dropped as outliers
  Eigen::Vector3d axis_in_cam = Eigen::Vector3d::UnitZ();  // unit: toward the sphere's centre
  double sin_half_angle = 0;                               // radius / distance of the centre
  double rms_px = 0;                                       // outline points about the fitted cone, ≈ pixels
};

// The sphere's outline measured near a predicted circle (strongest radial luminance step
// along each ray, sub-pixel; outliers — a highlight or a shadow at the rim — dropped by a
// median-absolute-deviation rule) and the cone of the outline rays fitted to it: exact for
// a perspective camera with distortion, so axis_in_cam is the direction of the sphere's
// centre (its depth is radius / sin_half_angle). ok = false (with a note) when the outline is
// not clean: see min_kept_fraction and max_rms_px.
SphereOutline MeasureSphereOutline(const core::Image& image, const core::CameraIntrinsics& intrinsics,
                                   const SphereCircle& predicted, const SphereOutlineOptions& options = {});

// The limb of a sphere whose rim mirrors the plane it rests on, from the rim of the frames'
// mean (linear luminance, one channel) by a forward model: inside the limb each pixel at ρ = r/R
// is the reflectance × the plane where its mirrored ray meets it (orthographic view, the sphere
// resting on the plane: that point lies on the same ray from the centre, read from the image
// itself, up to 1.2 R), outside it the plane's level; blurred by a Gaussian of σ. Two
// reflectances: black glass (unpolarised Fresnel, n 1.5: 4 % face on, → 1 at grazing, so the
// rim brightens toward the limb and the plane's step there vanishes) and metal (constant k,
// fitted). The centre is kept; the radius and σ are searched, 0.125 px steps, from −3 to +6 px
// of `circle`'s. A blurred glass rim's steepest step lies inside the limb by a fraction of σ
// (synthetic: 0.5 px at σ 1 px, 1.0 px at σ 3 px; the simplertidome marble: 1.5 px at σ 3.6 px;
// docs/calibration.md "The limb of a black glass sphere"); a metal's does not.
struct RimFit {
  bool ok = false;     // both models were fitted: r >= 25 px, the sphere darker than the plane around it
  std::string note;    // why not ok
  bool glass = false;  // the glass model leaves the smaller residual
  double glass_radius_px = 0, glass_sigma_px = 0, glass_rms = 0;  // rms: fraction of the plane's level
  double metal_radius_px = 0, metal_sigma_px = 0, metal_rms = 0, metal_k = 0;
};
RimFit FitRimModel(const core::Image& mean_lum, const SphereCircle& circle);

struct HighlightOptions {
  // Search inside radius × inner_fraction (the rim reflects grazing light badly), (0, 1].
  double inner_fraction = 0.97;
  // Blob: pixels above background + threshold_fraction × (peak − background), (0, 1).
  double threshold_fraction = 0.5;
  // No highlight when peak − background < max(min_contrast, noise_sigmas × noise); values
  // are the image's (normalised 0..1 for files).
  double min_contrast = 0.05;
  double noise_sigmas = 8.0;
  // Samples at or above this are saturated (their blob's centroid is taken unweighted).
  double saturation = 0.98;
  // Gaussian pre-smoothing for peak finding, σ in pixels, [0, 10].
  double smooth_sigma_px = 1.0;
  // The sub-pixel position: 0 = the thresholded blob's centroid weighted by (value −
  // threshold) (the default: on the simulated rig as good as the variants below, and closest
  // to ReLight on simplertidome_marble_sphere, 0.30 px against 0.44 / 0.60 px); > 0 = the
  // centroid of (value − background) over the blob grown by this many pixels, [0, 10].
  int centroid_grow_px = 0;
  // A clipped spot's centre is the centre of the circle fitted to its outline at half its
  // maximum (sub-pixel crossings between neighbours): its flat top carries no position, its
  // edge does. Used when at least this many pixels lie within 10% of the spot's maximum
  // (saturated, or flattened by the camera's encoding); 0 = never (the default). Only with
  // centroid_grow_px > 0.
  int outline_min_saturated_px = 0;
  // A saturated spot's centre by a least-squares fit of its image model: background + A × a
  // Gaussian PSF (centre, A, σ free) integrated over each pixel, the saturated pixels (at or
  // above `saturation`) counted only where the model falls below them (the sensor clipped
  // them: their true value is at least what is seen). The spot's edge pixels then place it to
  // a few hundredths of a pixel, where a centroid of clipped values moves in steps as pixels
  // cross the threshold (simulated rig, LEDs at 300 mm: 0.015 px median against 0.12 px for
  // the centroid, 0.04 px with centroid_grow_px 2). Used when at least this many pixels of the
  // spot are saturated; 0 = never. Overrides the outline circle.
  int spot_fit_min_clipped_px = 3;
  bool IsValid(std::string* why) const;
};

struct Highlight {
  bool found = false;
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // sub-pixel centroid
  double confidence = 0;                            // 0..1: contrast, compactness, distance from the rim, uniqueness
  double peak = 0;                                  // brightest (smoothed) value
  double background = 0;                            // median inside the sphere
  int area_px = 0;                                  // blob pixels
  int saturated_px = 0;
  double rim_fraction = 0;   // distance from the centre / radius
  double uniqueness = 0;     // 1 − (brightest pixel outside the blob − background) / contrast, 0..1
  std::string note;          // why not found, or what lowered the confidence
  bool spot_fitted = false;  // the centre is the clipped-spot model fit's (spot_fit_min_clipped_px)
  double spot_sigma_px = 0;  // the fitted PSF σ, pixels (when spot_fitted)
};

Highlight FindHighlight(const core::Image& image, const SphereCircle& circle, const HighlightOptions& options = {});

// Orthographic mirror reflection: the light direction in the image-aligned frame (x right,
// y up, z toward the camera) for a highlight at `pixel` on `circle`. nullopt outside it.
std::optional<Eigen::Vector3d> ReflectOrthographic(const SphereCircle& circle, const Eigen::Vector2d& pixel);

struct SphereReflection {
  Eigen::Vector3d point_in_cam = Eigen::Vector3d::Zero();  // surface point of the highlight, mm
  Eigen::Vector3d normal_in_cam = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d light_dir_in_cam = Eigen::Vector3d::UnitZ();  // unit, from the point toward the LED
};
// Perspective-correct: the view ray through `pixel` meets the sphere (centre, radius, camera
// frame, mm); the light direction is the mirror reflection of V = −ray about the normal.
// nullopt when the ray misses the sphere.
std::optional<SphereReflection> ReflectPerspective(const core::CameraIntrinsics& intrinsics,
                                                   const Eigen::Vector3d& centre_in_cam, double radius_mm,
                                                   const Eigen::Vector2d& pixel);

// Angular 1σ of a reflected direction (radians) for a highlight position 1σ of `pixel_sigma`,
// at `rim_fraction` of an image radius of `radius_px` (d(2·asin ρ)/dρ · σ/r).
double ReflectionAngleSigma(double radius_px, double rim_fraction, double pixel_sigma);

}  // namespace photorig::calibration
