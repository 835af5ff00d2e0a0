#pragma once
// RTIViewer's legacy files (docs/formats.md "Legacy RTI files"):
//  .ptm — PTM 1.2 (Malzbender & Gelb, "Polynomial Texture Map (.ptm) File Format", HP Labs
//         11/01): PTM_FORMAT_RGB (18 coefficients) or PTM_FORMAT_LRGB (6 + R, G, B), raw bytes,
//         rows bottom to top, a = (raw − bias) · scale per term in display units of 0..255.
//  .rti — HSH "universal RTI" (RTIViewer, Cultural Heritage Imaging / ISTI-CNR): text header
//         "#HSH1.2", 3, "W H 3", "terms 2 1", then float32 scale[terms], bias[terms], then per
//         pixel, rows top to bottom, terms bytes of R, of G, of B; a = (c / 255) · scale + bias.
// Both hold a display material (fit/export/display.h): coefficients of the sRGB value.

#include <filesystem>
#include <string>

#include "core/material.h"

namespace photorig::fit::exporter {

// Writes a display material of model ptm or ptm-lrgb (.ptm) / hsh2 or hsh3 (.rti), atomically.
// Returns the material as a reader will dequantise it.
core::Material WritePtm(const std::filesystem::path& path, const core::Material& display, double clip);
core::Material WriteRti(const std::filesystem::path& path, const core::Material& display, double clip);

// The quantised material a write would produce, without writing (for the loss search).
core::Material QuantizePtm(const core::Material& display, double clip, std::string* bytes);
core::Material QuantizeRti(const core::Material& display, double clip, std::string* bytes);

// Reads a .ptm (PTM_1.2 RGB/LRGB, raw) or an HSH .rti into a display material. InputError
// naming the file (and what was expected) for another format, a bad header or a short file.
core::Material ReadLegacyRti(const std::filesystem::path& path);

bool IsLegacyRtiPath(const std::filesystem::path& path);

}  // namespace photorig::fit::exporter
