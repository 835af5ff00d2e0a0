// End to end: `photorig demo` (simulate → photorigd replay → capture over the socket →
// calibrate → fit → render) and a check of what it recovered against the simulator's truth.
#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "tests/testing/testing.h"

namespace photorig {
namespace {

namespace fs = std::filesystem;

// Named tolerances of the end-to-end check (the calibration and fit tests hold the tighter,
// per-module figures; these catch a pipeline whose pieces no longer fit together).
// Intrinsics from the simulator's 10 hand-held board views (`--intrinsics-from`): the
// calibration test measures fx within 0.03 % and cx, cy within 0.8 px on the same rig.
constexpr double kFocalRelTolerance = 0.002;        // 0.2% of fx (the figure)
constexpr double kPrincipalPointTolerancePx = 1.5;  // cx, cy
constexpr double kMedianLightAngleToleranceDeg = 1.0;
constexpr double kHeldOutRelMseTolerance = 0.10;  // held-out relative MSE of the chosen model
constexpr double kMaxSeconds = 120;               // the demo's budget on the 2-core machine

nlohmann::json ReadJson(const fs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in.good()) << p;
  return nlohmann::json::parse(in);
}

double AngleDeg(Eigen::Vector3d a, Eigen::Vector3d b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180.0 / M_PI;
}

TEST(EndToEnd, DemoRecoversTheSimulatedTruth) {
  testing::TempDir dir;
  const fs::path out = dir / "demo";
  std::string log;
  const auto t0 = std::chrono::steady_clock::now();
  const int rc =
      testing::RunCommand((testing::BinDir() / "photorig").string() + " demo --no-view -o " + out.string(), &log);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(rc, 0) << log;
  std::printf("demo took %.1f s\n", seconds);
  EXPECT_LT(seconds, kMaxSeconds) << "informational budget (the benchmark is the reference)";

  // Everything the demo says it wrote is there.
  for (const char* f : {"index.html", "material.exr", "material.report.json", "captures/demo/capture.json",
                        "captures/demo/calibration.json", "sim/truth/truth.json", "relit_0.png"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_NE(log.find("photorig demo: done"), std::string::npos) << log;

  // The capture is complete and every state has a frame.
  const core::CaptureSet set = core::ReadCaptureSet(out / "captures/demo");
  EXPECT_TRUE(set.complete);
  EXPECT_TRUE(set.MissingStates().empty());

  const nlohmann::json truth = ReadJson(out / "sim/truth/truth.json");
  const core::Calibration cal = core::ReadCalibration(out / "captures/demo/calibration.json");

  // Camera.
  ASSERT_TRUE(cal.camera.has_value());
  const double fx = truth["camera"]["fx"].get<double>();
  EXPECT_NEAR(cal.camera->intrinsics.fx, fx, kFocalRelTolerance * fx);
  EXPECT_NEAR(cal.camera->intrinsics.cx, truth["camera"]["cx"].get<double>(), kPrincipalPointTolerancePx);
  EXPECT_NEAR(cal.camera->intrinsics.cy, truth["camera"]["cy"].get<double>(), kPrincipalPointTolerancePx);

  // Lights: median angle between calibrated and true directions (from the sample centre).
  std::vector<double> angles;
  for (const auto& t : truth["leds"]) {
    const int id = t["id"].get<int>();
    const Eigen::Vector3d true_dir(t["direction"][0].get<double>(), t["direction"][1].get<double>(),
                                   t["direction"][2].get<double>());
    for (const auto& led : cal.leds) {
      if (led.id == id) angles.push_back(AngleDeg(led.direction_in_sample, true_dir));
    }
  }
  ASSERT_EQ(angles.size(), truth["leds"].size());
  std::sort(angles.begin(), angles.end());
  const double median = angles[angles.size() / 2];
  std::printf("light directions: median error %.3f deg, max %.3f deg\n", median, angles.back());
  EXPECT_LT(median, kMedianLightAngleToleranceDeg);

  // Per-LED intensities (relative: each set normalised to mean 1) from the board's paper
  // match the simulated LEDs'; the sample's own median lent its lobe to the high LEDs (+17 %).
  {
    double cal_sum = 0, truth_sum = 0;
    std::map<int, Eigen::Vector3d> truth_intensity;
    for (const auto& t : truth["leds"]) {
      const Eigen::Vector3d v(t["intensity"][0].get<double>(), t["intensity"][1].get<double>(),
                              t["intensity"][2].get<double>());
      truth_intensity[t["id"].get<int>()] = v;
      truth_sum += v.sum();
    }
    for (const auto& led : cal.leds) cal_sum += led.intensity.cast<double>().sum();
    double worst = 0;
    for (const auto& led : cal.leds) {
      ASSERT_TRUE(truth_intensity.count(led.id));
      for (int c = 0; c < 3; ++c) {
        const double ratio = (led.intensity[c] / cal_sum) / (truth_intensity[led.id][c] / truth_sum);
        worst = std::max(worst, std::abs(ratio - 1));
      }
    }
    std::printf("LED intensities: worst relative error %.4f\n", worst);
    EXPECT_LT(worst, 0.03);
  }

  // Material: the chosen model predicts the held-out lights.
  const nlohmann::json report = ReadJson(out / "material.report.json");
  ASSERT_TRUE(report.contains("metrics")) << report.dump().substr(0, 500);
  const auto& held = report["metrics"]["held_out"];
  const double rel = held["rel_mse"].get<double>();
  std::printf("model %s: held-out relative MSE %.4f\n", report.value("model", "?").c_str(), rel);
  EXPECT_TRUE(std::isfinite(rel));
  EXPECT_LT(rel, kHeldOutRelMseTolerance);
  const core::Material material = core::ReadMaterial(out / "material.exr");
  EXPECT_EQ(material.width(), set.camera.width);

  // The fit covers the sample only: calibration's sample mask (the rig's rectangle through the
  // calibrated camera) against the simulator's own sample pixels, and the fit used it.
  ASSERT_FALSE(cal.sample_mask.empty());
  const core::Image mask = core::ReadImage(out / "captures/demo" / cal.sample_mask);
  const core::Material truth_maps = core::ReadMaterial(out / "sim/truth/material.exr");
  const int truth_mask = truth_maps.RequireChannel("mask");
  ASSERT_EQ(mask.width(), truth_maps.width());
  int64_t ours = 0, theirs = 0, both = 0;
  for (int y = 0; y < mask.height(); ++y)
    for (int x = 0; x < mask.width(); ++x) {
      const bool a = mask.at(x, y) > 0.5f, b = truth_maps.at(x, y, truth_mask) > 0.5f;
      ours += a, theirs += b, both += a && b;
    }
  std::printf("sample mask: %lld pixels, truth %lld, both %lld\n", (long long)ours, (long long)theirs, (long long)both);
  EXPECT_GT(both, 0.99 * ours);    // footprints inside the sample: (almost) all true sample pixels
  EXPECT_GT(ours, 0.90 * theirs);  // losing only the boundary ring
  EXPECT_EQ(report["geometry"]["mask_pixels"].get<int64_t>(), ours);

  // Previews are real images of the material's size.
  const core::ImageInfo info = core::ReadImageInfo(out / "relit_0.png");
  EXPECT_EQ(info.width, material.width());

  // The ground truth, relit and scored beside the fit on the same pixels: in the capture set's
  // units it scores about the fit's error (1.0 % against the fit's 1.3 % when written; the
  // truth in the true kd's units scored 59 %).
  const nlohmann::json fit_eval = ReadJson(out / "material.eval.json");
  const nlohmann::json truth_eval = ReadJson(out / "truth.eval.json");
  EXPECT_EQ(truth_eval["model"], "phong+srf+albedo");
  EXPECT_EQ(truth_eval["overall"]["samples"], fit_eval["overall"]["samples"]);
  const double truth_rel = truth_eval["overall"]["rel_mse"].get<double>();
  const double fit_rel = fit_eval["overall"]["rel_mse"].get<double>();
  std::printf("every light: fit rel MSE %.4f, ground truth %.4f\n", fit_rel, truth_rel);
  EXPECT_LT(truth_rel, 0.02);
  EXPECT_LT(truth_rel, 2 * fit_rel);
  EXPECT_LT(fit_rel, 2 * truth_rel);
  const core::ImageInfo truth_preview = core::ReadImageInfo(out / "truth_relit_0.png");
  const core::ImageInfo fit_preview = core::ReadImageInfo(out / "material.report_files/relit_0.png");
  EXPECT_EQ(truth_preview.width, fit_preview.width) << "cropped alike";
  EXPECT_NE(core::ReadFile(out / "index.html").find("Against the ground truth"), std::string::npos);
}

}  // namespace
}  // namespace photorig
