// The one HDR merge (core/hdr.h): the rule on known values, and that it is the better
// estimator — lower variance than either rule it replaced — on a noisy linear sensor.

#include "core/hdr.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace photorig::core {
namespace {

Image Pixel(float v) {
  Image im(1, 1, 1);
  im.at(0, 0) = v;
  return im;
}

TEST(Hdr, SumsTheUnsaturatedBracketsOverTheirExposures) {
  // 0.02 @ 1000 and 0.09 @ 4000: (0.02 + 0.09) / 5000 per µs, × 1000.
  std::vector<Image> b;
  b.push_back(Pixel(0.02f));
  b.push_back(Pixel(0.09f));
  EXPECT_NEAR(MergeHdr(b, {1000, 4000}, 0, 0.98).at(0, 0), 0.022, 1e-7);
  EXPECT_NEAR(MergeHdr(b, {1000, 4000}, 1, 0.98).at(0, 0), 0.088, 1e-7);
  // The long bracket saturated: the short one alone.
  b[1] = Pixel(0.99f);
  EXPECT_NEAR(MergeHdr(b, {1000, 4000}, 0, 0.98).at(0, 0), 0.02, 1e-7);
  // Every bracket saturated: the shortest, scaled.
  b[0] = Pixel(1.0f);
  EXPECT_NEAR(MergeHdr(b, {1000, 4000}, 1, 0.98).at(0, 0), 4.0, 1e-6);
  // One bracket: scaled to the reference only.
  std::vector<Image> one;
  one.push_back(Pixel(0.5f));
  EXPECT_EQ(MergeHdr(one, {2000}, 0, 0.98).at(0, 0), 0.5f);
}

// Brackets of one radiance on a sensor with shot and read noise (4000 e- full well, 3 e-
// rms): the merge's error against the truth, compared with the two rules it replaced.
TEST(Hdr, HasLessNoiseThanTheLongestBracketOrAHatWeight) {
  const std::vector<double> exposures = {1000, 4000};
  std::mt19937_64 rng(7);
  std::normal_distribution<double> z(0, 1);
  const double full_well = 4000, read = 3;
  auto expose = [&](double value) {
    const double e = value * full_well;
    return std::clamp(value + z(rng) * std::sqrt(e + read * read) / full_well, 0.0, 1.0);
  };
  // Value per µs: the long bracket at 8%, 40%, 80%, 90% of full scale. Below half scale the
  // hat weight is proportional to the value, so to the exposure, as the sum's: they tie there.
  for (double radiance : {0.02e-3, 0.1e-3, 0.2e-3, 0.225e-3}) {
    double err_sum = 0, err_longest = 0, err_hat = 0;
    const int n = 20000;
    for (int k = 0; k < n; ++k) {
      std::vector<Image> b;
      for (double t : exposures) b.push_back(Pixel(static_cast<float>(expose(radiance * t))));
      const double truth = radiance * 1000;
      const double v0 = b[0].at(0, 0), v1 = b[1].at(0, 0);
      err_sum += std::pow(MergeHdr(b, exposures, 0, 0.98).at(0, 0) - truth, 2);
      err_longest += std::pow(v1 / 4 - truth, 2);
      const double w0 = std::max(1e-3, std::min(v0, 1 - v0)), w1 = std::max(1e-3, std::min(v1, 1 - v1));
      err_hat += std::pow((w0 * v0 + w1 * v1 / 4) / (w0 + w1) - truth, 2);
    }
    if (radiance * 4000 > 0.5) {
      EXPECT_LT(err_sum, 0.9 * err_hat) << radiance;
    }
    EXPECT_LT(err_sum, 0.95 * err_longest) << radiance;
  }
}

}  // namespace
}  // namespace photorig::core
