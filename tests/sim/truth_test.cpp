// The simulator's truth material (OUT/truth/material.exr) is a model of the catalogue that
// render, eval and view read: the CPU reconstruction of it gives the simulator's own shading
// of every sample pixel in the capture set's units, and the CLI renders and scores it.

#include "sim/truth.h"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "fit/models.h"
#include "rig-config/rig.h"
#include "sim/simulate.h"
#include "tests/testing/testing.h"

namespace photorig::sim {
namespace {

namespace fs = std::filesystem;

// 3 LEDs, 96×64, the sample filling most of the frame.
const char* kRig =
    "name: tiny\n"
    "camera:\n"
    "  width: 96\n  height: 64\n  pixel_format: YUYV\n  fps: 30\n  exposure_us: 8000\n"
    "  intrinsics_guess: {fx: 150, fy: 150, cx: 47.5, cy: 31.5, distortion: [-0.02, 0, 0, 0, 0]}\n"
    "  mount: {position_mm: [2, -3, 200], look_at_mm: [0, 0, 0], up: [0, 1, 0]}\n"
    "leds:\n"
    "  - {id: 0, line: 4, position_mm: [100, 0, 60]}\n"
    "  - {id: 1, line: 5, position_mm: [-50, 86, 60], intensity: [1, 0.9, 0.8]}\n"
    "  - {id: 7, chip: gpiochip1, line: 0, active: low, position_mm: [0, -40, 140]}\n"
    "sequence: {settle_frames: 2, frames_per_state: 2, dark_frames: 1}\n"
    "targets:\n"
    "  apriltag_board: {tag_size_mm: 16, rows: 3, cols: 4, spacing_mm: 4}\n"
    "  mirror_spheres: [{radius_mm: 8, centre_mm: [-52, 0, 8]}]\n"
    "sample: {size_mm: [30, 30]}\n";

TEST(SimTruth, MaterialIsACatalogueModelThatReproducesTheShading) {
  const rigconfig::Rig rig = rigconfig::ParseRig(kRig, "tiny.yaml");
  SceneOptions options;
  options.threads = 2;
  options.supersampling = 1;
  options.material = LoadMaterialSpec("flat");  // no relief: no self-shadowing to leave out
  const Scene scene(rig, options);
  const double exposure_us = 4000;  // the capture's light frames' median exposure
  const core::Material truth = TruthMaterial(scene, exposure_us);
  ASSERT_EQ(truth.model, kTruthModel);
  const fit::Reconstructor recon(truth);  // throws on an unknown model or a missing channel
  const double scale = truth.params.at("truth").at("scale").get<double>();
  double mean_intensity = 0;
  for (const TrueLed& l : scene.leds()) mean_intensity += l.intensity.mean();
  mean_intensity /= scene.leds().size();
  EXPECT_NEAR(scale, scene.ExposureScale(exposure_us) * mean_intensity, 1e-12);

  const core::Image vignetting = scene.Vignetting();
  const core::CameraGeometry& geo = scene.camera();
  const Eigen::Vector3d camera = geo.CameraCentreInSample();
  const int mask = truth.RequireChannel("mask");
  int compared = 0, sample = 0;
  double worst = 0;
  for (int k = 0; k < int(scene.leds().size()); ++k) {
    const TrueLed& led = scene.leds()[k];
    // Scene::Render at the reference exposure; ExposureScale(exposure_us) is the capture
    // set's own scale (frames normalised to the median exposure).
    const core::Image frame = scene.Render({k}, exposure_us);
    for (int y = 0; y < scene.height(); ++y)
      for (int x = 0; x < scene.width(); ++x) {
        const bool on_sample = scene.surfaces()[std::size_t(y) * scene.width() + x] == Surface::kSample;
        ASSERT_EQ(truth.at(x, y, mask) > 0.5f, on_sample) << "mask at " << x << "," << y;
        if (!on_sample) continue;
        sample += k == 0;
        const std::optional<Eigen::Vector3d> p = geo.PointOnSample(x, y);  // the pixel centre's ray
        ASSERT_TRUE(p.has_value());
        const Eigen::Vector3d to_led = led.position_mm - *p;
        const double d2 = to_led.squaredNorm();
        const Eigen::Vector3f l = (to_led / std::sqrt(d2)).cast<float>();
        const Eigen::Vector3f v = (camera - *p).normalized().cast<float>();
        float rgb[3];
        recon.RenderPixel(x, y, l.data(), v.data(), rgb);
        for (int c = 0; c < 3; ++c) {
          // The frame is scale × vignetting × I_k (|p_k| / d)² × f; the capture set divides by
          // the flat field and by I_k relative to the mean intensity.
          const double units =
              vignetting.at(x, y) * (led.intensity[c] / mean_intensity) * led.position_mm.squaredNorm() / d2;
          const double measured = frame.at(x, y, c) / units;
          const double err = std::abs(measured - rgb[c]) / std::max(1e-3, double(std::abs(rgb[c])));
          worst = std::max(worst, err);
          EXPECT_LT(err, 1e-4) << "pixel " << x << "," << y << " LED " << led.id << " channel " << c << ": simulated "
                               << measured << ", truth material " << rgb[c];
          ++compared;
        }
      }
  }
  std::printf("truth material against the simulator's shading: %d samples (%d sample pixels), worst relative %.2e\n",
              compared, sample, worst);
  EXPECT_GT(sample, 400);
}

// A truth written before it was a catalogue model says what to do.
TEST(SimTruth, AnOlderTruthSaysSimulateAgain) {
  core::Material old(4, 4, {"albedo.R", "albedo.G", "albedo.B", "normal.x", "normal.y", "normal.z", "mask"});
  old.model = "sim-truth";
  old.source = "sim/truth/material.exr";
  testing::ExpectInputError([&] { fit::Reconstructor r(old); },
                            {"sim/truth/material.exr", "'sim-truth'", "simulate again"});
}

// The CLI reads the truth like any material: render for a light, and eval on the simulated
// capture set calibrated with the true calibration.
TEST(SimTruth, RenderAndEvalReadTheTruth) {
  const fs::path photorig = testing::BinDir() / "photorig";
  if (!fs::exists(photorig)) GTEST_SKIP() << photorig << " not built";
  testing::TempDir dir;
  const fs::path rig_file = dir / "tiny.yaml";
  testing::WriteText(rig_file, kRig);
  const fs::path sim = dir / "sim";
  std::string out;
  ASSERT_EQ(testing::RunCommand(photorig.string() + " simulate " + rig_file.string() + " --material flat --no-noise " +
                                    "--no-recording --board-views 0 --supersampling 1 -o " + sim.string(),
                                &out),
            0)
      << out;
  const fs::path material = sim / "truth/material.exr";
  ASSERT_EQ(testing::RunCommand(photorig.string() + " render " + material.string() + " --light 0.5,0,0.866 -o " +
                                    (dir / "truth.png").string(),
                                &out),
            0)
      << out;
  EXPECT_NE(out.find("rendered " + std::string(kTruthModel)), std::string::npos) << out;
  const core::ImageInfo info = core::ReadImageInfo(dir / "truth.png");
  EXPECT_EQ(info.width, 96);
  EXPECT_EQ(info.height, 64);
  // Calibrated with the truth, the capture set and the truth material agree up to what the
  // fit's model of the rig leaves out (the LEDs' inverse-square falloff across the sample) and
  // the frames' quantisation.
  fs::copy_file(sim / "truth/calibration.json", sim / "capture/calibration.json");
  fs::copy_file(sim / "truth/flat_field.exr", sim / "capture/flat_field.exr");
  const fs::path report = dir / "eval.json";
  ASSERT_EQ(testing::RunCommand(photorig.string() + " eval " + material.string() + " " + (sim / "capture").string() +
                                    " --report " + report.string(),
                                &out),
            0)
      << out;
  const nlohmann::json j = nlohmann::json::parse(core::ReadFile(report));
  const double rel = j.at("overall").at("rel_mse").get<double>();
  std::printf("eval of the truth on its own capture: rel MSE %.4f%%\n", 100 * rel);
  EXPECT_LT(rel, 0.02);  // 0.82 % when written; 58 % when the truth was in the true kd's units
  EXPECT_EQ(j.at("per_light").size(), 3u);
}

}  // namespace
}  // namespace photorig::sim
