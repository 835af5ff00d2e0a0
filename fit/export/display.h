#pragma once
// The display-domain side of every export (web, ptm, rti): relight/OpenLIME and RTIViewer show
// the sum Σ a_j b_j(L) of a pixel's coefficients directly as an sRGB-encoded value in [0, 1]
// (relight fits its coefficients to the JPEG codes). A photorig material is linear radiance, so
// an export first projects the material's sRGB-encoded rendering, over a set of lights, onto the
// target basis (PTM, PTM-LRGB or HSH; least squares per pixel): the result is a "display
// material", an ordinary photorig material of model ptm / ptm-lrgb / hsh2 / hsh3 whose params
// say "encoding": "srgb" (fit::Reconstructor decodes it). The writers then only quantise it.
//
// Fidelity is measured everywhere the same way: linear RGB renderings, both clamped to [0, 1]
// (a display shows nothing else), over the lights, PSNR with peak 1.

#include <Eigen/Core>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/material.h"
#include "fit/models.h"

namespace photorig::fit::exporter {

// The lights an export is judged on: the material's own (provenance "lights", written by
// photorig fit), else DefaultLights(). *source says which ("material" or "default").
std::vector<Eigen::Vector3f> ExportLights(const core::Material& material, std::string* source);
// A dome of 49 lights: 8 azimuths at elevations 15°, 30°, 45°, 60°, 75°, 8 at 85°... (+ zenith).
std::vector<Eigen::Vector3f> DefaultLights();

// True when the material already is a display material of `kind` (same model, encoding srgb).
bool IsDisplayMaterial(const core::Material& material);

struct ProjectionStats {
  std::string target;  // "ptm", "ptm-lrgb", "hsh2", "hsh3"
  int lights = 0;      // used (above the horizon)
  int64_t pixels = 0;  // masked pixels projected
  double seconds = 0;
};

// Projects `material` (any model) onto `target` (ptm, ptm-lrgb, hsh2 or hsh3) in the display
// domain over `lights`. Off the mask every coefficient is 0. The result keeps mask and normals.
// With srgb = false the projection is of the linear rendering (params "encoding": "linear"):
// how a display material is handed to code that knows linear bases only (the GL viewer).
core::Material ProjectToDisplay(const core::Material& material, ModelKind target,
                                const std::vector<Eigen::Vector3f>& lights, int threads, ProjectionStats* stats,
                                bool srgb = true);

struct Fidelity {
  double mse = 0;         // mean over samples and channels, linear, both clamped to [0, 1]
  double psnr_db = 0;     // 10 log10(1 / mse), capped at 99
  double rmse_srgb8 = 0;  // RMSE of the sRGB-encoded 8-bit values
  double max_abs_srgb8 = 0;
  double mean_abs_srgb8 = 0;  // mean |difference| of the sRGB-encoded values, in 8-bit codes
  double p99_srgb8 = 0;       // its 99th percentile over samples × channels (0.1-code bins)
  int64_t samples = 0;        // pixel × light pairs
  nlohmann::json ToJson() const;
};

// Compares two materials' renderings pixel by pixel (same size; `reference`'s mask and view)
// over `lights`, on at most `max_pixels` masked pixels (every N-th; 0 = all).
Fidelity CompareRenderings(const core::Material& reference, const core::Material& test,
                           const std::vector<Eigen::Vector3f>& lights, int64_t max_pixels, int threads);

// The loss of an export against the data, estimated from the float material's own error:
// loss_db = 10 log10(1 + mse_export_vs_float / mse_float_vs_data). Negative inputs: 0.
double LossDb(double mse_export_vs_float, double mse_float_vs_data);

// The float material's MSE against its data (linear, peak 1) from the fit report beside it
// (MATERIAL.report.json, metrics.fit.psnr_db; for a display-valued fit its clamped 8-bit error,
// (rmse / 255)^2: rmse_code8 for a fit of 8-bit codes, rmse_srgb8 for a --working-space display
// fit of a linear set), or < 0 when there is none.
double FitMseFromReport(const core::Material& material);

// JSON of lights as [[x, y, z], ...] (4 decimals), and back (InputError naming `source`).
nlohmann::json LightsToJson(const std::vector<Eigen::Vector3f>& lights);

}  // namespace photorig::fit::exporter
