// The whole chain on a capture set built here from the bundled dome-24 rig (board frame and
// single-LED frames rendered with exact geometry): CalibrateCapture writes calibration.json
// beside capture.json, and core::OpenDataset then returns calibrated near lights and camera —
// what `photorig fit CAPTURE_DIR` consumes.
#include <gtest/gtest.h>

#include <cstdio>

#include "calibration/calibrate_capture.h"
#include "calibration/pose.h"
#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/image_io.h"
#include "rig-config/rig.h"
#include "rig-config/rig_json.h"
#include "tests/calibration/synthetic.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

TEST(Capture, CalibratesASyntheticCaptureSet) {
  photorig::testing::TempDir dir;
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  core::CameraGeometry cam;
  cam.intrinsics.width = rig.camera.width;
  cam.intrinsics.height = rig.camera.height;
  cam.intrinsics.fx = rig.camera.intrinsics.fx;
  cam.intrinsics.fy = rig.camera.intrinsics.fy;
  cam.intrinsics.cx = rig.camera.intrinsics.cx;
  cam.intrinsics.cy = rig.camera.intrinsics.cy;
  cam.intrinsics.distortion.assign(rig.camera.intrinsics.distortion.begin(), rig.camera.intrinsics.distortion.end());
  cam.cam_from_sample =
      testing::LookAt(rig.camera.mount.position_mm, rig.camera.mount.look_at_mm, rig.camera.mount.up_in_sample);

  core::CaptureSet set;
  set.rig = rigconfig::ToJson(rig);
  set.camera = {cam.intrinsics.width, cam.intrinsics.height, "YUYV", 8000, 1};
  std::filesystem::create_directories(dir / "frames");
  const auto write = [&](const std::string& name, const core::Image& img) {
    core::WriteImage(dir / ("frames/" + name + ".png"), img.view());
    return "frames/" + name + ".png";
  };
  // The board frame (printed board: the sample's cells left out).
  const GreyImage board = testing::RenderBoardView(*BoardFromRig(rig, true), cam, 3, 0.005, 3);
  core::Image board_img(board.width, board.height, 1);
  for (std::size_t i = 0; i < board.pixels.size(); ++i) board_img.data()[i] = board.pixels[i] / 255.0f;
  set.states.push_back({"board", core::StateKind::kBoard, {}, {8000}});
  set.frames.push_back({0, write("board", board_img), 8000});
  std::vector<testing::SphereTruth> spheres;
  for (const auto& s : rig.targets.spheres) spheres.push_back({s.centre_mm, s.radius_mm});
  for (const auto& led : rig.leds) {
    core::CaptureLed cl;
    cl.id = led.id;
    cl.position_mm = led.position_mm;
    set.leds.push_back(cl);
    set.states.push_back({"led" + std::to_string(led.id), core::StateKind::kLight, {led.id}, {8000}});
    set.frames.push_back(
        {static_cast<int>(set.states.size()) - 1,
         write("led" + std::to_string(led.id), testing::RenderSpheres(cam, spheres, led.position_mm, 1.0, 3)), 8000});
  }
  set.complete = true;
  core::WriteCaptureSet(dir.path(), set);

  CalibrateCaptureOptions o;
  o.lp_output = dir / "lights.lp";
  const CalibrateCaptureSummary s = CalibrateCapture(dir.path(), o);
  ASSERT_TRUE(s.usable) << s.message;
  std::printf("%s\n", s.BriefReport().c_str());
  EXPECT_TRUE(std::filesystem::exists(dir / "calibration.json"));
  EXPECT_TRUE(std::filesystem::exists(dir / "calibration-report" / "report.html"));
  EXPECT_EQ(core::ReadLp(dir / "lights.lp").size(), rig.leds.size());
  EXPECT_LT(RotationAngleDeg(s.pose.cam_from_sample.linear(), cam.cam_from_sample.linear()), 0.1);

  const core::Dataset d = core::OpenDataset(dir.path());
  ASSERT_TRUE(d.camera.has_value());
  ASSERT_EQ(d.lights.size(), static_cast<int>(rig.leds.size()));
  EXPECT_EQ(d.lights.model, core::LightModel::kPoint) << s.light_model.reason;
  double worst_dir = 0, worst_pos = 0;
  for (int k = 0; k < d.lights.size(); ++k) {
    const Eigen::Vector3d truth = rig.leds[k].position_mm;
    worst_dir = std::max(worst_dir, AngleDeg(d.lights.lights[k].direction_in_sample, truth));
    if (d.lights.lights[k].position_in_sample_mm)
      worst_pos = std::max(worst_pos, (*d.lights.lights[k].position_in_sample_mm - truth).norm());
  }
  const double radius_mm = rig.targets.spheres.at(0).radius_mm;
  std::printf(
      "capture: worst LED direction %.3f°, worst position %.2f mm (LEDs at ~150 mm, spheres r %.1f mm = %d px)\n",
      worst_dir, worst_pos, radius_mm, static_cast<int>(cam.intrinsics.fx * radius_mm / 250));
  // dome-24's two 25 mm spheres are ~51 px in radius and 116 mm apart: depth along the rays is
  // the weak axis (measured: worst 0.24°, 2.2 mm).
  EXPECT_LT(worst_dir, 1.0);
  EXPECT_LT(worst_pos, 5.0);
}

}  // namespace
}  // namespace photorig::calibration
