// The simulated rig (sim/, `photorig simulate`): dome-24 rendered with noise, perturbed
// intrinsics, pose and LED positions, and a user's hand-held board views; CalibrateCapture
// on OUT/capture is compared with OUT/truth/truth.json against the figures of issue 5:
// focal length within 0.2%, pose rotation within 0.1°, light directions within 0.5° and
// near-light positions within 2 mm (LEDs at 150 mm, and the same dome scaled to 300 mm).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "calibration/calibrate_capture.h"
#include "calibration/pose.h"
#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "rig-config/rig.h"
#include "sim/simulate.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

// The figures (medians over the LEDs for the lights).
constexpr double kFocalRelTolerance = 0.002;        // fx, fy
constexpr double kPrincipalPointTolerancePx = 1.0;  // cx, cy
constexpr double kRotationToleranceDeg = 0.1;       // cam_from_sample
constexpr double kDirectionToleranceDeg = 0.5;      // median over LEDs
constexpr double kPositionToleranceMm = 2.0;        // median over LEDs
// Every LED (not just the median) within these.
constexpr double kWorstDirectionToleranceDeg = 1.0;
constexpr double kWorstPositionToleranceMm = 5.0;
// LEDs at 300 mm: the same 2 mm median (measured 0.73 mm). Every LED within 5 mm there
// (measured 2.0 mm): with the spheres 116 mm apart a triangulated depth moves by distance² /
// baseline × the rays' angular error, four times as much as at 150 mm. What it took: glints
// rendered at their sub-pixel place (sim/scene.cpp), the saturated-spot fit for highlights
// (HighlightOptions::spot_fit_min_clipped_px) and the spheres' centres refined jointly from
// all reflections (calibration/sphere_refine.h); before, 5.2 mm median and 17.7 mm worst.
constexpr double kPositionAt300ToleranceMm = kPositionToleranceMm;
constexpr double kWorstPositionAt300ToleranceMm = 5.0;

struct Figures {
  double focal_rel = 0, principal_px = 0, rotation_deg = 0;
  double dir_median = 0, dir_worst = 0, pos_median = 0, pos_worst = 0;
  core::LightModel model = core::LightModel::kDirectional;
  int views_kept = 0;
};

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

Figures CalibrateAgainstTruth(const rigconfig::Rig& rig, const std::filesystem::path& dir) {
  sim::SimulateOptions so;
  so.write_recording = false;
  const sim::SimulateSummary ss = sim::Simulate(rig, so, dir);
  EXPECT_TRUE(ss.ok);
  EXPECT_EQ(ss.board_views, so.board_views.count);
  std::printf("%s\n", ss.BriefReport().c_str());
  const nlohmann::json truth = nlohmann::json::parse(core::ReadFile(dir / "truth" / "truth.json"));

  CalibrateCaptureOptions o;
  o.write_report = false;
  const CalibrateCaptureSummary s = CalibrateCapture(dir / "capture", o);
  Figures f;
  EXPECT_TRUE(s.usable) << s.message;
  if (!s.usable) return f;
  std::printf("%s\n", s.BriefReport().c_str());
  std::printf("%s\n", s.sphere_refine.BriefReport().c_str());
  EXPECT_TRUE(s.sphere_refine.applied) << s.sphere_refine.message;  // two spheres, 24 LEDs
  EXPECT_TRUE(std::filesystem::exists(dir / "capture" / "calibration.json"));
  EXPECT_EQ(s.board_views, so.board_views.count + 1);  // the hand-held views and the sample-plane board
  for (bool k : s.intrinsics.view_kept) f.views_kept += k;

  const auto& tc = truth["camera"];
  const auto& k = s.calibration.camera->intrinsics;
  f.focal_rel = std::max(std::abs(k.fx / tc["fx"].get<double>() - 1), std::abs(k.fy / tc["fy"].get<double>() - 1));
  f.principal_px = std::max(std::abs(k.cx - tc["cx"].get<double>()), std::abs(k.cy - tc["cy"].get<double>()));
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = tc["cam_from_sample"][i][j].get<double>();
  f.rotation_deg = RotationAngleDeg(s.pose.cam_from_sample.linear(), r);

  const core::Dataset d = core::OpenDataset(dir / "capture");
  EXPECT_EQ(d.lights.size(), static_cast<int>(truth["leds"].size()));
  std::vector<double> dir_err, pos_err;
  for (int i = 0; i < d.lights.size() && i < static_cast<int>(truth["leds"].size()); ++i) {
    const auto& tl = truth["leds"][i];
    const Eigen::Vector3d p(tl["position_mm"][0].get<double>(), tl["position_mm"][1].get<double>(),
                            tl["position_mm"][2].get<double>());
    dir_err.push_back(AngleDeg(d.lights.lights[i].direction_in_sample, p));
    if (d.lights.lights[i].position_in_sample_mm)
      pos_err.push_back((*d.lights.lights[i].position_in_sample_mm - p).norm());
  }
  f.model = d.lights.model;
  f.dir_median = Median(dir_err);
  f.dir_worst = dir_err.empty() ? 0 : *std::max_element(dir_err.begin(), dir_err.end());
  f.pos_median = Median(pos_err);
  f.pos_worst = pos_err.empty() ? 1e9 : *std::max_element(pos_err.begin(), pos_err.end());
  EXPECT_EQ(pos_err.size(), dir_err.size());
  std::printf(
      "sim %s: %d/%d views kept; focal %.3f%%, principal point %.2f px, pose rotation %.4f deg; "
      "light model %s; directions median %.3f deg worst %.3f deg; positions median %.2f mm worst %.2f mm\n",
      rig.name.c_str(), f.views_kept, s.board_views, 100 * f.focal_rel, f.principal_px, f.rotation_deg,
      core::ToString(f.model), f.dir_median, f.dir_worst, f.pos_median, f.pos_worst);
  return f;
}

void ExpectFigures(const Figures& f, double position_mm = kPositionToleranceMm,
                   double worst_position_mm = kWorstPositionToleranceMm) {
  EXPECT_LT(f.focal_rel, kFocalRelTolerance);
  EXPECT_LT(f.principal_px, kPrincipalPointTolerancePx);
  EXPECT_LT(f.rotation_deg, kRotationToleranceDeg);
  EXPECT_EQ(f.model, core::LightModel::kPoint);
  EXPECT_LT(f.dir_median, kDirectionToleranceDeg);
  EXPECT_LT(f.pos_median, position_mm);
  EXPECT_LT(f.dir_worst, kWorstDirectionToleranceDeg);
  EXPECT_LT(f.pos_worst, worst_position_mm);
}

TEST(SimulatedRig, Dome24AgainstTruth) {
  photorig::testing::TempDir dir;
  ExpectFigures(CalibrateAgainstTruth(rigconfig::LoadRigOrBundled("dome-24"), dir.path()));
}

// The same dome with every LED twice as far (300 mm): the "2 mm at 300 mm".
TEST(SimulatedRig, Dome24At300mmAgainstTruth) {
  photorig::testing::TempDir dir;
  rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  rig.name = "dome-24 at 300 mm";
  for (rigconfig::Led& led : rig.leds) led.position_mm *= 2;
  ExpectFigures(CalibrateAgainstTruth(rig, dir.path()), kPositionAt300ToleranceMm, kWorstPositionAt300ToleranceMm);
}

}  // namespace
}  // namespace photorig::calibration
