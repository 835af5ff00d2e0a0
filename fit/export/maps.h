#pragma once
// Texture maps for DCC tools (Blender, Substance) and OpenLIME's BRDF layer
// (docs/formats.md "Maps export"):
//  maps: normal.png (16-bit, OpenGL convention: rgb = (n + 1) / 2, +X right, +Y up, +Z toward
//        the viewer; stated in the PNG's metadata) + normal.exr (float n), albedo, specular,
//        gloss (16-bit linear PNG + float EXR each).
//  brdf: kd.png, ks.png (8-bit sRGB), normals.png (8-bit, (n + 1) / 2), gloss.png (8-bit),
//        OpenLIME LayerBRDF's channels (its Ward lobe: kd / π, gloss → α by its alphaLimits).
// Per model: the lobe models' own normals, kd (+ per-pixel albedo terms), ks and exponent;
// lambert's albedo; the RTI bases (ptm*, hsh*) get normals and albedo by photometric stereo on
// their renderings over the export lights, specular 0.

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <vector>

#include "core/image.h"
#include "core/material.h"

namespace photorig::fit::exporter {

struct SurfaceMaps {
  core::Image normal;    // 3 channels, unit (0 off the mask)
  core::Image albedo;    // 3, linear diffuse reflectance (f = albedo · N·L)
  core::Image specular;  // 3, linear Blinn-Phong ks
  core::Image gloss;     // 1, in [0, 1]: OpenLIME's gloss of the lobe's roughness
  std::string method;    // "model" or "photometric stereo over N lights"
};

SurfaceMaps ExtractMaps(const core::Material& material, const std::vector<Eigen::Vector3f>& lights, int threads);

// Gloss of a Blinn-Phong exponent: α = sqrt(2 / (n + 2)), OpenLIME's mapping with alphaLimits
// [0.01, 0.5] (ShaderBRDF.js): gloss = (1 − α^(1/4) − g_min) / (g_max − g_min), clamped.
float GlossFromExponent(double n);

// OpenLIME LayerBRDF's own lobe fitted to the material, per pixel (format "brdf"): its shader
// shows f = (kd/π + ks W_α) N·L, W_α = exp(−tan²θ_h / α²) / (4π α² sqrt(N·L N·V)) (isotropic
// Ward, ShaderBRDF.js), kd and ks decoded from 8-bit sRGB maps, α from the 8-bit gloss map and
// N from the 8-bit normal map. For each pixel every 8th gloss code, then ±7 around the best, kd
// and ks by non-negative least squares against the material's linear rendering (clamped to
// [0, 1]) over the export lights; the best code wins. Replaces maps->albedo, specular and gloss
// with values WriteBrdf writes back unchanged (albedo = kd_map / π, specular = ks_map /
// (4π α²)). Returns the fit's figures (rms of the lobe against the rendering, linear).
nlohmann::json FitOpenLimeLobe(const core::Material& material, const std::vector<Eigen::Vector3f>& lights, int threads,
                               SurfaceMaps* maps);

// Writes the maps (format "maps") or OpenLIME BRDF channels (format "brdf") into `dir`.
nlohmann::json WriteMaps(const std::filesystem::path& dir, const SurfaceMaps& maps);
nlohmann::json WriteBrdf(const std::filesystem::path& dir, const SurfaceMaps& maps);

}  // namespace photorig::fit::exporter
