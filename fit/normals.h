#pragma once
// Per-pixel normals for the fit: flat (0,0,1), robust (trimmed) Lambertian photometric
// stereo, a given normal map, or "auto", which runs photometric stereo and keeps it only
// when the data says the object is curved (see NormalsOptions::auto_*), with the reason.

#include <filesystem>
#include <string>
#include <vector>

#include "fit/inputs.h"

namespace photorig::fit {

struct NormalsOptions {
  enum class Mode { kFlat, kPs, kAuto, kFile };  // NormalsModeName() gives the report's names
  Mode mode = Mode::kAuto;
  std::filesystem::path file;  // kFile: a normal map (8/16-bit: n = 2·rgb − 1; float: as stored)
  // Photometric stereo trims, per pixel, this fraction of its valid samples from the dark end
  // (attached/cast shadows) and from the bright end (highlights). Each in [0, 0.45].
  double trim_dark = 0.25;
  double trim_bright = 0.25;
  // auto: photometric stereo is kept when its mean angle from (0,0,1) over the mask is at
  // least auto_min_spread_deg AND it lowers the trimmed Lambertian residual by at least
  // auto_min_gain (fraction) against flat normals.
  double auto_min_spread_deg = 8.0;
  double auto_min_gain = 0.3;
  int threads = 0;

  bool IsValid(std::string* why) const;
};

// "flat", "ps", "auto" or "file", as --normals and the report spell them.
const char* NormalsModeName(NormalsOptions::Mode mode);

struct NormalsSummary {
  bool run = false;
  std::string mode;            // what was used: "flat", "ps" or "file"
  std::string reason;          // why (auto's evidence, or "requested")
  double mean_spread_deg = 0;  // mean angle of the PS normals from (0,0,1), when computed
  double flat_residual = 0;    // trimmed Lambertian relative residual, flat normals
  double ps_residual = 0;      // same with the PS normals
  int64_t failed_pixels = 0;   // PS could not solve (fewer than 3 samples): (0,0,1)
  double seconds = 0;

  std::string BriefReport() const;
};

// Fills inputs->normals (and flat_normals) from the samples of `lights`.
NormalsSummary EstimateNormals(const NormalsOptions& options, const std::vector<int>& lights, FitInputs* inputs);

// Reads a normal-map image of the inputs' size into 3 floats a pixel (unit; (0,0,1) where the
// file holds a zero vector). InputError on a size mismatch.
std::vector<float> ReadNormalMap(const std::filesystem::path& file, int width, int height);

}  // namespace photorig::fit
