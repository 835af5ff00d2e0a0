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

void SimulateFolder(Simulated* s, const std::vector<int>& hide = {}) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  sim::DiyOptions o;
  o.scene.threads = 2;
  o.scene.supersampling = 2;
  o.scene.sphere_supersampling = 4;
  o.hide_frames = hide;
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

}  // namespace
}  // namespace photorig::calibration
