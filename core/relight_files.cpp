#include "core/relight_files.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"

namespace photorig::core {
namespace {

Eigen::Vector3d XyzObject(const JsonReader& r, bool unit) {
  if (!r.json().is_object()) r.Fail("an object {\"x\": .., \"y\": .., \"z\": ..}");
  const Eigen::Vector3d v(r.At("x").Number(), r.At("y").Number(), r.At("z").Number());
  if (unit) {
    if (!(v.norm() > 1e-9)) r.Fail("a non-zero direction");
    return v.normalized();
  }
  return v;
}

nlohmann::json XyzJson(const Eigen::Vector3d& v) { return {{"x", v.x()}, {"y", v.y()}, {"z", v.z()}}; }

}  // namespace

RelightDome ReadRelightDome(const std::filesystem::path& path) {
  const nlohmann::json doc = JsonReader::Parse(ReadFile(path), path);
  const JsonReader r(doc, path);
  if (!doc.is_object()) r.Fail("a JSON object (a ReLight .dome)");
  RelightDome d;
  d.label = r.String("label", "");
  d.configuration = r.String("lightConfiguration", "directional");
  if (d.configuration != "directional" && d.configuration != "spherical" && d.configuration != "lights3d")
    r.At("lightConfiguration").Fail("\"directional\", \"spherical\" or \"lights3d\"");
  d.dome_diameter_mm = r.Number("domeDiameter", 0);
  d.image_width_mm = r.Number("imageWidth", 0);
  d.vertical_offset_mm = r.Number("verticalOffset", 0);
  const JsonReader dirs = r.At("directions");
  const std::size_t n = dirs.ArraySize();
  if (n == 0) dirs.Fail("at least one light direction");
  for (std::size_t i = 0; i < n; ++i) d.directions.push_back(XyzObject(dirs.At(i), true));
  if (d.configuration == "lights3d") {
    const JsonReader pos = r.At("positions3d");
    if (pos.ArraySize() != n)
      pos.Fail(std::to_string(n) + " positions (one per direction), found " + std::to_string(pos.ArraySize()));
    for (std::size_t i = 0; i < n; ++i) d.positions_mm.push_back(XyzObject(pos.At(i), false));
  }
  return d;
}

void WriteRelightDome(const std::filesystem::path& path, const RelightDome& d) {
  nlohmann::json j;
  j["label"] = d.label;
  j["notes"] = "written by photorig calibrate spheres";
  j["imageWidth"] = d.image_width_mm;
  j["domeDiameter"] = d.dome_diameter_mm;
  j["verticalOffset"] = d.vertical_offset_mm;
  j["lightConfiguration"] = d.configuration;
  auto& dirs = j["directions"] = nlohmann::json::array();
  for (const auto& v : d.directions) dirs.push_back(XyzJson(v.normalized()));
  auto& pos = j["positions3d"] = nlohmann::json::array();
  for (const auto& v : d.positions_mm) pos.push_back(XyzJson(v));
  j["positionsSphere"] = nlohmann::json::array();
  j["ledAdjust"] = nlohmann::json::array();
  WriteFileAtomic(path, j.dump(1, '\t') + "\n");
}

std::vector<RelightImage> ReadRelightProject(const std::filesystem::path& path) {
  const nlohmann::json doc = JsonReader::Parse(ReadFile(path), path);
  const JsonReader r(doc, path);
  if (!doc.is_object()) r.Fail("a JSON object (a ReLight .relight project)");
  const JsonReader images = r.At("images");
  if (images.ArraySize() == 0) images.Fail("at least one image");
  std::vector<RelightImage> out;
  for (std::size_t i = 0; i < images.ArraySize(); ++i) {
    const JsonReader im = images.At(i);
    if (!im.json().is_object()) im.Fail("an object with filename and direction");
    if (im.Has("skip") && im.At("skip").Bool()) continue;
    RelightImage e;
    e.file = im.At("filename").String();
    e.direction = XyzObject(im.At("direction"), true);
    out.push_back(e);
  }
  if (out.empty()) images.Fail("at least one image not skipped");
  return out;
}

}  // namespace photorig::core
