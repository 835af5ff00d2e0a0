// Near-light accuracy pieces with exact ground truth (always runs): the saturated-spot fit of a
// highlight (HighlightOptions::spot_fit_min_clipped_px), the joint refinement of the spheres'
// centres from all their reflections (RefineSphereCentres) and the rim model of a sphere's limb
// (FitRimModel).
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

// A sphere of limb radius `radius` resting on a textured plane, seen from above (orthographic),
// 4×4 samples a pixel, then blurred by a Gaussian of `blur` px: inside the limb the reflectance
// (black glass: Fresnel n 1.5; else the constant `metal_k`) × the plane where the mirrored ray
// meets it; outside, the plane.
core::Image RimScene(const Eigen::Vector2d& centre, double radius, double blur, bool glass, double metal_k = 0.6) {
  const int size = 420;
  auto plane = [&](const Eigen::Vector2d& p) {
    return 0.5 + 0.06 * std::sin(p.x() / 7.0) * std::cos(p.y() / 5.0) + 0.04 * std::sin((p.x() + p.y()) / 23.0);
  };
  std::vector<double> img(std::size_t(size) * size);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double sum = 0;
      for (int sy = 0; sy < 4; ++sy)
        for (int sx = 0; sx < 4; ++sx) {
          const Eigen::Vector2d p(x - 0.375 + 0.25 * sx, y - 0.375 + 0.25 * sy);
          const Eigen::Vector2d d = p - centre;
          const double rho = d.norm() / radius;
          if (rho >= 1) {
            sum += plane(p);
            continue;
          }
          const double nz = std::sqrt(1 - rho * rho), down = 1 - 2 * nz * nz;
          if (down <= 0) continue;  // the ray goes up: the dark room
          const double q = rho + 2 * nz * rho * (1 + nz) / down;
          const double n = 1.5, st2 = (1 - nz * nz) / (n * n), ct = std::sqrt(1 - st2);
          const double rs = (nz - n * ct) / (nz + n * ct), rp = (n * nz - ct) / (n * nz + ct);
          const double refl = glass ? 0.5 * (rs * rs + rp * rp) : metal_k;
          sum += refl * plane(centre + d / rho * q);
        }
      img[std::size_t(y) * size + x] = sum / 16;
    }
  // Separable Gaussian blur (edges clamped).
  const int taps = static_cast<int>(std::ceil(4 * blur));
  std::vector<double> g(2 * taps + 1), tmp(img.size());
  double gs = 0;
  for (int t = -taps; t <= taps; ++t) gs += g[t + taps] = std::exp(-0.5 * t * t / (blur * blur));
  for (double& v : g) v /= gs;
  auto at = [&](const std::vector<double>& m, int x, int y) {
    return m[std::size_t(std::clamp(y, 0, size - 1)) * size + std::clamp(x, 0, size - 1)];
  };
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double v = 0;
      for (int t = -taps; t <= taps; ++t) v += g[t + taps] * at(img, x + t, y);
      tmp[std::size_t(y) * size + x] = v;
    }
  core::Image out(size, size, 1);
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      double v = 0;
      for (int t = -taps; t <= taps; ++t) v += g[t + taps] * at(tmp, x, y + t);
      out.at(x, y) = static_cast<float>(v);
    }
  return out;
}

// Mean radius of the steepest radial step (the outline rule's, without its circle fit).
double SteepestStepRadius(const core::Image& img, const Eigen::Vector2d& c, double r0) {
  std::vector<double> rs;
  for (int k = 0; k < 90; ++k) {
    const double a = 2 * M_PI * k / 90;
    double best = -1, best_r = 0;
    for (double r = 0.88 * r0; r <= 1.12 * r0; r += 0.25) {
      auto at = [&](double rr) {
        const Eigen::Vector2d p = c + rr * Eigen::Vector2d(std::cos(a), std::sin(a));
        const int ix = static_cast<int>(std::floor(p.x())), iy = static_cast<int>(std::floor(p.y()));
        const double fx = p.x() - ix, fy = p.y() - iy;
        return (1 - fy) * ((1 - fx) * img.at(ix, iy) + fx * img.at(ix + 1, iy)) +
               fy * ((1 - fx) * img.at(ix, iy + 1) + fx * img.at(ix + 1, iy + 1));
      };
      const double g = at(r + 0.5) - at(r - 0.5);
      if (g > best) best = g, best_r = r;
    }
    rs.push_back(best_r);
  }
  return Median(rs);
}

// Black glass: the rim brightens toward the limb (Fresnel → 1 at grazing), so the blurred
// steepest step lies inside it; the glass model finds the limb and is preferred to a metal's.
// Chrome: the step is the limb, and the metal model is preferred (its radius kept).
TEST(RimModel, GlassLimbUnderBlurAndMetalStep) {
  const Eigen::Vector2d c(210.3, 209.6);
  const double radius = 150;
  for (const double blur : {1.0, 3.0}) {
    const core::Image glass = RimScene(c, radius, blur, true);
    const double step = SteepestStepRadius(glass, c, radius);
    const RimFit g = FitRimModel(glass, {c, step});
    ASSERT_TRUE(g.ok) << g.note;
    std::printf(
        "glass, blur %.1f px: steepest step %+.2f px from the limb; rim model %+.3f px (σ %.2f), rms %.4f "
        "glass vs %.4f metal\n",
        blur, step - radius, g.glass_radius_px - radius, g.glass_sigma_px, g.glass_rms, g.metal_rms);
    EXPECT_TRUE(g.glass);
    EXPECT_NEAR(g.glass_radius_px, radius, 0.3);
    if (blur >= 3) {
      EXPECT_LT(step, radius - 0.75);  // the bias the model removes
    }
    const core::Image metal = RimScene(c, radius, blur, false);
    const double mstep = SteepestStepRadius(metal, c, radius);
    const RimFit m = FitRimModel(metal, {c, mstep});
    ASSERT_TRUE(m.ok) << m.note;
    std::printf(
        "metal, blur %.1f px: steepest step %+.2f px; rim model %+.3f px (k %.3f), rms %.4f glass vs %.4f "
        "metal\n",
        blur, mstep - radius, m.metal_radius_px - radius, m.metal_k, m.glass_rms, m.metal_rms);
    EXPECT_FALSE(m.glass);
    EXPECT_NEAR(mstep, radius, 0.5);
    EXPECT_NEAR(m.metal_radius_px, radius, 0.3);
    EXPECT_NEAR(m.metal_k, 0.6, 0.05);
  }
  // A sphere brighter than its surround is not this model's.
  core::Image bright(100, 100, 1, 0.1f);
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x)
      if (std::hypot(x - 50, y - 50) < 30) bright.at(x, y) = 0.8f;
  EXPECT_FALSE(FitRimModel(bright, {{50, 50}, 30}).ok);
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
