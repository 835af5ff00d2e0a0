// Near-light accuracy pieces with exact ground truth (always runs): the saturated-spot fit of a
// highlight (HighlightOptions::spot_fit_min_clipped_px) and the joint refinement of the spheres'
// centres from all their reflections (RefineSphereCentres).
#include "calibration/sphere_refine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "calibration/lights.h"
#include "calibration/spheres.h"
#include "tests/calibration/synthetic.h"

namespace photorig::calibration {
namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// A glint hundreds of times over full scale: background + A × a Gaussian PSF (σ px)
// integrated over each pixel, clipped at 1.
core::Image SaturatedSpot(const Eigen::Vector2d& at, double amplitude, double sigma) {
  core::Image img(160, 160, 1, 0.03f);
  const double inv = 1 / (std::sqrt(2.0) * sigma);
  for (int y = 0; y < img.height(); ++y) {
    for (int x = 0; x < img.width(); ++x) {
      const double gx = 0.5 * (std::erf((x + 0.5 - at.x()) * inv) - std::erf((x - 0.5 - at.x()) * inv));
      const double gy = 0.5 * (std::erf((y + 0.5 - at.y()) * inv) - std::erf((y - 0.5 - at.y()) * inv));
      img.at(x, y) = static_cast<float>(std::min(1.0, 0.03 + amplitude * gx * gy));
    }
  }
  return img;
}

TEST(SpotFit, SaturatedGlintToAFewHundredthsOfAPixel) {
  const SphereCircle circle{{80, 80}, 60};
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> sub(-0.5, 0.5);
  std::vector<double> fit_err, centroid_err;
  int fitted = 0;
  for (int i = 0; i < 16; ++i) {
    const Eigen::Vector2d at(70 + 3 * (i % 4) + sub(rng), 85 - 3 * (i / 4) + sub(rng));
    const core::Image img = SaturatedSpot(at, 400, 0.7);
    HighlightOptions with, without;
    without.spot_fit_min_clipped_px = 0;
    const Highlight a = FindHighlight(img, circle, with), b = FindHighlight(img, circle, without);
    ASSERT_TRUE(a.found && b.found);
    fitted += a.spot_fitted;
    EXPECT_GT(a.saturated_px, 3);
    fit_err.push_back((a.pixel - at).norm());
    centroid_err.push_back((b.pixel - at).norm());
    if (a.spot_fitted) {
      EXPECT_NEAR(a.spot_sigma_px, 0.7, 0.1);
    }
  }
  std::printf("saturated glints: spot fit median %.4f px (max %.4f), centroid median %.4f px (max %.4f)\n",
              Median(fit_err), *std::max_element(fit_err.begin(), fit_err.end()), Median(centroid_err),
              *std::max_element(centroid_err.begin(), centroid_err.end()));
  EXPECT_EQ(fitted, 16);
  EXPECT_LT(*std::max_element(fit_err.begin(), fit_err.end()), 0.02);
  EXPECT_LT(2 * Median(fit_err), Median(centroid_err));
}

TEST(SpotFit, UnsaturatedHighlightKeepsTheCentroid) {
  // The synthetic lobe of tests/calibration/synthetic.h peaks at 0.92: no pixel clipped.
  core::Image img = SaturatedSpot({81.3, 79.6}, 2.0, 1.5);
  const Highlight h = FindHighlight(img, SphereCircle{{80, 80}, 60});
  ASSERT_TRUE(h.found);
  EXPECT_FALSE(h.spot_fitted);
  EXPECT_LT((h.pixel - Eigen::Vector2d(81.3, 79.6)).norm(), 0.1);
}

// The mirror point of an LED on a sphere seen from `eye` (sample frame): its normal bisects
// the directions to the eye and to the LED.
Eigen::Vector3d MirrorPoint(const Eigen::Vector3d& centre, double radius, const Eigen::Vector3d& eye,
                            const Eigen::Vector3d& led) {
  Eigen::Vector3d n = ((eye - centre).normalized() + (led - centre).normalized()).normalized();
  for (int it = 0; it < 200; ++it) {
    const Eigen::Vector3d q = centre + radius * n;
    n = ((eye - q).normalized() + (led - q).normalized()).normalized();
  }
  return centre + radius * n;
}

TEST(SphereRefine, RecoversTheSpheresRelativeOffset) {
  // Two 25 mm spheres 116 mm apart under a camera 250 mm up; 24 LEDs at 300 mm.
  core::CameraGeometry cam;
  cam.intrinsics.width = 640;
  cam.intrinsics.height = 480;
  cam.intrinsics.fx = cam.intrinsics.fy = 1000;
  cam.intrinsics.cx = 319.5;
  cam.intrinsics.cy = 239.5;
  cam.cam_from_sample = testing::LookAt({6, -10, 250}, {0, 0, 0}, {0, 1, 0});
  const Eigen::Vector3d eye = cam.CameraCentreInSample();
  const std::vector<Eigen::Vector3d> centres = {{-58, 0, 12.5}, {58, 0, 12.5}};
  const std::vector<double> radii = {12.5, 12.5};
  std::vector<Eigen::Vector3d> leds;
  for (int ring = 0; ring < 3; ++ring)
    for (int k = 0; k < 8; ++k) {
      const double el = (25 + 24 * ring) * M_PI / 180, az = (k + 0.5 * ring) * M_PI / 4;
      leds.push_back(300 * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)));
    }
  std::vector<SphereHighlightObservation> obs;
  for (std::size_t k = 0; k < leds.size(); ++k)
    for (std::size_t s = 0; s < centres.size(); ++s) {
      const Eigen::Vector3d q = MirrorPoint(centres[s], radii[s], eye, leds[k]);
      obs.push_back({int(k), int(s), cam.intrinsics.Project(cam.cam_from_sample * q), 2.5e-4, 1.0});
    }
  // The measured centres (camera frame) off by 15 µm and 10 µm sideways (~0.05 px of outline).
  std::vector<Eigen::Vector3d> measured = {cam.cam_from_sample * centres[0] + Eigen::Vector3d(0.015, -0.004, 0),
                                           cam.cam_from_sample * centres[1] + Eigen::Vector3d(-0.006, 0.010, 0)};
  const Eigen::Isometry3d sample_from_cam = cam.cam_from_sample.inverse();
  auto errors = [&](const std::vector<Eigen::Vector3d>& c) {
    std::vector<std::vector<LightRay>> rays(leds.size());
    for (const auto& o : obs) {
      const auto r = ReflectPerspective(cam.intrinsics, c[o.sphere], radii[o.sphere], o.pixel);
      EXPECT_TRUE(r.has_value());
      if (r)
        rays[o.led].push_back(
            {sample_from_cam * r->point_in_cam, sample_from_cam.linear() * r->light_dir_in_cam, o.sigma_rad, 1.0});
    }
    std::vector<double> e;
    for (std::size_t k = 0; k < leds.size(); ++k) e.push_back((TriangulateRays(rays[k]).position_mm - leds[k]).norm());
    return e;
  };
  const double before = Median(errors(measured));
  std::vector<Eigen::Vector3d> refined = measured;
  const SphereRefineSummary s = RefineSphereCentres(cam, radii, obs, &refined);
  std::printf("%s\n", s.BriefReport().c_str());
  ASSERT_TRUE(s.applied) << s.message;
  EXPECT_EQ(s.leds, 24);
  EXPECT_LT(s.rms_after_deg, s.rms_before_deg);
  const double after = Median(errors(refined));
  std::printf("positions at 300 mm: median %.2f mm with the offset centres, %.2f mm refined\n", before, after);
  EXPECT_GT(before, 1.0);
  EXPECT_LT(after, 0.5 * before);
  // The relative offset is what the rays see; it is recovered.
  const Eigen::Vector3d true_rel = (cam.cam_from_sample * centres[1] - cam.cam_from_sample * centres[0]);
  EXPECT_LT(((refined[1] - refined[0]) - true_rel).norm(), 0.5 * ((measured[1] - measured[0]) - true_rel).norm());

  // Too few LEDs: left alone, with the reason.
  std::vector<SphereHighlightObservation> few(obs.begin(), obs.begin() + 6);
  std::vector<Eigen::Vector3d> untouched = measured;
  const SphereRefineSummary f = RefineSphereCentres(cam, radii, few, &untouched);
  EXPECT_FALSE(f.applied);
  EXPECT_NE(f.message.find("LEDs"), std::string::npos);
  EXPECT_EQ(untouched[0], measured[0]);

  SphereRefineOptions bad;
  bad.offset_prior_mm = 0;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("offset_prior_mm"), std::string::npos);
}

}  // namespace
}  // namespace photorig::calibration
