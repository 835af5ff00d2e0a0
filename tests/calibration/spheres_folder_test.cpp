// `calibrate spheres` on simulated DIY folders (sim/diy.h: JPEG frames, two 25 mm spheres,
// LEDs at 150 mm, EXIF focal length, no board) against the truth, and its bad-input errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <nlohmann/json.hpp>

#include "calibration/calibrate_spheres.h"
#include "core/dataset.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "rig-config/rig.h"
#include "sim/diy.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

namespace fs = std::filesystem;

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

double AngleBetween(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.cross(b).norm(), a.dot(b)) * 180 / M_PI;
}

Eigen::Vector3d Vec(const nlohmann::json& j) { return {j[0].get<double>(), j[1].get<double>(), j[2].get<double>()}; }

struct Simulated {
  testing::TempDir dir;
  nlohmann::json truth;
};

// `telephoto`: the camera this many times further away, its focal length as many times longer
// (the same frame; a view closer to orthographic).
void SimulateFolder(Simulated* s, const std::vector<int>& hide = {}, double telephoto = 1, bool glass = false) {
  rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  rig.camera.mount.position_mm *= telephoto;
  rig.camera.intrinsics.fx *= telephoto;
  rig.camera.intrinsics.fy *= telephoto;
  sim::DiyOptions o;
  o.scene.threads = 2;
  o.scene.supersampling = 2;
  o.scene.sphere_supersampling = 4;
  o.hide_frames = hide;
  if (glass) {
    o.glass_spheres = true;
    o.background_albedo = 0.6;  // a white plate under black glass marbles
  }
  sim::SimulateDiy(rig, o, s->dir.path());
  s->truth = nlohmann::json::parse(core::ReadFile(s->dir / "truth/truth.json"));
}

TEST(SpheresFolder, TwoSpheresNearLightsMatchTheTruth) {
  Simulated s;
  SimulateFolder(&s);
  CalibrateSpheresOptions o;
  o.sphere_diameter_mm = 25;
  o.threads = 2;
  const CalibrateSpheresSummary r = CalibrateSpheres(s.dir / "images", o);
  ASSERT_TRUE(r.usable) << r.message;
  ASSERT_EQ(r.spheres.size(), 2u) << r.BriefReport();
  EXPECT_EQ(r.calibration.light_model, core::LightModel::kPoint) << r.light_model.reason;
  ASSERT_TRUE(r.calibration.camera.has_value());
  // Circles against the truth.
  for (int si = 0; si < 2; ++si) {
    const auto& t = s.truth["spheres"][si];
    const Eigen::Vector2d c(t["centre_px"][0].get<double>(), t["centre_px"][1].get<double>());
    // (The truth gives the centre's projection and f·R/d; the outline of an off-axis sphere is
    // an ellipse around a point further out, larger by ~1/cos of its angle off the axis.)
    EXPECT_LT((r.spheres[si].circle.centre_px - c).norm(), 1.5) << si;
    EXPECT_NEAR(r.spheres[si].circle.radius_px, t["radius_px"].get<double>(), 0.05 * t["radius_px"].get<double>())
        << si;
  }
  // Positions and directions (from the true sample centre), camera frame.
  const Eigen::Isometry3d cam_from_sample = r.calibration.camera->cam_from_sample;
  const Eigen::Vector3d centre = Vec(s.truth["sample_centre_in_cam_mm"]);
  std::vector<double> dpos, dang;
  for (std::size_t i = 0; i < r.calibration.leds.size(); ++i) {
    const auto& led = r.calibration.leds[i];
    ASSERT_TRUE(led.position_in_sample_mm.has_value());
    const Eigen::Vector3d p = cam_from_sample * *led.position_in_sample_mm;
    const Eigen::Vector3d t = Vec(s.truth["leds"][r.lights[i]]["position_in_cam_mm"]);
    dpos.push_back((p - t).norm());
    dang.push_back(AngleBetween(p - centre, t - centre));
  }
  EXPECT_EQ(r.calibration.leds.size(), s.truth["leds"].size()) << r.BriefReport();
  std::printf("positions median %.3f mm, directions median %.3f deg (%zu LEDs)\n", Median(dpos), Median(dang),
              dpos.size());
  EXPECT_LT(Median(dpos), 3.0);
  EXPECT_LT(Median(dang), 0.5);
  // The mask: >= 95% of the sample, < 0.5% of any sphere.
  ASSERT_FALSE(r.mask_file.empty());
  const core::Image mask = core::ReadImage(r.mask_file, {core::ReadOptions::Decode::kLinear, 1});
  const core::Image sample = core::ReadImage(s.dir / "truth/sample.png", {core::ReadOptions::Decode::kLinear, 1});
  double on = 0, total = 0;
  for (std::size_t i = 0; i < mask.size(); ++i)
    if (sample.data()[i] > 0.5f) total += 1, on += mask.data()[i] > 0.5f;
  EXPECT_GT(on / total, 0.95);
  for (int si = 0; si < 2; ++si) {
    const auto& t = s.truth["spheres"][si];
    const Eigen::Vector2d c(t["centre_px"][0].get<double>(), t["centre_px"][1].get<double>());
    const double rad = t["radius_px"].get<double>();
    double in = 0, cover = 0;
    for (int y = 0; y < mask.height(); ++y)
      for (int x = 0; x < mask.width(); ++x)
        if ((Eigen::Vector2d(x, y) - c).norm() <= rad) in += 1, cover += mask.at(x, y) > 0.5f;
    EXPECT_LT(cover / in, 0.005) << si;
  }
  // The folder now opens with this calibration and mask.
  const core::Dataset d = core::OpenDataset(s.dir / "images");
  EXPECT_EQ(d.format, core::DatasetFormat::kImageFolder);
  EXPECT_EQ(d.size(), static_cast<int>(r.calibration.leds.size()));
  EXPECT_EQ(d.lights.model, core::LightModel::kPoint);
  ASSERT_TRUE(d.mask.has_value());
  EXPECT_EQ(d.mask->filename(), "sample_mask.png");
  EXPECT_TRUE(d.camera.has_value());
  EXPECT_TRUE(fs::exists(s.dir / "images/calibration.lp"));
  EXPECT_TRUE(fs::exists(s.dir / "images/calibration.dome"));
  EXPECT_TRUE(fs::exists(s.dir / "images/calibration-report/report.html"));
  // The report (core/html_report.h): each sphere with its highlights marked, the flags, the
  // dome plot (inline SVG) and the mask, all beside the page.
  const std::string html = core::ReadFile(s.dir / "images/calibration-report/report.html");
  for (const char* want : {"src=\"sphere_0.png\"", "src=\"sphere_1.png\"", "src=\"mask.png\"", "Flags (0)",
                           "Every light found", "<svg", "Sample mask"})
    EXPECT_NE(html.find(want), std::string::npos) << want;
  // Its summary is the calibration's (it said "calibration failed: not run" of a good one).
  EXPECT_NE(html.find("calibrated; "), std::string::npos);
  EXPECT_EQ(html.find("calibration failed"), std::string::npos);
  for (const char* file : {"sphere_0.png", "sphere_1.png", "mask.png", "dome.svg"})
    EXPECT_TRUE(fs::exists(s.dir / "images/calibration-report" / file)) << file;
}

// The angle between each calibrated light's direction at a sample pixel and the true one
// (true camera ray onto the sample plane, toward the true LED), over every 8th sample pixel
// and every LED; `per_pixel` false: the light's one direction (LedCalibration) instead.
std::vector<double> PerPixelAngles(const CalibrateSpheresSummary& r, const Simulated& s, bool per_pixel) {
  const auto& t = s.truth;
  core::CameraIntrinsics ti;
  ti.width = t["width"].get<int>(), ti.height = t["height"].get<int>();
  ti.fx = t["intrinsics"]["fx"].get<double>(), ti.fy = t["intrinsics"]["fy"].get<double>();
  ti.cx = t["intrinsics"]["cx"].get<double>(), ti.cy = t["intrinsics"]["cy"].get<double>();
  Eigen::Isometry3d cam_from_sample = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) cam_from_sample.linear()(i, j) = t["cam_from_sample"]["rotation"][i][j].get<double>();
    cam_from_sample.translation()(i) = t["cam_from_sample"]["translation_mm"][i].get<double>();
  }
  const core::CameraGeometry truth_camera{ti, cam_from_sample};
  const core::Image sample = core::ReadImage(s.dir / "truth/sample.png", {core::ReadOptions::Decode::kLinear, 1});
  const core::Calibration& cal = r.calibration;
  // Our sample frame to the camera's image-aligned axes (x right, y up, z toward the camera).
  const Eigen::Matrix3d image_from_cam = Eigen::Vector3d(1, -1, -1).asDiagonal();
  std::vector<double> out;
  int every = 0;
  for (int y = 0; y < sample.height(); ++y)
    for (int x = 0; x < sample.width(); ++x) {
      if (sample.at(x, y) < 0.5f || every++ % 8) continue;
      const auto p = truth_camera.PointOnSample(x, y);
      if (!p) continue;
      const Eigen::Vector3d p_cam = cam_from_sample * *p;
      std::optional<Eigen::Vector3d> q;
      if (per_pixel) q = cal.camera->PointOnSample(x, y);
      for (std::size_t i = 0; i < cal.leds.size(); ++i) {
        const Eigen::Vector3d led = Vec(t["leds"][r.lights[i]]["position_in_cam_mm"]);
        const Eigen::Vector3d truth = image_from_cam * (led - p_cam).normalized();
        Eigen::Vector3d ours = cal.leds[i].direction_in_sample;
        if (per_pixel) ours = (*cal.leds[i].position_in_sample_mm - *q).normalized();
        // Our sample frame is image-aligned with the camera's axes (both frames here).
        if (cal.camera) ours = image_from_cam * cal.camera->cam_from_sample.linear() * ours;
        out.push_back(AngleBetween(ours, truth));
      }
    }
  return out;
}

// No sphere diameter (a focal length from EXIF), then no focal length either (the frames as
// PNG): the near LEDs' rays are triangulated in units of the sphere radius, or in pixels of
// an orthographic view, and every sample pixel gets its own light direction between the
// spheres — against one direction per light, which is what a calibration without a geometry
// held before.
TEST(SpheresFolder, TwoSpheresWithoutAGeometryGivePerPixelDirections) {
  Simulated s;
  SimulateFolder(&s);
  CalibrateSpheresOptions o;
  o.threads = 2;
  o.write_report = false;
  const CalibrateSpheresSummary r = CalibrateSpheres(s.dir / "images", o);
  ASSERT_TRUE(r.usable) << r.message;
  ASSERT_EQ(r.spheres.size(), 2u);
  EXPECT_EQ(r.position_unit, "sphere radius");
  ASSERT_EQ(r.calibration.light_model, core::LightModel::kPoint) << r.light_model.reason;
  ASSERT_TRUE(r.calibration.camera.has_value());
  const std::vector<double> per_pixel = PerPixelAngles(r, s, true);
  const std::vector<double> one = PerPixelAngles(r, s, false);
  std::printf("focal only: per-pixel directions median %.3f deg (one direction per light: %.3f deg), %zu samples\n",
              Median(per_pixel), Median(one), per_pixel.size());
  EXPECT_LT(Median(per_pixel), 0.5);
  EXPECT_LT(Median(per_pixel), 0.5 * Median(one));
  // The folder opens with the per-pixel lights (a camera and LED positions).
  const core::Dataset d = core::OpenDataset(s.dir / "images");
  EXPECT_EQ(d.lights.model, core::LightModel::kPoint);
  EXPECT_TRUE(d.camera.has_value());
  // ReLight's .dome holds millimetres only: directions here.
  EXPECT_EQ(core::ReadFile(s.dir / "images/calibration.dome").find("lights3d"), std::string::npos);
}

// No focal length either (the frames as PNG, no EXIF): orthographic rays in pixels. On the
// bundled dome-24 (camera 250 mm above the sample, the spheres 58 mm off its axis) the
// orthographic reflection is ~14° off and the light-model test keeps one direction per light;
// with the camera 4× further away (a 4× longer lens, the same frame) the rays meet.
TEST(SpheresFolder, TwoSpheresWithoutAFocalLengthAreOrthographic) {
  Simulated s;
  SimulateFolder(&s, {}, 4.0);
  testing::TempDir png;
  for (const auto& e : fs::directory_iterator(s.dir / "images")) {
    if (e.path().extension() != ".jpg") continue;
    core::WriteOptions wo;
    wo.bits = 8;
    core::WriteImage(png / (e.path().stem().string() + ".png"),
                     core::ReadImage(e.path(), {core::ReadOptions::Decode::kAuto, 1}).view(), wo);
  }
  CalibrateSpheresOptions o;
  o.threads = 2;
  o.write_report = false;
  const CalibrateSpheresSummary q = CalibrateSpheres(png.path(), o);
  ASSERT_TRUE(q.usable) << q.message;
  EXPECT_EQ(q.position_unit, "pixel");
  EXPECT_EQ(q.focal_px, 0);
  ASSERT_EQ(q.calibration.light_model, core::LightModel::kPoint) << q.light_model.reason;
  const std::vector<double> ortho = PerPixelAngles(q, s, true);
  const std::vector<double> ortho_one = PerPixelAngles(q, s, false);
  std::printf("orthographic: per-pixel directions median %.3f deg (one direction per light: %.3f deg)\n", Median(ortho),
              Median(ortho_one));
  EXPECT_LT(Median(ortho), 1.5);
  EXPECT_LT(Median(ortho), 0.5 * Median(ortho_one));
}

// Black glass spheres on a bright plane (`simulate --diy-glass`): the rim mirrors the lit plane
// from ~0.72 R out, and the gamma-encoded mean's strongest circle is that band's inner edge; the
// outline search reaches past it to the limb (before: radius 12 px = 23 % short, centres 5 px
// off; now within 0.25 px of the true silhouette, radius and centre).
TEST(SpheresFolder, GlassSpheresOnABrightPlaneAreFoundAtTheirLimb) {
  Simulated s;
  SimulateFolder(&s, {}, 1, true);
  CalibrateSpheresOptions o;
  o.sphere_diameter_mm = 25;
  o.threads = 2;
  o.write_report = false;
  const CalibrateSpheresSummary r = CalibrateSpheres(s.dir / "images", o);
  ASSERT_TRUE(r.usable) << r.message;
  ASSERT_EQ(r.spheres.size(), 2u) << r.BriefReport();
  for (int si = 0; si < 2; ++si) {
    const auto& t = s.truth["spheres"][si];
    const Eigen::Vector2d c(t["centre_px"][0].get<double>(), t["centre_px"][1].get<double>());
    // (As above: the truth's radius is f·R/d, the outline ~1/cos of the angle off the axis larger.)
    EXPECT_LT((r.spheres[si].circle.centre_px - c).norm(), 1.0) << si;
    EXPECT_NEAR(r.spheres[si].circle.radius_px, t["radius_px"].get<double>(), 0.05 * t["radius_px"].get<double>())
        << si;
  }
  EXPECT_EQ(r.calibration.leds.size(), s.truth["leds"].size()) << r.BriefReport();
  const Eigen::Isometry3d cam_from_sample = r.calibration.camera->cam_from_sample;
  std::vector<double> dpos;
  for (std::size_t i = 0; i < r.calibration.leds.size(); ++i) {
    ASSERT_TRUE(r.calibration.leds[i].position_in_sample_mm.has_value());
    dpos.push_back((cam_from_sample * *r.calibration.leds[i].position_in_sample_mm -
                    Vec(s.truth["leds"][r.lights[i]]["position_in_cam_mm"]))
                       .norm());
  }
  std::printf("glass spheres: positions median %.3f mm, %zu flags; radii %.3f, %.3f px\n", Median(dpos), r.flags.size(),
              r.spheres[0].circle.radius_px, r.spheres[1].circle.radius_px);
  EXPECT_LT(Median(dpos), 3.0);
  // The glass rim model (FitRimModel) moves the limb out from the steepest step; without it:
  CalibrateSpheresOptions step_only = o;
  step_only.glass_limb = false;
  const CalibrateSpheresSummary q = CalibrateSpheres(s.dir / "images", step_only);
  ASSERT_TRUE(q.usable) << q.message;
  std::vector<double> qpos;
  for (std::size_t i = 0; i < q.calibration.leds.size(); ++i)
    qpos.push_back((q.calibration.camera->cam_from_sample * *q.calibration.leds[i].position_in_sample_mm -
                    Vec(s.truth["leds"][q.lights[i]]["position_in_cam_mm"]))
                       .norm());
  std::printf("glass spheres, steepest step only: positions median %.3f mm; radii %.3f, %.3f px\n", Median(qpos),
              q.spheres[0].circle.radius_px, q.spheres[1].circle.radius_px);
  for (int si = 0; si < 2; ++si) EXPECT_GE(r.spheres[si].circle.radius_px, q.spheres[si].circle.radius_px) << si;
  EXPECT_LT(Median(dpos), Median(qpos) + 0.3);
}

TEST(SpheresFolder, HiddenHighlightsAreFlaggedByName) {
  Simulated s;
  SimulateFolder(&s, {3, 11});
  CalibrateSpheresOptions o;
  o.sphere_diameter_mm = 25;
  o.threads = 2;
  o.write_report = false;
  const CalibrateSpheresSummary r = CalibrateSpheres(s.dir / "images", o);
  ASSERT_TRUE(r.usable) << r.message;
  for (const std::string name : {"led_003.jpg", "led_011.jpg"}) {
    const bool flagged = std::any_of(r.flags.begin(), r.flags.end(), [&](const HighlightFlag& f) {
      return f.file == name && f.sphere == 0 && (f.kind == "missing" || f.kind == "doubled" || f.kind == "off-ring");
    });
    EXPECT_TRUE(flagged) << name << " not flagged; " << r.BriefReport();
  }
  // Flagged highlights give no measurement on sphere 0; the other sphere still sees the LED.
  EXPECT_FALSE(r.spheres[0].used[3]);
  EXPECT_TRUE(r.spheres[1].used[3]);
}

TEST(SpheresFolder, BadInputNamesTheFileAndWhatWasExpected) {
  testing::TempDir dir;
  core::WriteOptions wo;
  wo.bits = 8;
  // Blank frames: no sphere.
  for (int k = 0; k < 4; ++k)
    core::WriteImage(dir / ("f" + std::to_string(k) + ".png"), core::Image(64, 48, 3, 0.2f).view(), wo);
  testing::ExpectInputError([&] { CalibrateSpheres(dir.path()); }, {"no mirror sphere found", "--sphere"});
  // A given sphere at the frame's edge.
  CalibrateSpheresOptions o;
  o.spheres = {{{5, 20}, 10}};
  testing::ExpectInputError([&] { CalibrateSpheres(dir.path(), o); }, {"f0.png", "frame's edge", "64x48"});
  // Frames of different sizes.
  core::WriteImage(dir / "f9.png", core::Image(32, 48, 3, 0.2f).view(), wo);
  testing::ExpectInputError([&] { CalibrateSpheres(dir.path()); }, {"f9.png", "32x48", "64x48", "one size"});
  testing::TempDir empty;
  testing::ExpectInputError([&] { CalibrateSpheres(empty.path()); }, {"at least two photographs"});
}

// A sphere found by the search but cut by the frame's edge: its outline and rim highlights are
// cut, so it is refused by name rather than calibrated from half a sphere.
TEST(SpheresFolder, ASearchedSphereAtTheFrameEdgeIsRefused) {
  testing::TempDir dir;
  core::WriteOptions wo;
  wo.bits = 8;
  const int w = 320, h = 240;
  const Eigen::Vector2d c(290, 120);  // radius 40: 10 px of it past the right edge
  const double r = 40;
  for (int k = 0; k < 12; ++k) {
    core::Image im(w, h, 3, 0.35f);
    const double a = 2 * M_PI * k / 12;
    const Eigen::Vector2d glint = c + 0.4 * r * Eigen::Vector2d(std::cos(a), std::sin(a));
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const Eigen::Vector2d p(x, y);
        if ((p - c).norm() > r) continue;
        const float v = (p - glint).norm() < 2.5 ? 1.0f : 0.02f;
        for (int ch = 0; ch < 3; ++ch) im.at(x, y, ch) = v;
      }
    char name[32];
    std::snprintf(name, sizeof(name), "led_%02d.png", k);
    core::WriteImage(dir / name, im.view(), wo);
  }
  testing::ExpectInputError([&] { CalibrateSpheres(dir.path()); }, {"led_00.png", "frame's edge", "320x240"});
}

}  // namespace
}  // namespace photorig::calibration
