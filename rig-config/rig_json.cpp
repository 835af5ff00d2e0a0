#include "rig-config/rig_json.h"

#include "core/error.h"
#include "core/json_util.h"

namespace photorig::rigconfig {

namespace {

nlohmann::json Vec2Json(const Eigen::Vector2d& v) {
  PHOTORIG_CHECK(v.allFinite());
  return nlohmann::json::array({v.x(), v.y()});
}

}  // namespace

nlohmann::json ToJson(const Rig& rig) {
  using nlohmann::json;
  const Camera& c = rig.camera;
  json camera = {
      {"device", c.device},
      {"width", c.width},
      {"height", c.height},
      {"pixel_format", ToString(c.pixel_format)},
      {"transfer", ToString(c.transfer)},
      {"fps", c.fps},
      {"exposure_us", c.exposure_us},
      {"gain", c.gain},
      {"white_balance",
       {{"auto", c.white_balance.automatic},
        {"red_gain", c.white_balance.red_gain},
        {"blue_gain", c.white_balance.blue_gain}}},
      {"intrinsics_guess",
       {{"fx", c.intrinsics.fx},
        {"fy", c.intrinsics.fy},
        {"cx", c.intrinsics.cx},
        {"cy", c.intrinsics.cy},
        {"distortion", c.intrinsics.distortion}}},
      {"mount",
       {{"position_mm", core::Vec3Json(c.mount.position_mm)},
        {"look_at_mm", core::Vec3Json(c.mount.look_at_mm)},
        {"up", core::Vec3Json(c.mount.up_in_sample)}}},
  };
  json leds = json::array();
  for (const Led& led : rig.leds) {
    leds.push_back({{"id", led.id},
                    {"chip", led.chip},
                    {"line", led.line},
                    {"active", led.active_high ? "high" : "low"},
                    {"position_mm", core::Vec3Json(led.position_mm)},
                    {"intensity", core::Vec3Json(led.intensity)},
                    {"max_on_ms", led.max_on_ms}});
  }
  const Sequence& s = rig.sequence;
  json sequence = {{"order", s.order},
                   {"settle_frames", s.settle_frames},
                   {"settle_ms", s.settle_ms},
                   {"frames_per_state", s.frames_per_state},
                   {"dark_frames", s.dark_frames},
                   {"exposure_brackets_us", s.exposure_brackets_us}};
  json targets = json::object();
  if (rig.targets.board) {
    const AprilTagBoard& b = *rig.targets.board;
    targets["apriltag_board"] = {{"family", b.family},
                                 {"tag_size_mm", b.tag_size_mm},
                                 {"rows", b.rows},
                                 {"cols", b.cols},
                                 {"spacing_mm", b.spacing_mm},
                                 {"first_id", b.first_id},
                                 {"centre_mm", Vec2Json(b.centre_mm)},
                                 {"skip_under_sample", b.skip_under_sample}};
  }
  if (!rig.targets.spheres.empty()) {
    json spheres = json::array();
    for (const MirrorSphere& m : rig.targets.spheres) {
      spheres.push_back({{"radius_mm", m.radius_mm}, {"centre_mm", core::Vec3Json(m.centre_mm)}});
    }
    targets["mirror_spheres"] = spheres;
  }
  return {{"format", kRigFormat},
          {"name", rig.name},
          {"camera", camera},
          {"leds", leds},
          {"sequence", sequence},
          {"targets", targets},
          {"sample", {{"centre_mm", Vec2Json(rig.sample.centre_mm)}, {"size_mm", Vec2Json(rig.sample.size_mm)}}}};
}

}  // namespace photorig::rigconfig
