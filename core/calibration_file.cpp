#include "core/calibration_file.h"

#include <cmath>
#include <set>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"

namespace photorig::core {

Eigen::Vector2d CameraIntrinsics::Project(const Eigen::Vector3d& p) const {
  const double x = p.x() / p.z(), y = p.y() / p.z();
  const auto d = [&](std::size_t i) { return i < distortion.size() ? distortion[i] : 0.0; };
  const double r2 = x * x + y * y;
  const double radial =
      (1 + d(0) * r2 + d(1) * r2 * r2 + d(4) * r2 * r2 * r2) / (1 + d(5) * r2 + d(6) * r2 * r2 + d(7) * r2 * r2 * r2);
  const double xd = x * radial + 2 * d(2) * x * y + d(3) * (r2 + 2 * x * x);
  const double yd = y * radial + d(2) * (r2 + 2 * y * y) + 2 * d(3) * x * y;
  return {fx * xd + cx, fy * yd + cy};
}

Eigen::Vector3d CameraIntrinsics::Unproject(double u, double v) const {
  const double xd = (u - cx) / fx, yd = (v - cy) / fy;
  if (distortion.empty()) return {xd, yd, 1.0};
  // Fixed-point iteration as in OpenCV's undistortPoints; converges for the mild distortion of
  // machine-vision lenses.
  double x = xd, y = yd;
  const auto d = [&](std::size_t i) { return i < distortion.size() ? distortion[i] : 0.0; };
  for (int it = 0; it < 20; ++it) {
    const double r2 = x * x + y * y;
    const double icdist =
        (1 + d(5) * r2 + d(6) * r2 * r2 + d(7) * r2 * r2 * r2) / (1 + d(0) * r2 + d(1) * r2 * r2 + d(4) * r2 * r2 * r2);
    const double dx = 2 * d(2) * x * y + d(3) * (r2 + 2 * x * x);
    const double dy = d(2) * (r2 + 2 * y * y) + 2 * d(3) * x * y;
    x = (xd - dx) * icdist;
    y = (yd - dy) * icdist;
  }
  return {x, y, 1.0};
}

Eigen::Vector3d CameraGeometry::CameraCentreInSample() const { return cam_from_sample.inverse().translation(); }

std::optional<Eigen::Vector3d> CameraGeometry::PointOnSample(double u, double v) const {
  const Eigen::Isometry3d sample_from_cam = cam_from_sample.inverse();
  const Eigen::Vector3d origin = sample_from_cam.translation();
  const Eigen::Vector3d ray = sample_from_cam.linear() * intrinsics.Unproject(u, v);
  if (std::abs(ray.z()) < 1e-12) return std::nullopt;
  const double t = -origin.z() / ray.z();
  if (t <= 0) return std::nullopt;
  return origin + t * ray;
}

Eigen::Vector3d CameraGeometry::ViewDirInSample(double u, double v) const {
  const Eigen::Isometry3d sample_from_cam = cam_from_sample.inverse();
  // V is minus the viewing ray; defined even where the ray misses the plane.
  return -(sample_from_cam.linear() * intrinsics.Unproject(u, v)).normalized();
}

LightSet Calibration::Lights(const std::vector<int>& ids, const std::filesystem::path& source) const {
  LightSet set;
  set.model = light_model;
  for (int id : ids) {
    const LedCalibration* found = nullptr;
    for (const auto& led : leds) {
      if (led.id == id) found = &led;
    }
    if (!found) ThrowInput(source, 0, "no calibrated light for LED id " + std::to_string(id));
    Light light;
    light.direction_in_sample = found->direction_in_sample;
    light.position_in_sample_mm = found->position_in_sample_mm;
    light.intensity = found->intensity;
    if (light_model == LightModel::kPoint && !light.position_in_sample_mm)
      ThrowInput(source, 0, "near-light calibration lacks a position for LED id " + std::to_string(id));
    set.lights.push_back(light);
  }
  return set;
}

nlohmann::json ToJson(const Calibration& c) {
  nlohmann::json j;
  j["format"] = kCalibrationFormat;
  if (c.camera) {
    const auto& in = c.camera->intrinsics;
    j["camera"]["intrinsics"] = {{"width", in.width},
                                 {"height", in.height},
                                 {"fx", in.fx},
                                 {"fy", in.fy},
                                 {"cx", in.cx},
                                 {"cy", in.cy},
                                 {"distortion", in.distortion},
                                 {"distortion_model", in.distortion_model}};
    const Eigen::Matrix3d r = c.camera->cam_from_sample.linear();
    nlohmann::json rows = nlohmann::json::array();
    for (int i = 0; i < 3; ++i) rows.push_back({r(i, 0), r(i, 1), r(i, 2)});
    j["camera"]["cam_from_sample"] = {
        {"rotation", rows}, {"translation_mm", Vec3Json(Eigen::Vector3d(c.camera->cam_from_sample.translation()))}};
  }
  j["light_model"] = ToString(c.light_model);
  j["light_model_reason"] = c.light_model_reason;
  auto& leds = j["leds"] = nlohmann::json::array();
  for (const auto& led : c.leds) {
    nlohmann::json l = {{"id", led.id},
                        {"direction", Vec3Json(led.direction_in_sample)},
                        {"intensity", Vec3Json(led.intensity)},
                        {"confidence", led.confidence},
                        {"source", led.source}};
    if (led.position_in_sample_mm) l["position_mm"] = Vec3Json(*led.position_in_sample_mm);
    if (led.position_sigma_mm) l["position_sigma_mm"] = *led.position_sigma_mm;
    leds.push_back(l);
  }
  if (!c.flat_field.empty()) j["flat_field"] = c.flat_field;
  if (!c.sample_mask.empty()) j["sample_mask"] = c.sample_mask;
  j["errors"] = c.errors;
  return j;
}

Calibration ReadCalibration(const std::filesystem::path& path) {
  return CalibrationFromJson(JsonReader::Parse(ReadFile(path), path), path);
}

Calibration CalibrationFromJson(const nlohmann::json& doc, const std::filesystem::path& path) {
  const JsonReader r(doc, path);
  if (!doc.is_object()) r.Fail("a JSON object (a photorig calibration)");
  if (r.At("format").String() != kCalibrationFormat) r.At("format").Fail(std::string("\"") + kCalibrationFormat + "\"");
  Calibration c;
  if (r.Has("camera")) {
    const JsonReader cam = r.At("camera");
    const JsonReader in = cam.At("intrinsics");
    CameraGeometry g;
    g.intrinsics.width = static_cast<int>(in.At("width").Int());
    g.intrinsics.height = static_cast<int>(in.At("height").Int());
    g.intrinsics.fx = in.At("fx").Number();
    g.intrinsics.fy = in.At("fy").Number();
    g.intrinsics.cx = in.At("cx").Number();
    g.intrinsics.cy = in.At("cy").Number();
    if (g.intrinsics.fx <= 0 || g.intrinsics.fy <= 0) in.At("fx").Fail("positive focal lengths in pixels");
    if (in.Has("distortion")) {
      const JsonReader d = in.At("distortion");
      for (std::size_t i = 0; i < d.ArraySize(); ++i) g.intrinsics.distortion.push_back(d.At(i).Number());
    }
    g.intrinsics.distortion_model = in.String("distortion_model", "none");
    const JsonReader pose = cam.At("cam_from_sample");
    const JsonReader rot = pose.At("rotation");
    Eigen::Matrix3d rm;
    for (int i = 0; i < 3; ++i) rm.row(i) = rot.At(i).Vec3().transpose();
    if ((rm * rm.transpose() - Eigen::Matrix3d::Identity()).norm() > 1e-6 || rm.determinant() < 0)
      rot.Fail("a 3x3 rotation matrix (orthonormal rows, determinant +1)");
    g.cam_from_sample.linear() = rm;
    g.cam_from_sample.translation() = pose.At("translation_mm").Vec3();
    c.camera = g;
  }
  const std::string model = r.String("light_model", "directional");
  if (model == "point") {
    c.light_model = LightModel::kPoint;
  } else if (model != "directional") {
    r.At("light_model").Fail("\"directional\" or \"point\"");
  }
  c.light_model_reason = r.String("light_model_reason", "");
  const JsonReader leds = r.At("leds");
  std::set<int> led_ids;
  for (std::size_t i = 0; i < leds.ArraySize(); ++i) {
    const JsonReader l = leds.At(i);
    LedCalibration led;
    led.id = static_cast<int>(l.At("id").Int());
    if (!led_ids.insert(led.id).second)
      l.At("id").Fail("a unique LED id (duplicate id " + std::to_string(led.id) + ")");
    Eigen::Vector3d d = l.At("direction").Vec3();
    if (!NormalizeDirection(&d)) l.At("direction").Fail("a non-zero direction");
    led.direction_in_sample = d;
    if (l.Has("intensity")) {
      const Eigen::Vector3d v = l.At("intensity").Vec3();
      if ((v.array() < 0).any() || (v.array() > 1e30).any()) l.At("intensity").Fail("RGB intensities in [0, 1e30]");
      led.intensity = v.cast<float>();
    }
    if (l.Has("position_mm")) led.position_in_sample_mm = l.At("position_mm").Vec3();
    if (l.Has("position_sigma_mm")) led.position_sigma_mm = l.At("position_sigma_mm").Number();
    led.confidence = l.Number("confidence", 1.0);
    led.source = l.String("source", "");
    c.leds.push_back(led);
  }
  c.flat_field = r.String("flat_field", "");
  c.sample_mask = r.String("sample_mask", "");
  if (r.Has("errors")) c.errors = doc["errors"];
  return c;
}

void WriteCalibration(const std::filesystem::path& path, const Calibration& calibration) {
  WriteFileAtomic(path, ToJson(calibration).dump(2) + "\n");
}

}  // namespace photorig::core
