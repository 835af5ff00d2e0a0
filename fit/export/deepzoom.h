#pragma once
// Deep Zoom pyramids of the web planes, by libvips' dzsave (docs/formats.md "Web export"):
// plane_N.dzi + plane_N_files/ beside each plane_N.jpg, JPEG tiles of 256 px, overlap 0, at
// the planes' quality — OpenLIME's `layout: "deepzoom"` reads them.

#include <cstddef>
#include <filesystem>
#include <nlohmann/json.hpp>

namespace photorig::fit::exporter {

nlohmann::json WriteDeepZoom(const std::filesystem::path& dir, std::size_t planes, int quality);

}  // namespace photorig::fit::exporter
