// Issue 15 item 9: the calibrated flat field is applied by the fit. The simulator renders
// radial vignetting (25% at the corners) and writes the flat field it used; a uniform matte
// sample fitted with it comes out flat, without it darker toward the corners.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "core/fs.h"
#include "core/image_io.h"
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
  // The sample covers the middle of the frame, where the simulator's vignetting (25 % at the
  // corners) is ~1-2 %: the spread is dominated by other effects and is reported, not judged
  // (measured: outer/inner 0.995 without, 1.006 with; CV 3.5 % both). What is judged: the
  // fitted albedo is the uncorrected one divided by the flat field, pixel by pixel, in memory
  // and streaming alike.
  const core::Image flat = core::ReadImage(capture / "flat_field.exr", {core::ReadOptions::Decode::kLinear, 1});
  float flat_max = 0;
  for (std::size_t i = 0; i < flat.size(); ++i) flat_max = std::max(flat_max, flat.data()[i]);
  const core::Material mw = core::ReadMaterial(dir / "with.exr"), ms = core::ReadMaterial(dir / "stream.exr");
  const core::Material mo = core::ReadMaterial(dir / "without.exr");
  const int a = mw.RequireChannel("albedo.G"), mk = mw.RequireChannel("mask");
  int64_t n = 0;
  double worst = 0, worst_stream = 0, min_flat = 1;
  for (int y = 0; y < mw.height(); ++y)
    for (int x = 0; x < mw.width(); ++x) {
      if (mw.at(x, y, mk) <= 0.5 || !(mo.at(x, y, a) > 0.05)) continue;
      const double f = flat.at(x, y) / flat_max;
      min_flat = std::min(min_flat, f);
      worst = std::max(worst, std::abs(mw.at(x, y, a) * f / mo.at(x, y, a) - 1));
      worst_stream = std::max(worst_stream, std::abs(ms.at(x, y, a) * f / mo.at(x, y, a) - 1));
      ++n;
    }
  std::printf(
      "%lld sample pixels, flat field down to %.4f there; worst |with * flat / without - 1| %.2e (streaming %.2e)\n",
      static_cast<long long>(n), min_flat, worst, worst_stream);
  EXPECT_GT(n, 1000);
  EXPECT_LT(min_flat, 0.995);  // there is vignetting to correct on the sample
  EXPECT_LT(worst, 2e-3);
  EXPECT_LT(worst_stream, 2e-3);
  EXPECT_LT(std::abs(with.outer_over_inner - stream.outer_over_inner), 2e-3);
}

}  // namespace
}  // namespace photorig
