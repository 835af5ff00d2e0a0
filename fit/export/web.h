#pragma once
// relight's web format, the one OpenLIME's LayerRTI opens (docs/formats.md "Web export"):
// a folder with info.json and plane_0.jpg … plane_{J-1}.jpg, J = ceil(nplanes / 3), each JPEG
// holding three coefficient planes in its R, G, B channels, every plane p dequantised as
// (c / 255 − bias[p]) · scale[p]. Types written and read: ptm (colorspace rgb, 18 planes;
// lrgb, 9 planes) and hsh (rgb, 12 or 27 planes). photorig adds mask.png (read back when
// present) and a "photorig" object to info.json; relight and OpenLIME ignore both.

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/material.h"
#include "fit/export/quantize.h"
#include "fit/models.h"

namespace photorig::fit::exporter {

// A display material (fit/export/display.h) quantised into web planes.
struct WebPlanes {
  ModelKind kind = ModelKind::kPtm;  // ptm, ptm-lrgb, hsh2, hsh3
  int width = 0, height = 0;
  int quality = 95;
  std::vector<QuantGroup> planes;           // nplanes, in relight's plane order
  std::vector<std::vector<uint8_t>> jpegs;  // encoded plane_i.jpg
  std::vector<std::vector<uint8_t>> rgb;    // the same, decoded (what a client sees)
  std::vector<uint8_t> mask;                // width × height, 1 = sample

  int nplanes() const { return static_cast<int>(planes.size()); }
  std::string type() const;        // "ptm" | "hsh"
  std::string colorspace() const;  // "rgb" | "lrgb"
};

// relight's plane order for a type: the material channel of plane p (e.g. PTM term j of
// relight's basis (1, x, y, x², xy, y²) is our ptm6 term {5, 3, 4, 0, 2, 1}[j]).
std::vector<std::string> WebPlaneChannels(ModelKind kind);

// Quantises a display material (`clip`: ChooseRange's quantile) and JPEG-encodes at `quality`.
WebPlanes QuantizeWeb(const core::Material& display, int quality, double clip);

// The display material a client renders from the planes (decoded JPEGs, dequantised).
core::Material DequantizeWeb(const WebPlanes& planes);

// info.json (relight's keys + "photorig": `extra`).
nlohmann::json WebInfo(const WebPlanes& planes, const nlohmann::json& lights_flat, const nlohmann::json& extra);

// Writes info.json, plane_N.jpg and mask.png into `dir` (which exists).
void WriteWebFiles(const std::filesystem::path& dir, const WebPlanes& planes, const nlohmann::json& info);

// Reads a web folder (or its info.json): relight's own output (type ptm with colorspace rgb or
// lrgb — relight-cli's "lptm" —, hsh) or photorig's. InputError naming the file and key for a
// missing or truncated info.json, an unsupported type, a missing, truncated or wrongly sized
// plane.
core::Material ReadWeb(const std::filesystem::path& path);

// True when `path` is a folder holding info.json, or an info.json.
bool IsWebPath(const std::filesystem::path& path);

}  // namespace photorig::fit::exporter
