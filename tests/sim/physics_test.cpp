// Physics of the simulated rig: mirror-sphere highlights land where the analytic reflection
// puts them; the shading is reciprocal where the model is (lobe and residual are functions of
// H) and conserves energy where the model can (Lambertian exactly; the paper's unnormalised
// Blinn-Phong lobe above grazing); the renderer follows its documented radiometric formula.

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "rig-config/rig.h"
#include "sim/scene.h"

namespace photorig::sim {
namespace {

SceneOptions Exact() {
  SceneOptions o;
  o.threads = 2;
  o.intrinsics_sigma = o.pose_sigma_mm = o.pose_sigma_deg = o.led_position_sigma_mm = o.led_intensity_sigma = 0;
  return o;
}

TEST(SimSpheres, HighlightsLandOnTheAnalyticReflection) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  SceneOptions o = Exact();
  o.supersampling = 8;
  o.led_radius_mm = 10;  // a glint a few pixels wide, so that its centroid is sub-pixel
  const Scene scene(rig, o);
  const auto& k = scene.camera().intrinsics;
  int checked = 0;
  double worst = 0;
  for (int led = 0; led < int(rig.leds.size()); led += 2) {
    const core::Image img = scene.Render({led}, rig.camera.exposure_us);
    for (int s = 0; s < int(rig.targets.spheres.size()); ++s) {
      const auto expected = scene.SphereHighlightPixel(s, led);
      if (!expected) continue;
      // Search the whole projected sphere (not around the expectation) for the glint.
      const rigconfig::MirrorSphere& sphere = rig.targets.spheres[s];
      const Eigen::Vector3d c_cam = scene.camera().cam_from_sample * sphere.centre_mm;
      const Eigen::Vector2d c_px = k.Project(c_cam);
      const double r_px = k.fx * sphere.radius_mm / c_cam.z() + 2;
      double sx = 0, sy = 0, sw = 0;
      for (int y = std::max(0, int(c_px.y() - r_px)); y <= std::min(scene.height() - 1, int(c_px.y() + r_px)); ++y) {
        for (int x = std::max(0, int(c_px.x() - r_px)); x <= std::min(scene.width() - 1, int(c_px.x() + r_px)); ++x) {
          const double v = img.at(x, y, 1);
          if (v < 3.0) continue;  // the glint is far brighter than anything diffuse (≤ ~1)
          sx += v * x;
          sy += v * y;
          sw += v;
        }
      }
      SCOPED_TRACE("LED " + std::to_string(led) + " sphere " + std::to_string(s));
      ASSERT_GT(sw, 0) << "no highlight found; expected one at (" << expected->x() << ", " << expected->y() << ")";
      const double err = std::hypot(sx / sw - expected->x(), sy / sw - expected->y());
      worst = std::max(worst, err);
      EXPECT_LT(err, 0.15) << "highlight at (" << sx / sw << ", " << sy / sw << "), analytic (" << expected->x() << ", "
                           << expected->y() << ")";
      ++checked;
    }
  }
  EXPECT_GE(checked, 16);
  std::cout << checked << " highlights, worst offset " << worst << " px\n";
}

Eigen::Vector3d RandomUpper(std::mt19937_64* rng, double min_z = 0.05) {
  std::normal_distribution<double> g;
  for (;;) {
    Eigen::Vector3d v(g(*rng), g(*rng), g(*rng));
    v.normalize();
    if (v.z() >= min_z) return v;
  }
}

TEST(SimShading, LobeAndResidualAreReciprocal) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d n = RandomUpper(&rng, 0.7);
    const Eigen::Vector3d l = RandomUpper(&rng), v = RandomUpper(&rng);
    if (n.dot(l) <= 0.01 || n.dot(v) <= 0.01) continue;
    const double kd = u(rng), ks = u(rng), e = 1 + 200 * u(rng);
    const Eigen::Vector3d s = 0.02 * Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng));
    // f* = kd N.L + [ks (N.H)^n + s.H]; the bracket depends on L and V only through H.
    const double a = SampleResponse(n, l, v, kd, ks, e, s) - kd * n.dot(l);
    const double b = SampleResponse(n, v, l, kd, ks, e, s) - kd * n.dot(v);
    ASSERT_NEAR(a, b, 1e-12) << "n " << n.transpose() << " l " << l.transpose() << " v " << v.transpose();
  }
}

// Directional-hemispherical reflectance of f* read as radiance = f* · E / π for irradiance
// E ∝ N.L (the Lambertian term kd N.L then reflects exactly kd), by cosine-weighted sampling.
double Reflectance(const MaterialSpec& m, double kd, double elevation_deg, double s_amp) {
  const double el = elevation_deg * M_PI / 180;
  const Eigen::Vector3d n(0, 0, 1), l(std::cos(el), 0, std::sin(el));
  const Eigen::Vector3d s = Eigen::Vector3d::Constant(s_amp);
  const int strata = 400;
  double sum = 0;
  for (int i = 0; i < strata; ++i) {
    for (int j = 0; j < strata; ++j) {
      const double u1 = (i + 0.5) / strata, u2 = (j + 0.5) / strata;
      const double r = std::sqrt(u1), phi = 2 * M_PI * u2;
      const Eigen::Vector3d v(r * std::cos(phi), r * std::sin(phi), std::sqrt(1 - u1));
      sum += SampleResponse(n, l, v, kd, m.ks[0], m.exponent, s) / n.dot(l);
    }
  }
  return sum / (strata * strata);
}

TEST(SimShading, LambertianReflectsItsAlbedoAndPresetsConserveEnergy) {
  MaterialSpec matte = LoadMaterialSpec("matte");
  for (double el : {10.0, 30.0, 60.0, 90.0}) EXPECT_NEAR(Reflectance(matte, 0.7, el, 0), 0.7, 1e-3) << el;
  for (const std::string& name : MaterialPresetNames()) {
    const MaterialSpec m = LoadMaterialSpec(name);
    const double kd = std::max(m.albedo_a.maxCoeff(), m.albedo_b.maxCoeff());
    // The paper's lobe ks (N.H)^n carries no 1/N.L normalisation: it may reflect more than it
    // receives at grazing light, so the bound holds from 20° elevation up.
    for (double el : {20.0, 35.0, 50.0, 70.0, 90.0}) {
      const double r = Reflectance(m, kd, el, m.s_amplitude);
      EXPECT_LE(r, 1.0) << name << " at elevation " << el;
      EXPECT_GE(r, kd * 0.95) << name << " at elevation " << el;
    }
  }
}

TEST(SimRender, FollowsTheRadiometricFormula) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  SceneOptions o = Exact();
  o.material = LoadMaterialSpec("flat");
  o.material.s_amplitude = 0;
  o.vignetting = 0.3;
  const Scene scene(rig, o);
  const int led = 13;
  const core::Image img = scene.Render({led}, 4000);
  const core::Image maps = scene.TruthMaps();
  const core::Image vig = scene.Vignetting();
  const Eigen::Vector3d cam = scene.camera().CameraCentreInSample();
  const TrueLed& l = scene.leds()[led];
  int n = 0;
  for (int y = 0; y < scene.height(); y += 7) {
    for (int x = 0; x < scene.width(); x += 7) {
      if (maps.at(x, y, 16) == 0) continue;
      const auto p = scene.camera().PointOnSample(x, y);
      ASSERT_TRUE(p.has_value());
      const Eigen::Vector3d lv = l.position_mm - *p;
      const Eigen::Vector3d L = lv.normalized(), V = (cam - *p).normalized(), N(0, 0, 1);
      for (int c = 0; c < 3; ++c) {
        const double f =
            SampleResponse(N, L, V, maps.at(x, y, c), o.material.ks[c], o.material.exponent, Eigen::Vector3d::Zero());
        const double expected = scene.ExposureScale(4000) * vig.at(x, y) * l.intensity[c] *
                                l.position_mm.squaredNorm() / lv.squaredNorm() * f;
        ASSERT_NEAR(img.at(x, y, c), expected, 2e-4 * expected + 1e-6) << x << "," << y << " c" << c;
      }
      ++n;
    }
  }
  EXPECT_GT(n, 300);
  // Exposure scales linearly.
  const core::Image twice = scene.Render({led}, 8000);
  EXPECT_NEAR(twice.at(320, 240, 1), 2 * img.at(320, 240, 1), 1e-5);
}

TEST(SimRender, HeightFieldCastsShadowsAndFlatDoesNot) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-24");
  auto shadowed_fraction = [&](const std::string& material) {
    SceneOptions o = Exact();
    o.material = LoadMaterialSpec(material);
    const Scene scene(rig, o);
    const TrueLed& low = scene.leds()[0];  // 25° elevation
    int shadowed = 0, total = 0;
    for (int y = 0; y < scene.height(); y += 3) {
      for (int x = 0; x < scene.width(); x += 3) {
        const auto p = scene.camera().PointOnSample(x, y);
        if (!p || scene.surfaces()[std::size_t(y) * scene.width() + x] != Surface::kSample) continue;
        ++total;
        shadowed += scene.material().Shadowed(p->x(), p->y(), low.position_mm);
      }
    }
    return total > 0 ? double(shadowed) / total : -1.0;
  };
  const double textured = shadowed_fraction("textured");
  EXPECT_GT(textured, 0.01);
  EXPECT_LT(textured, 0.5);
  EXPECT_EQ(shadowed_fraction("flat"), 0.0);
}

}  // namespace
}  // namespace photorig::sim
