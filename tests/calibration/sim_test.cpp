// The simulated rig (sim/, `photorig simulate`): dome-24 rendered with noise, perturbed
// intrinsics, pose and LED positions; CalibrateCapture on OUT/capture is compared with
// OUT/truth/truth.json.
#include <gtest/gtest.h>

#include <cstdio>
#include <nlohmann/json.hpp>

#include "calibration/calibrate_capture.h"
#include "calibration/pose.h"
#include "core/dataset.h"
#include "core/fs.h"
#include "rig-config/rig.h"
#include "sim/simulate.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

TEST(SimulatedRig, Dome24AgainstTruth) {
  photorig::testing::TempDir dir;
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  sim::SimulateOptions so;
  so.write_recording = false;
  const sim::SimulateSummary ss = sim::Simulate(rig, so, dir.path());
  ASSERT_TRUE(ss.ok);
  const nlohmann::json truth = nlohmann::json::parse(core::ReadFile(dir / "truth" / "truth.json"));

  CalibrateCaptureOptions o;
  o.write_report = false;
  const CalibrateCaptureSummary s = CalibrateCapture(dir / "capture", o);
  ASSERT_TRUE(s.usable) << s.message;
  std::printf("%s\n", s.BriefReport().c_str());
  ASSERT_TRUE(std::filesystem::exists(dir / "capture" / "calibration.json"));

  const auto& tc = truth["camera"];
  const double fx = tc["fx"].get<double>();
  Eigen::Matrix3d r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r(i, j) = tc["cam_from_sample"][i][j].get<double>();
  const double focal_err = std::abs(s.calibration.camera->intrinsics.fx - fx) / fx;
  const double rot_err = RotationAngleDeg(s.pose.cam_from_sample.linear(), r);
  std::printf("sim: focal %.2f vs true %.2f (%.3f%%: the capture has one board view, so the rig's guess is used); "
              "pose rotation %.4f°\n",
              s.calibration.camera->intrinsics.fx, fx, 100 * focal_err, rot_err);
  // One near-fronto-parallel view and intrinsics off by the sim's 1%: the rotation still
  // comes out within a fraction of a degree (the focal error shifts the distance, not the tilt).
  EXPECT_LT(rot_err, 0.5);

  const core::Dataset d = core::OpenDataset(dir / "capture");
  ASSERT_EQ(d.lights.size(), static_cast<int>(truth["leds"].size()));
  std::vector<double> dir_err, pos_err;
  for (int k = 0; k < d.lights.size(); ++k) {
    const auto& tl = truth["leds"][k];
    const Eigen::Vector3d p(tl["position_mm"][0].get<double>(), tl["position_mm"][1].get<double>(),
                            tl["position_mm"][2].get<double>());
    dir_err.push_back(AngleDeg(d.lights.lights[k].direction_in_sample, p));
    if (d.lights.lights[k].position_in_sample_mm) pos_err.push_back((*d.lights.lights[k].position_in_sample_mm - p).norm());
  }
  std::sort(dir_err.begin(), dir_err.end());
  std::sort(pos_err.begin(), pos_err.end());
  std::printf("sim: light model %s; directions median %.3f° worst %.3f°; positions median %.2f mm worst %.2f mm\n",
              core::ToString(d.lights.model), dir_err[dir_err.size() / 2], dir_err.back(),
              pos_err.empty() ? 0.0 : pos_err[pos_err.size() / 2], pos_err.empty() ? 0.0 : pos_err.back());
  EXPECT_EQ(d.lights.model, core::LightModel::kPoint);
  EXPECT_LT(dir_err[dir_err.size() / 2], 2.0);
}

}  // namespace
}  // namespace photorig::calibration
