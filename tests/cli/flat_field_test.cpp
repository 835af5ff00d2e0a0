// Issue 15 item 9: the calibrated flat field is applied by the fit. The simulator renders
// radial vignetting (25% at the corners) and writes the flat field it used; a uniform matte
// sample fitted with it comes out flat, without it darker toward the corners.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/fs.h"
#include "core/material.h"
#include "tests/testing/testing.h"

namespace photorig {
namespace {

namespace fs = std::filesystem;

std::string Photorig() { return (testing::BinDir() / "photorig").string(); }

struct Spread {
  double outer_over_inner = 0;  // mean albedo of the outer third of the sample / inner third
  double cv = 0;                // std / mean over the sample
};

// Over the fitted mask: albedo.G against the distance to the image centre.
Spread AlbedoSpread(const fs::path& material) {
  const core::Material m = core::ReadMaterial(material);
  const int a = m.RequireChannel("albedo.G"), mk = m.RequireChannel("mask");
  const double cx = 0.5 * (m.width() - 1), cy = 0.5 * (m.height() - 1);
  double rmax = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x)
      if (m.at(x, y, mk) > 0.5) rmax = std::max(rmax, std::hypot(x - cx, y - cy));
  double in_sum = 0, out_sum = 0, sum = 0, sum2 = 0;
  int64_t in_n = 0, out_n = 0, n = 0;
  for (int y = 0; y < m.height(); ++y)
    for (int x = 0; x < m.width(); ++x) {
      if (m.at(x, y, mk) <= 0.5) continue;
      const double v = m.at(x, y, a), r = std::hypot(x - cx, y - cy) / rmax;
      sum += v, sum2 += v * v, ++n;
      if (r < 1.0 / 3) in_sum += v, ++in_n;
      if (r > 2.0 / 3) out_sum += v, ++out_n;
    }
  EXPECT_GT(in_n, 100);
  EXPECT_GT(out_n, 100);
  Spread s;
  s.outer_over_inner = (out_sum / out_n) / (in_sum / in_n);
  const double mean = sum / n;
  s.cv = std::sqrt(std::max(0.0, sum2 / n - mean * mean)) / mean;
  return s;
}

TEST(CliFlatField, TheFitDividesByTheCalibratedFlatField) {
  testing::TempDir dir;
  testing::WriteText(dir / "matte.json",
                     R"({"name": "uniform", "albedo_a": [0.5, 0.5, 0.5], "albedo_b": [0.5, 0.5, 0.5], "ks": [0, 0, 0],
                         "s_amplitude": 0, "height_amplitude_mm": 0})");
  const fs::path sim = dir / "sim", capture = sim / "capture";
  std::string out;
  ASSERT_EQ(testing::RunCommand(Photorig() + " simulate arc-8 -o " + sim.string() + " --material " +
                                    (dir / "matte.json").string() +
                                    " --exact --no-noise --no-recording --board-views 0 --supersampling 1 2>&1",
                                &out),
            0)
      << out;
  // The simulator's own calibration (exact geometry) and the flat field it rendered with.
  fs::copy_file(sim / "truth" / "flat_field.exr", capture / "flat_field.exr");
  nlohmann::json cal = nlohmann::json::parse(core::ReadFile(sim / "truth" / "calibration.json"));
  ASSERT_EQ(cal["flat_field"], "flat_field.exr");
  core::WriteFileAtomic(capture / "calibration.json", cal.dump(1));
  const std::string fit = Photorig() + " fit " + capture.string() + " --model lambert --normals flat --no-html";
  ASSERT_EQ(testing::RunCommand(fit + " -o " + (dir / "with.exr").string() + " 2>&1", &out), 0) << out;
  ASSERT_EQ(testing::RunCommand(fit + " --stream always -o " + (dir / "stream.exr").string() + " 2>&1", &out), 0)
      << out;
  cal.erase("flat_field");
  core::WriteFileAtomic(capture / "calibration.json", cal.dump(1));
  ASSERT_EQ(testing::RunCommand(fit + " -o " + (dir / "without.exr").string() + " 2>&1", &out), 0) << out;

  const Spread with = AlbedoSpread(dir / "with.exr");
  const Spread stream = AlbedoSpread(dir / "stream.exr");
  const Spread without = AlbedoSpread(dir / "without.exr");
  std::printf("albedo outer/inner: without %.4f, with %.4f, streaming %.4f; CV without %.4f, with %.4f\n",
              without.outer_over_inner, with.outer_over_inner, stream.outer_over_inner, without.cv, with.cv);
  // Without the flat field the vignetting shows (the corners are darker) ...
  EXPECT_LT(without.outer_over_inner, 0.97);
  // ... with it the albedo is flat, in memory and streaming alike.
  EXPECT_LT(std::abs(with.outer_over_inner - 1), std::abs(without.outer_over_inner - 1) / 3);
  EXPECT_LT(std::abs(stream.outer_over_inner - 1), std::abs(without.outer_over_inner - 1) / 3);
  EXPECT_LT(with.cv, without.cv / 2);
}

}  // namespace
}  // namespace photorig
