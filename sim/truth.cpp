#include "sim/truth.h"

#include <algorithm>

#include "core/calibration_file.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/json_util.h"
#include "core/material.h"
#include "core/material_model.h"

namespace photorig::sim {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json Matrix4Json(const Eigen::Isometry3d& t) {
  json rows = json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({t.matrix()(r, 0), t.matrix()(r, 1), t.matrix()(r, 2), t.matrix()(r, 3)});
  return rows;
}

}  // namespace

std::vector<std::string> TruthMaterialChannels() {
  std::vector<std::string> names = core::MaterialChannels(core::MaterialModel::kPhongSrfAlbedo);
  names.push_back("height");
  return names;
}

core::Material TruthMaterial(const Scene& scene, double light_exposure_us) {
  const std::vector<std::string> names = TruthMaterialChannels();
  core::Material material(scene.width(), scene.height(), names);
  // Scene::TruthMaps' channel -> the material's (by name: the catalogue fixes the file order).
  const std::vector<std::string> maps_names = Scene::TruthChannelNames();
  std::vector<int> from(names.size(), -1);
  for (std::size_t i = 0; i < names.size(); ++i) {
    std::string want = names[i];
    if (want.rfind("a.", 0) == 0) want = "albedo." + want.substr(2);  // a.R <- albedo.R
    const auto it = std::find(maps_names.begin(), maps_names.end(), want);
    if (it != maps_names.end()) from[i] = int(it - maps_names.begin());
  }
  const core::Image maps = scene.TruthMaps();
  const MaterialSpec& m = scene.options().material;
  // The capture set's units: a frame's value over its exposure relative to the median light
  // frame's (core/dataset.h exposure_scale), the flat field and the LED's intensity relative to
  // the mean (as calibration.json holds them) is f times this.
  double mean_intensity = 0;
  for (const TrueLed& l : scene.leds()) mean_intensity += l.intensity.mean();
  mean_intensity /= double(std::max<std::size_t>(1, scene.leds().size()));
  const double scale = scene.ExposureScale(light_exposure_us) * mean_intensity;
  const int nc = material.channels(), mc = maps.channels();
  std::vector<float> gain(nc, 1.0f);
  for (int c = 0; c < nc; ++c)
    if (names[c].rfind("a.", 0) == 0 || names[c].rfind("s.", 0) == 0) gain[c] = float(scale);
  for (std::size_t p = 0; p < std::size_t(scene.width()) * scene.height(); ++p)
    for (int c = 0; c < nc; ++c)
      material.data()[p * nc + c] = from[c] >= 0 ? gain[c] * maps.data()[p * mc + from[c]] : 0.0f;
  const core::CameraGeometry& geo = scene.camera();
  const Eigen::Matrix3d r = geo.cam_from_sample.rotation();
  const Eigen::Vector3d t = geo.cam_from_sample.translation();
  nlohmann::json rotation = nlohmann::json::array();
  for (int i = 0; i < 3; ++i) rotation.push_back({r(i, 0), r(i, 1), r(i, 2)});
  const auto& k = geo.intrinsics;
  const Eigen::Vector3d view = geo.CameraCentreInSample().normalized();
  material.model = core::ModelName(core::MaterialModel::kPhongSrfAlbedo);
  // The per-pixel albedo is a.*, so the global lobe's kd is 0: f = ks max(N.H, 0)^n + s.H +
  // a max(N.L, 0), the simulator's f* (sim/material.h) wherever N.L > 0.
  material.params = {{"kd", {0.0, 0.0, 0.0}},
                     {"ks", core::Vec3Json(Eigen::Vector3d(m.ks * scale))},
                     {"n", {m.exponent, m.exponent, m.exponent}},
                     {"lobe", true},
                     {"view", core::Vec3Json(view)},
                     {"light_model", "point"},
                     {"camera",
                      {{"fx", k.fx},
                       {"fy", k.fy},
                       {"cx", k.cx},
                       {"cy", k.cy},
                       {"cam_from_sample", {{"rotation", rotation}, {"translation_mm", core::Vec3Json(t)}}}}},
                     {"truth",
                      {{"format", kTruthFormat},
                       {"material", m.name},
                       {"scale", scale},
                       {"light_exposure_us", light_exposure_us},
                       {"units",
                        "a, s and ks are the true kd, s and ks times 'scale' (the capture set's units: "
                        "exposure relative to the median light frame, intensities relative to their mean)"}}}};
  return material;
}

void WriteTruth(const rigconfig::Rig& rig, const Scene& scene, const SensorOptions& sensor,
                const std::vector<BoardViewTruth>& board_views, double light_exposure_us, const fs::path& dir) {
  const core::CameraGeometry& geo = scene.camera();
  const Eigen::Vector3d centre = geo.CameraCentreInSample();
  double mean_intensity = 0;
  for (const TrueLed& l : scene.leds()) mean_intensity += l.intensity.mean();
  mean_intensity /= std::max<std::size_t>(1, scene.leds().size());
  json leds = json::array();
  core::Calibration calib;
  calib.camera = geo;
  calib.light_model = core::LightModel::kPoint;
  calib.light_model_reason = "simulated near LEDs (ground truth)";
  for (std::size_t k = 0; k < scene.leds().size(); ++k) {
    const TrueLed& l = scene.leds()[k];
    json highlights = json::array();
    for (std::size_t s = 0; s < rig.targets.spheres.size(); ++s) {
      const auto px = scene.SphereHighlightPixel(int(s), int(k));
      highlights.push_back({{"sphere", s},
                            {"point_mm", core::Vec3Json(scene.SphereHighlightPoint(int(s), int(k)))},
                            {"pixel", px ? json::array({px->x(), px->y()}) : json(nullptr)}});
    }
    leds.push_back({{"id", l.id},
                    {"position_mm", core::Vec3Json(l.position_mm)},
                    {"nominal_position_mm", core::Vec3Json(l.nominal_position_mm)},
                    {"direction", core::Vec3Json(Eigen::Vector3d(l.position_mm.normalized()))},
                    {"intensity", core::Vec3Json(l.intensity)},
                    {"nominal_intensity", core::Vec3Json(l.nominal_intensity)},
                    {"sphere_highlights", highlights}});
    core::LedCalibration lc;
    lc.id = l.id;
    lc.direction_in_sample = l.position_mm.normalized();
    lc.position_in_sample_mm = l.position_mm;
    lc.intensity = (l.intensity / mean_intensity).cast<float>();
    lc.source = "given";
    calib.leds.push_back(lc);
  }
  json tags = json::array();
  for (const TrueTag& t : scene.tags()) {
    json corners = json::array(), pixels = json::array();
    for (const auto& c : t.corners_mm) {
      corners.push_back(core::Vec3Json(c));
      const Eigen::Vector2d px = geo.intrinsics.Project(geo.cam_from_sample * c);
      pixels.push_back({px.x(), px.y()});
    }
    tags.push_back({{"id", t.id}, {"row", t.row}, {"col", t.col}, {"corners_mm", corners}, {"corners_px", pixels}});
  }
  json spheres = json::array();
  for (const auto& s : rig.targets.spheres) {
    const Eigen::Vector2d px = geo.intrinsics.Project(geo.cam_from_sample * s.centre_mm);
    spheres.push_back(
        {{"centre_mm", core::Vec3Json(s.centre_mm)}, {"radius_mm", s.radius_mm}, {"centre_px", {px.x(), px.y()}}});
  }
  json views = json::array();
  for (const BoardViewTruth& v : board_views)
    views.push_back({{"state", v.state}, {"cam_from_board", Matrix4Json(v.cam_from_board)}});
  const MaterialSpec& m = scene.options().material;
  const auto& k = geo.intrinsics;
  json truth = {
      {"format", kTruthFormat},
      {"seed", scene.options().seed},
      {"rig", rig.name},
      {"camera",
       {{"width", k.width},
        {"height", k.height},
        {"fx", k.fx},
        {"fy", k.fy},
        {"cx", k.cx},
        {"cy", k.cy},
        {"distortion", k.distortion},
        {"cam_from_sample", Matrix4Json(geo.cam_from_sample)},
        {"centre_in_sample_mm", core::Vec3Json(centre)}}},
      {"radiometry",
       {{"model", "value = scale(exposure) * vignetting(u,v) * sum_k I_k (|p_k|/d_k)^2 f_k"},
        {"radiometric_scale", scene.options().radiometric_scale},
        {"reference_exposure_us", kReferenceExposureUs},
        {"gain", rig.camera.gain},
        {"ambient", scene.options().ambient},
        {"black_level", sensor.black_level},
        {"full_well_e", sensor.full_well_e},
        {"read_noise_e", sensor.read_noise_e},
        {"noise", sensor.noise},
        {"flat_field", "flat_field.exr"}}},
      {"material",
       {{"name", m.name},
        {"kd", "albedo map (material.exr a.*)"},
        {"ks", core::Vec3Json(m.ks)},
        {"n", m.exponent},
        {"s_amplitude", m.s_amplitude},
        {"height_amplitude_mm", m.height_amplitude_mm},
        {"bump_radius_mm", m.bump_radius_mm},
        {"self_shadowing", m.height_amplitude_mm > 0},
        {"maps", "material.exr"},
        {"model", kTruthModel},
        {"channels", TruthMaterialChannels()}}},
      {"leds", leds},
      {"board", {{"family", "tag36h11"}, {"tags", tags}}},
      {"board_views", views},
      {"spheres", spheres},
      {"sample_pixels", std::count(scene.surfaces().begin(), scene.surfaces().end(), Surface::kSample)},
  };
  core::WriteFileAtomic(dir / "truth.json", truth.dump(1));
  calib.flat_field = "flat_field.exr";
  core::WriteCalibration(dir / "calibration.json", calib);
  // A fixed DateTime keeps the file byte-identical between runs (OpenEXR would stamp now).
  core::WriteOptions flat;
  flat.bits = 32;
  flat.metadata = {{"DateTime", "1970:01:01 00:00:01"}};
  core::WriteImage(dir / "flat_field.exr", scene.Vignetting().view(), flat);
  core::Material material = TruthMaterial(scene, light_exposure_us);
  material.provenance = {{"tool", "photorig simulate"}, {"rig", rig.name}, {"seed", scene.options().seed}};
  core::WriteMaterial(dir / "material.exr", material);
}

}  // namespace photorig::sim
