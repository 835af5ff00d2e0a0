// Readers on real sets from ../shared/data; each test skips when its folder is absent.
#include <gtest/gtest.h>

#include "core/dataset.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

TEST(RealData, DiligentBall) {
  PHOTORIG_REQUIRE_DATA(dir, "diligent_ball");
  const Dataset d = OpenDataset(dir);
  EXPECT_EQ(d.format, DatasetFormat::kDiligent);
  EXPECT_EQ(d.size(), 96);
  EXPECT_EQ(d.lights.size(), 96);
  EXPECT_EQ(d.info.width, 612);
  EXPECT_EQ(d.info.height, 512);
  EXPECT_EQ(d.info.bits_per_sample, 16);
  EXPECT_EQ(d.info.transfer, Transfer::kLinear);
  EXPECT_TRUE(d.has_intensities);
  ASSERT_TRUE(d.mask.has_value());
  // First light of light_directions.txt.
  EXPECT_NEAR(d.lights.lights[0].direction_in_sample.x(), -0.0635, 1e-3);
  LoadStackOptions o;
  o.indices = {0, 50};
  o.progress = false;
  const ImageStack s = LoadStack(d, o);
  EXPECT_EQ(s.count(), 2);
  EXPECT_EQ(s.storage(), StackStorage::kUInt16);
  const auto mask = LoadMask(d);
  std::size_t in = 0;
  for (auto m : mask) in += m;
  EXPECT_GT(in, mask.size() / 50);  // the ball covers about 5% of the frame
  EXPECT_LT(in, mask.size());
}

TEST(RealData, UwGreySphere) {
  PHOTORIG_REQUIRE_DATA(dir, "uw_psm_chrome");
  const Dataset d = OpenDataset(dir / "gray");
  EXPECT_EQ(d.format, DatasetFormat::kLp);
  EXPECT_EQ(d.size(), 12);
  EXPECT_EQ(d.info.bits_per_sample, 8);
  EXPECT_EQ(d.info.transfer, Transfer::kSrgb);
  ASSERT_TRUE(d.mask.has_value());
  EXPECT_EQ(d.mask->filename(), "gray.mask.png");
}

TEST(RealData, MarbleSphereLp) {
  PHOTORIG_REQUIRE_DATA(dir, "simplertidome_marble_sphere");
  OpenDatasetOptions o;
  o.check_images = false;  // 40 JPEG headers are cheap, but keep the test light
  const Dataset d = OpenDataset(dir, o);
  EXPECT_EQ(d.format, DatasetFormat::kLp);
  EXPECT_EQ(d.size(), 40);
  EXPECT_EQ(d.info.format, "jpeg");
  EXPECT_EQ(d.info.width, 2592);
}

}  // namespace
}  // namespace photorig::core
