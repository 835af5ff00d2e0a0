#include "sim/diy.h"

#include <chrono>
#include <cmath>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "core/dataset.h"
#include "core/error.h"
#include "core/exif.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/json_util.h"

namespace photorig::sim {
namespace fs = std::filesystem;

bool DiyOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(scale >= 0.25 && scale <= 16)) return fail("scale: must be in [0.25, 16]");
  if (!(background_albedo >= 0 && background_albedo <= 1)) return fail("background_albedo: must be in [0, 1]");
  if (!(pixel_pitch_mm > 0)) return fail("pixel_pitch_mm: must be > 0");
  if (!(full_well_e > 0) || !(read_noise_e >= 0)) return fail("full_well_e > 0 and read_noise_e >= 0");
  return scene.IsValid(why);
}

std::string DiySummary::BriefReport() const {
  std::ostringstream s;
  s << "simulated DIY folder: " << frames << " JPEG frames " << width << "x" << height << " in " << images.string()
    << " (" << seconds << " s)";
  return s.str();
}

DiySummary SimulateDiy(const rigconfig::Rig& rig_in, const DiyOptions& o, const fs::path& out_dir) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "simulate --diy options"}, why);
  if (rig_in.targets.spheres.empty())
    throw core::InputError({rig_in.source, 0, 0, "targets.mirror_spheres"},
                           "a DIY folder needs at least one mirror sphere in the rig");
  const auto start = std::chrono::steady_clock::now();
  rigconfig::Rig rig = rig_in;
  rig.targets.board.reset();  // a DIY folder has no board
  rig.camera.width = static_cast<int>(std::lround(rig.camera.width * o.scale));
  rig.camera.height = static_cast<int>(std::lround(rig.camera.height * o.scale));
  auto& in = rig.camera.intrinsics;
  in.fx *= o.scale, in.fy *= o.scale, in.cx *= o.scale, in.cy *= o.scale;
  SceneOptions so = o.scene;
  so.background_albedo = o.background_albedo;
  so.sphere_glass = o.glass_spheres;
  const Scene scene(rig, so);
  const int w = scene.width(), h = scene.height();
  const fs::path images = out_dir / "images", truth = out_dir / "truth";
  fs::create_directories(images);
  fs::create_directories(truth);
  const int n = static_cast<int>(scene.leds().size());
  const auto& cam = scene.camera();
  const double pitch = o.pixel_pitch_mm;
  std::vector<std::string> names(n);
  std::vector<bool> hidden(n, false);
  for (int k : o.hide_frames)
    if (k >= 0 && k < n) hidden[k] = true;
  const int hs = std::clamp(o.hide_sphere, 0, static_cast<int>(rig.targets.spheres.size()) - 1);
  // The hidden sphere's image radius, for the blot's size.
  const Eigen::Vector3d hc = cam.cam_from_sample * rig.targets.spheres[hs].centre_mm;
  const double hidden_r_px = cam.intrinsics.fx * rig.targets.spheres[hs].radius_mm / hc.norm();
  for (int k = 0; k < n; ++k) {
    char name[32];
    std::snprintf(name, sizeof(name), "led_%03d.jpg", k);
    names[k] = name;
    core::Image im = scene.Render({k}, rig.camera.exposure_us);
    if (hidden[k]) {
      if (const auto p = scene.SphereHighlightPixel(hs, k)) {
        const double r = std::max(6.0, 0.5 * hidden_r_px);
        for (int y = std::max(0, int(p->y() - r)); y <= std::min(h - 1, int(p->y() + r)); ++y)
          for (int x = std::max(0, int(p->x() - r)); x <= std::min(w - 1, int(p->x() + r)); ++x)
            if (std::hypot(x - p->x(), y - p->y()) <= r)
              for (int c = 0; c < 3; ++c)
                im.at(x, y, c) = 0.004f;  // the glint is far over full scale: a flat dark blot
      }
    }
    std::mt19937_64 rng(so.seed * 1000003ULL + static_cast<uint64_t>(k));
    std::normal_distribution<float> normal;
    for (std::size_t i = 0; i < im.size(); ++i) {
      float v = im.data()[i];
      if (o.noise) {
        const double e = std::max(0.0f, v) * o.full_well_e;
        v += normal(rng) * static_cast<float>(std::sqrt(e + o.read_noise_e * o.read_noise_e) / o.full_well_e);
      }
      im.data()[i] = std::clamp(v, 0.0f, 1.0f);
    }
    core::WriteOptions wo;
    wo.bits = 8;
    wo.encode = core::WriteOptions::Encode::kSrgb;
    const fs::path file = images / names[k];
    core::WriteImage(file, im.view(), wo);
    core::WriteExifFocal(file, cam.intrinsics.fx * pitch, 1.0 / pitch, w);
  }
  // Truth.
  nlohmann::json t;
  t["format"] = "photorig.simtruth-diy/1";
  t["width"] = w;
  t["height"] = h;
  t["focal_mm"] = cam.intrinsics.fx * pitch;
  t["pixel_pitch_mm"] = pitch;
  const Eigen::Matrix3d r = cam.cam_from_sample.linear();
  t["intrinsics"] = {
      {"fx", cam.intrinsics.fx}, {"fy", cam.intrinsics.fy}, {"cx", cam.intrinsics.cx}, {"cy", cam.intrinsics.cy}};
  t["cam_from_sample"] = {
      {"rotation", {{r(0, 0), r(0, 1), r(0, 2)}, {r(1, 0), r(1, 1), r(1, 2)}, {r(2, 0), r(2, 1), r(2, 2)}}},
      {"translation_mm", core::Vec3Json(Eigen::Vector3d(cam.cam_from_sample.translation()))}};
  const Eigen::Vector3d sample_centre(rig.sample.centre_mm.x(), rig.sample.centre_mm.y(), 0);
  t["sample_centre_in_cam_mm"] = core::Vec3Json(Eigen::Vector3d(cam.cam_from_sample * sample_centre));
  nlohmann::json spheres = nlohmann::json::array();
  for (std::size_t s = 0; s < rig.targets.spheres.size(); ++s) {
    const auto& sp = rig.targets.spheres[s];
    const Eigen::Vector3d c = cam.cam_from_sample * sp.centre_mm;
    const Eigen::Vector2d px = cam.intrinsics.Project(c);
    nlohmann::json hl = nlohmann::json::array();
    for (int k = 0; k < n; ++k) {
      const auto p = scene.SphereHighlightPixel(static_cast<int>(s), k);
      hl.push_back(p ? nlohmann::json{p->x(), p->y()} : nlohmann::json());
    }
    spheres.push_back({{"centre_in_cam_mm", core::Vec3Json(c)},
                       {"radius_mm", sp.radius_mm},
                       {"centre_px", {px.x(), px.y()}},
                       {"radius_px", cam.intrinsics.fx * sp.radius_mm / c.norm()},
                       {"highlights_px", hl}});
  }
  t["spheres"] = spheres;
  nlohmann::json leds = nlohmann::json::array();
  std::vector<core::LpEntry> lp;
  const Eigen::Matrix3d image_from_cam = Eigen::Vector3d(1, -1, -1).asDiagonal();
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p = cam.cam_from_sample * scene.leds()[k].position_mm;
    const Eigen::Vector3d c = cam.cam_from_sample * sample_centre;
    leds.push_back({{"image", names[k]},
                    {"position_in_cam_mm", core::Vec3Json(p)},
                    {"direction_from_sample_centre_in_cam", core::Vec3Json(Eigen::Vector3d((p - c).normalized()))},
                    {"intensity", core::Vec3Json(scene.leds()[k].intensity)},
                    {"highlight_hidden_on_sphere", hidden[k] ? hs : -1}});
    lp.push_back({"../images/" + names[k], image_from_cam * (p - c).normalized(), 0});
  }
  t["leds"] = leds;
  core::WriteFileAtomic(truth / "truth.json", t.dump(2) + "\n");
  core::WriteLp(truth / "lights.lp", lp);
  core::Image sample(w, h, 1), sph(w, h, 1);
  for (int i = 0; i < w * h; ++i) {
    sample.data()[i] = scene.surfaces()[i] == Surface::kSample ? 1.0f : 0.0f;
    sph.data()[i] = scene.surfaces()[i] == Surface::kSphere ? 1.0f : 0.0f;
  }
  core::WriteOptions mo;
  mo.bits = 8;
  mo.encode = core::WriteOptions::Encode::kLinear;
  core::WriteImage(truth / "sample.png", sample.view(), mo);
  core::WriteImage(truth / "spheres.png", sph.view(), mo);
  DiySummary s;
  s.ok = true;
  s.frames = n;
  s.width = w;
  s.height = h;
  s.images = images;
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return s;
}

}  // namespace photorig::sim
