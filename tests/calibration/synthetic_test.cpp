// Calibration against synthetic ground truth (always runs): boards rendered through a known
// camera, mirror spheres reflecting known LEDs. Figures: focal length within 0.2%, pose
// rotation within 0.1°, light directions within 0.5°, near-light positions within 2 mm at
// 300 mm.
#include "tests/calibration/synthetic.h"

#include <gtest/gtest.h>

#include <cstdio>

#include "calibration/intrinsics.h"
#include "calibration/lights.h"
#include "calibration/pose.h"
#include "calibration/spheres.h"
#include "tests/testing/testing.h"

namespace photorig::calibration {
namespace {

using testing::LookAt;

constexpr double kFocalTolerance = 0.002;  // relative
constexpr double kRotationToleranceDeg = 0.1;
constexpr double kDirectionToleranceDeg = 0.5;
constexpr double kPositionToleranceMm = 2.0;

core::CameraIntrinsics TrueIntrinsics() {
  core::CameraIntrinsics in;
  in.width = 640;
  in.height = 480;
  in.fx = 820;
  in.fy = 818;
  in.cx = 323.5;
  in.cy = 236.0;
  in.distortion = {-0.08, 0.03, 0, 0, 0};
  in.distortion_model = "radial2";
  return in;
}

TagBoard TestBoard() {
  GridBoardOptions o;
  o.rows = 5;
  o.cols = 7;
  o.tag_size_mm = 16;
  o.spacing_mm = 5;
  return MakeGridBoard(o);
}

TEST(Synthetic, TagCornersFollowTheBoardFrame) {
  const TagBoard board = TestBoard();
  core::CameraGeometry cam{TrueIntrinsics(), LookAt({10, -20, 300}, {0, 0, 0}, {0, 1, 0})};
  const GreyImage img = testing::RenderBoardView(board, cam);
  const TagDetector detector;
  const auto dets = detector.Detect(img.view());
  ASSERT_EQ(dets.size(), board.tags.size());
  double worst = 0;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  for (const auto& d : dets) {
    const auto corners = board.Corners(d.id);
    ASSERT_TRUE(corners.has_value()) << d.id;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Vector2d e = d.corners[k] - cam.intrinsics.Project(cam.cam_from_sample * (*corners)[k]);
      worst = std::max(worst, e.norm());
      mean += e / (4.0 * dets.size());
    }
  }
  std::printf("synthetic board: %zu tags, worst corner %.3f px from truth, mean offset (%.3f, %.3f)\n", dets.size(),
              worst, mean.x(), mean.y());
  EXPECT_LT(worst, 0.5);
}

TEST(Synthetic, IntrinsicsAndPoseFromBoardViews) {
  const TagBoard board = TestBoard();
  const core::CameraIntrinsics truth = TrueIntrinsics();
  const TagDetector detector;
  std::vector<ViewObservations> views;
  const Eigen::Vector3d eyes[] = {{0, 0, 320},     {150, 0, 300},   {-150, 40, 290},   {0, 160, 290},
                                  {20, -160, 300}, {120, 120, 280}, {-120, -110, 300}, {60, -40, 250}};
  for (int i = 0; i < 8; ++i) {
    core::CameraGeometry cam{truth,
                             LookAt(eyes[i], {i * 3.0 - 10, 5.0 - i, 0}, {std::sin(i * 0.7), std::cos(i * 0.7), 0})};
    const GreyImage img = testing::RenderBoardView(board, cam, 3, 0.01, 10 + i);
    views.push_back(BoardObservations(detector.Detect(img.view()), board, "view" + std::to_string(i)));
    ASSERT_GE(views.back().size(), 40) << i;
  }
  const IntrinsicsSummary s = CalibrateIntrinsics(views, truth.width, truth.height);
  ASSERT_TRUE(s.usable) << s.message;
  std::printf("%s\n", s.BriefReport().c_str());
  const double efx = std::abs(s.intrinsics.fx - truth.fx) / truth.fx;
  const double efy = std::abs(s.intrinsics.fy - truth.fy) / truth.fy;
  std::printf("synthetic intrinsics: fx %.3f (%.4f%%), fy %.3f (%.4f%%), cx %.2f cy %.2f\n", s.intrinsics.fx, 100 * efx,
              s.intrinsics.fy, 100 * efy, s.intrinsics.cx, s.intrinsics.cy);
  EXPECT_LT(efx, kFocalTolerance);
  EXPECT_LT(efy, kFocalTolerance);
  EXPECT_LT(std::abs(s.intrinsics.cx - truth.cx), 2.0);
  EXPECT_LT(std::abs(s.intrinsics.cy - truth.cy), 2.0);

  // The pose over the sample: a board on the sample plane seen from the rig's camera.
  const Eigen::Isometry3d cam_from_sample = LookAt({6, -10, 250}, {0, 0, 0}, {0, 1, 0});
  core::CameraGeometry rig_cam{truth, cam_from_sample};
  const GreyImage img = testing::RenderBoardView(board, rig_cam, 3, 0.01, 99);
  const PoseSummary pose = EstimatePose(BoardObservations(detector.Detect(img.view()), board), s.intrinsics);
  ASSERT_TRUE(pose.usable) << pose.message;
  const double rot = RotationAngleDeg(pose.cam_from_sample.linear(), cam_from_sample.linear());
  const double trans = (pose.cam_from_sample.translation() - cam_from_sample.translation()).norm();
  std::printf("%s\nsynthetic pose: rotation %.4f° translation %.3f mm from truth\n", pose.BriefReport().c_str(), rot,
              trans);
  EXPECT_LT(rot, kRotationToleranceDeg);
  EXPECT_LT(trans, 1.0);
  // View direction per pixel: at the principal point it points back at the camera.
  core::CameraGeometry est{s.intrinsics, pose.cam_from_sample};
  const core::Image vmap = ViewDirectionMap(est);
  const Eigen::Vector3d v(vmap.at(320, 240, 0), vmap.at(320, 240, 1), vmap.at(320, 240, 2));
  const auto p = rig_cam.PointOnSample(320, 240);
  ASSERT_TRUE(p.has_value());
  EXPECT_LT(AngleDeg(v, (rig_cam.CameraCentreInSample() - *p).normalized()), 0.1);
}

// Spheres around the sample, a camera over it, LEDs on a 300 mm dome.
struct SphereRig {
  core::CameraGeometry camera;
  std::vector<testing::SphereTruth> spheres;
};
SphereRig MakeSphereRig() {
  SphereRig r;
  r.camera.intrinsics.width = 1280;
  r.camera.intrinsics.height = 960;
  r.camera.intrinsics.fx = r.camera.intrinsics.fy = 1500;
  r.camera.intrinsics.cx = 640;
  r.camera.intrinsics.cy = 480;
  r.camera.cam_from_sample = LookAt({0, 0, 300}, {0, 0, 0}, {0, 1, 0});
  r.spheres = {{{-70, -50, 12.7}, 12.7}, {{70, -50, 12.7}, 12.7}, {{-70, 50, 12.7}, 12.7}, {{70, 50, 12.7}, 12.7}};
  return r;
}

TEST(Synthetic, SphereOutlineAndCentre) {
  const SphereRig rig = MakeSphereRig();
  const auto& in = rig.camera.intrinsics;
  for (const auto& s : rig.spheres) {
    const Eigen::Vector3d c = rig.camera.cam_from_sample * s.centre_in_sample;
    const SphereCircle circle = ProjectSphere(in, c, s.radius_mm);
    const Eigen::Vector3d back = SphereCentreFromCircle(in, circle, s.radius_mm);
    // The outline of an off-axis sphere is an ellipse; as a circle it is approximate.
    EXPECT_LT((back - c).norm(), 0.5);
  }
}

TEST(Synthetic, DirectionsAndNearLightsFromSpheres) {
  const SphereRig rig = MakeSphereRig();
  const auto& in = rig.camera.intrinsics;
  const Eigen::Isometry3d sample_from_cam = rig.camera.cam_from_sample.inverse();
  std::vector<Eigen::Vector3d> leds;
  for (int k = 0; k < 6; ++k) {
    const double az = k * M_PI / 3 + 0.3, el = (30 + 8 * k) * M_PI / 180;
    leds.push_back(300 * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)));
  }
  double worst_dir = 0, worst_pos = 0;
  std::vector<std::vector<LightRay>> rays(leds.size());
  for (std::size_t k = 0; k < leds.size(); ++k) {
    const core::Image img = testing::RenderSpheres(rig.camera, rig.spheres, leds[k]);
    for (const auto& s : rig.spheres) {
      const Eigen::Vector3d c = rig.camera.cam_from_sample * s.centre_in_sample;
      const SphereCircle circle = ProjectSphere(in, c, s.radius_mm);
      const Highlight h = FindHighlight(img, circle);
      ASSERT_TRUE(h.found) << "LED " << k << ": " << h.note;
      const auto refl = ReflectPerspective(in, c, s.radius_mm, h.pixel);
      ASSERT_TRUE(refl.has_value());
      const Eigen::Vector3d origin = sample_from_cam * refl->point_in_cam;
      const Eigen::Vector3d dir = sample_from_cam.linear() * refl->light_dir_in_cam;
      worst_dir = std::max(worst_dir, AngleDeg(dir, leds[k] - origin));
      rays[k].push_back({origin, dir, ReflectionAngleSigma(circle.radius_px, h.rim_fraction, 0.05), h.confidence});
    }
    const NearLightEstimate e = TriangulateRays(rays[k]);
    ASSERT_TRUE(e.ok);
    worst_pos = std::max(worst_pos, (e.position_mm - leds[k]).norm());
    std::printf("LED %zu: triangulated %.2f mm from truth (σ %.2f mm, rms %.3f°)\n", k,
                (e.position_mm - leds[k]).norm(), e.sigma_mm, e.rms_angle_deg);
  }
  std::printf("synthetic spheres: worst direction %.3f°, worst position %.3f mm at 300 mm\n", worst_dir, worst_pos);
  EXPECT_LT(worst_dir, kDirectionToleranceDeg);
  EXPECT_LT(worst_pos, kPositionToleranceMm);
  const LightModelChoice near = ChooseLightModel(rays);
  std::printf("%s\n", near.reason.c_str());
  EXPECT_EQ(near.model, core::LightModel::kPoint);

  // LEDs 20 m away: the rays agree on one direction; the directional model must win.
  std::vector<std::vector<LightRay>> far_rays(1);
  const Eigen::Vector3d far_led = 20000 * Eigen::Vector3d(0.3, 0.2, 0.93).normalized();
  const core::Image img = testing::RenderSpheres(rig.camera, rig.spheres, far_led);
  for (const auto& s : rig.spheres) {
    const Eigen::Vector3d c = rig.camera.cam_from_sample * s.centre_in_sample;
    const SphereCircle circle = ProjectSphere(in, c, s.radius_mm);
    const Highlight h = FindHighlight(img, circle);
    ASSERT_TRUE(h.found);
    const auto refl = ReflectPerspective(in, c, s.radius_mm, h.pixel);
    ASSERT_TRUE(refl.has_value());
    far_rays[0].push_back({sample_from_cam * refl->point_in_cam, sample_from_cam.linear() * refl->light_dir_in_cam,
                           ReflectionAngleSigma(circle.radius_px, h.rim_fraction, 0.05), h.confidence});
  }
  const LightModelChoice far = ChooseLightModel(far_rays);
  std::printf("%s\n", far.reason.c_str());
  EXPECT_EQ(far.model, core::LightModel::kDirectional);
}

TEST(Synthetic, MissingHighlightIsReported) {
  const SphereRig rig = MakeSphereRig();
  // LED below the horizon: no highlight is visible from above.
  const core::Image img = testing::RenderSpheres(rig.camera, rig.spheres, {0, 0, -300});
  const auto& s = rig.spheres[0];
  const SphereCircle circle =
      ProjectSphere(rig.camera.intrinsics, rig.camera.cam_from_sample * s.centre_in_sample, s.radius_mm);
  const Highlight h = FindHighlight(img, circle);
  EXPECT_FALSE(h.found);
  EXPECT_FALSE(h.note.empty());
}

}  // namespace
}  // namespace photorig::calibration
