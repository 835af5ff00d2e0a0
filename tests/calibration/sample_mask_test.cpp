// The sample mask: the rig's sample rectangle through a camera, whole pixel footprints only.
#include <gtest/gtest.h>

#include <cmath>

#include "calibration/pose.h"

namespace photorig::calibration {
namespace {

core::CameraGeometry Camera(double tilt_deg) {
  core::CameraGeometry g;
  g.intrinsics.width = 640;
  g.intrinsics.height = 480;
  g.intrinsics.fx = g.intrinsics.fy = 1000;
  g.intrinsics.cx = 319.5;
  g.intrinsics.cy = 239.5;
  // Camera 250 mm above the sample, looking down (camera z = -sample z), tilted about x.
  const Eigen::Matrix3d down = Eigen::Vector3d(1, -1, -1).asDiagonal();
  const Eigen::Matrix3d tilt = Eigen::AngleAxisd(tilt_deg * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix();
  g.cam_from_sample.linear() = tilt * down;
  g.cam_from_sample.translation() = Eigen::Vector3d(0, 0, 250);
  return g;
}

TEST(SampleMask, StraightDownIsTheProjectedSquare) {
  // 40 mm at 250 mm and f = 1000 px: 160 px, centred on the principal point.
  const core::Image m = SampleMask(Camera(0), {0, 0}, {40, 40});
  int count = 0, xmin = 1 << 20, xmax = -1;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      if (m.at(x, y) > 0) ++count, xmin = std::min(xmin, x), xmax = std::max(xmax, x);
  EXPECT_EQ(count, 160 * 160);
  EXPECT_EQ(xmin, 240);
  EXPECT_EQ(xmax, 399);
  EXPECT_EQ(m.at(320, 240), 1.0f);
  EXPECT_EQ(m.at(0, 0), 0.0f);
}

TEST(SampleMask, EveryMaskedFootprintLiesOnTheSample) {
  const core::CameraGeometry g = Camera(25);
  const Eigen::Vector2d centre(5, -3), size(30, 50);
  const core::Image m = SampleMask(g, centre, size);
  int inside = 0, on = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      const auto p = g.PointOnSample(x, y);
      const bool centre_in =
          p && std::abs(p->x() - centre.x()) <= size.x() / 2 && std::abs(p->y() - centre.y()) <= size.y() / 2;
      inside += centre_in;
      if (m.at(x, y) == 0) continue;
      ++on;
      for (double dx : {-0.5, 0.5})
        for (double dy : {-0.5, 0.5}) {
          const auto c = g.PointOnSample(x + dx, y + dy);
          ASSERT_TRUE(c.has_value());
          EXPECT_LE(std::abs(c->x() - centre.x()), size.x() / 2 + 1e-9);
          EXPECT_LE(std::abs(c->y() - centre.y()), size.y() / 2 + 1e-9);
        }
    }
  // Only a one-pixel boundary ring of the pixel-centre region is lost.
  EXPECT_GT(on, 0.95 * inside);
  EXPECT_LT(on, inside);
}

}  // namespace
}  // namespace photorig::calibration
