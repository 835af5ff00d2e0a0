#pragma once
// photorig export: a fitted material → where its users view and share it (docs/formats.md
// "Exports"): web (relight / OpenLIME), brdf (OpenLIME's BRDF layer), ptm and rti (RTIViewer),
// maps (normal, albedo, specular, gloss for DCC tools). Every lossy export reports its loss
// (fit/export/display.h) and is written under a temporary name and renamed into place.

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "core/material.h"

namespace photorig::fit::exporter {

enum class ExportFormat { kWeb, kBrdf, kPtm, kRti, kMaps };
std::optional<ExportFormat> ParseExportFormat(const std::string& name);
const char* ExportFormatName(ExportFormat format);

struct ExportOptions {
  ExportFormat format = ExportFormat::kWeb;
  std::filesystem::path output;
  bool force = false;      // replace an existing output
  bool reproject = false;  // allow projecting a model the format cannot carry onto its basis
  // Target basis for web/ptm/rti: "auto" (the model's own; with --reproject the web type of
  // least projection error), "ptm", "lptm" (PTM-LRGB), "hsh".
  std::string type = "auto";
  // JPEG quality of web planes (1..100); 0 = the lowest of 70, 80, 85, 90, 95, 98, 100 whose
  // loss is at most max_loss_db.
  int quality = 0;
  double max_loss_db = 0.5;
  // Quantile of each plane's values clipped by its scale/bias (0 = full range).
  double clip = 0.0;
  std::string tiles = "none";  // web: "none" or "deepzoom" (libvips dzsave pyramids)
  // Optional data set to measure the loss against (PSNR of float and export vs the images).
  std::filesystem::path dataset;
  // web/ptm/rti: also write the float display material (the projection, before the 8-bit
  // quantisation) to this .exr, to tell the planes' share of a difference from the projection's.
  std::filesystem::path projection_output;
  int threads = 0;
  // Pixels scored for the reported fidelity (every N-th masked pixel; 0 = all).
  int64_t fidelity_pixels = int64_t(1) << 18;

  bool IsValid(std::string* why) const;
};

// Runs one export; returns the report ("photorig.export-report/1", docs/formats.md). InputError
// for a format the model cannot be written to without reproject, an existing output without
// force, a bad option.
nlohmann::json Export(const core::Material& material, const ExportOptions& options);

// Any material photorig reads: a material .exr, a web folder or its info.json (photorig's or
// relight's: ptm, lptm/lrgb, hsh), a .ptm or an HSH .rti.
core::Material OpenAnyMaterial(const std::filesystem::path& path);

// The material EXR with R, G, B preview channels: the material rendered under
// PreviewLight(), clamped to [0, 1] (readers ignore R, G, B; core/material.h).
Eigen::Vector3f PreviewLight();
void WriteMaterialWithPreview(const std::filesystem::path& path, const core::Material& material);
// The same, with the header's params and provenance given (fit::RecordEncoding's).
void WriteMaterialWithPreview(const std::filesystem::path& path, const core::Material& material,
                              const nlohmann::json& params, const nlohmann::json& provenance);
// The preview hook for core::MaterialWriterOptions (streamed writes): renders rows of a band.
std::function<void(int y0, int rows, const float* data, float* rgb)> PreviewFunction(
    const std::string& model, const nlohmann::json& params, const std::vector<std::string>& channels, int width,
    int height);

}  // namespace photorig::fit::exporter
