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

// Writes the maps (format "maps") or OpenLIME BRDF channels (format "brdf") into `dir`.
nlohmann::json WriteMaps(const std::filesystem::path& dir, const SurfaceMaps& maps);
nlohmann::json WriteBrdf(const std::filesystem::path& dir, const SurfaceMaps& maps);

}  // namespace photorig::fit::exporter
