// ReLight's .dome / .relight as light sources, EXIF focal fields, and the folder data sets
// they make (core::OpenDataset): round trips and bad input naming the file and what was expected.
#include "core/relight_files.h"

#include <gtest/gtest.h>

#include "core/dataset.h"
#include "core/exif.h"
#include "core/image_io.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

using testing::ExpectInputError;
using testing::TempDir;
using testing::WriteText;

void WriteFrames(const TempDir& dir, int count, int width = 8, int height = 6) {
  for (int k = 0; k < count; ++k) {
    Image im(width, height, 3, 0.1f * (k + 1));
    WriteOptions wo;
    wo.bits = 8;
    WriteImage(dir / ("img_" + std::to_string(k) + ".png"), im.view(), wo);
  }
}

TEST(RelightDome, RoundTripAndOpensAsAFolder) {
  TempDir dir;
  WriteFrames(dir, 3);
  RelightDome dome;
  dome.configuration = "lights3d";
  dome.directions = {{0, 0, 1}, {0.6, 0, 0.8}, {0, -0.6, 0.8}};
  dome.positions_mm = {{0, 0, 100}, {60, 0, 80}, {0, -60, 80}};
  dome.dome_diameter_mm = 200;
  WriteRelightDome(dir / "lights.dome", dome);
  const RelightDome back = ReadRelightDome(dir / "lights.dome");
  ASSERT_EQ(back.directions.size(), 3u);
  EXPECT_EQ(back.configuration, "lights3d");
  EXPECT_NEAR((back.directions[1] - dome.directions[1]).norm(), 0, 1e-6);
  EXPECT_NEAR((back.positions_mm[2] - dome.positions_mm[2]).norm(), 0, 1e-6);
  const Dataset d = OpenDataset(dir.path());
  EXPECT_EQ(d.format, DatasetFormat::kRelight);
  ASSERT_EQ(d.size(), 3);
  EXPECT_EQ(d.images[1].filename(), "img_1.png");
  EXPECT_NEAR(d.lights.lights[1].direction_in_sample.x(), 0.6, 1e-6);
}

TEST(RelightDome, WrongCountsAndTypesNameTheFileAndKey) {
  TempDir dir;
  WriteFrames(dir, 3);
  WriteText(dir / "a.dome", R"({"lightConfiguration": "directional", "directions": [{"x": 0, "y": 0, "z": 1}]})");
  ExpectInputError([&] { OpenDataset(dir.path()); }, {"a.dome", "1 light directions", "3 images"});
  WriteText(dir / "a.dome", R"({"directions": [{"x": 0, "y": "up", "z": 1}]})");
  ExpectInputError([&] { ReadRelightDome(dir / "a.dome"); }, {"a.dome", "directions/0/y"});
  WriteText(dir / "a.dome", R"({"directions": [{"x": 0, "y": 0, "z": 0}]})");
  ExpectInputError([&] { ReadRelightDome(dir / "a.dome"); }, {"a.dome", "non-zero direction"});
  WriteText(dir / "a.dome", R"({"lightConfiguration": "lights3d", "directions": [{"x": 0, "y": 0, "z": 1}],
                               "positions3d": []})");
  ExpectInputError([&] { ReadRelightDome(dir / "a.dome"); }, {"a.dome", "positions3d", "1 positions"});
  WriteText(dir / "a.dome", R"({"lightConfiguration": "laser", "directions": [{"x": 0, "y": 0, "z": 1}]})");
  ExpectInputError([&] { ReadRelightDome(dir / "a.dome"); }, {"a.dome", "lightConfiguration", "directional"});
  WriteText(dir / "a.dome", R"([1, 2])");
  ExpectInputError([&] { ReadRelightDome(dir / "a.dome"); }, {"a.dome", "JSON object"});
}

TEST(RelightProject, ImagesAndDirectionsAndBadInput) {
  TempDir dir;
  WriteFrames(dir, 2);
  WriteText(dir / ".relight", R"({"images": [
      {"filename": "img_0.png", "skip": false, "direction": {"x": 0, "y": 0, "z": 2}},
      {"filename": "img_1.png", "skip": false, "direction": {"x": 1, "y": 0, "z": 1}}]})");
  const Dataset d = OpenDataset(dir.path());
  EXPECT_EQ(d.format, DatasetFormat::kRelight);
  ASSERT_EQ(d.size(), 2);
  EXPECT_NEAR(d.lights.lights[0].direction_in_sample.z(), 1, 1e-9);
  EXPECT_NEAR(d.lights.lights[1].direction_in_sample.x(), std::sqrt(0.5), 1e-9);
  WriteText(dir / ".relight", R"({"images": [{"filename": 3, "direction": {"x": 0, "y": 0, "z": 1}}]})");
  ExpectInputError([&] { OpenDataset(dir.path()); }, {".relight", "images/0/filename"});
  WriteText(dir / ".relight", R"({"images": [{"filename": "img_0.png", "direction": {"x": 0, "y": 0, "z": 0}}]})");
  ExpectInputError([&] { OpenDataset(dir.path()); }, {".relight", "images/0/direction", "non-zero"});
  WriteText(dir / ".relight", R"({"images": []})");
  ExpectInputError([&] { OpenDataset(dir.path()); }, {".relight", "at least one image"});
  WriteText(dir / ".relight", R"({"images": [{"filename": "nope.png", "direction": {"x": 0, "y": 0, "z": 1}}]})");
  ExpectInputError([&] { OpenDataset(dir.path()); }, {".relight", "nope.png", "not found"});
}

TEST(Exif, FocalRoundTripThroughAJpeg) {
  TempDir dir;
  Image im(64, 48, 3, 0.5f);
  WriteOptions wo;
  wo.bits = 8;
  WriteImage(dir / "a.jpg", im.view(), wo);
  EXPECT_FALSE(ReadExifFocal(dir / "a.jpg").has_value() && ReadExifFocal(dir / "a.jpg")->focal_mm > 0);
  WriteExifFocal(dir / "a.jpg", 24.5, 250, 64);
  const auto f = ReadExifFocal(dir / "a.jpg");
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(f->focal_mm, 24.5, 1e-4);
  EXPECT_NEAR(f->focal_plane_x_res, 250, 1e-4);
  EXPECT_EQ(f->focal_plane_unit, 4);
  EXPECT_NEAR(f->FocalPixels(64), 24.5 * 250, 1e-2);
  EXPECT_NEAR(f->FocalPixels(32), 24.5 * 125, 1e-2);  // a half-size copy
  // Still a readable JPEG.
  const Image back = ReadImage(dir / "a.jpg");
  EXPECT_EQ(back.width(), 64);
  ExpectInputError([&] { WriteExifFocal(dir / "x.png", 1, 1, 1); }, {"x.png"});
}

TEST(Dataset, RoiLimitsTheMaskAndIsChecked) {
  TempDir dir;
  WriteFrames(dir, 2);
  WriteText(dir / "a.lp", "2\nimg_0.png 0 0 1\nimg_1.png 1 0 1\n");
  Dataset d = OpenDataset(dir.path());
  d.roi = std::array<int, 4>{2, 1, 3, 2};
  const std::vector<uint8_t> m = LoadMask(d);
  int on = 0;
  for (uint8_t v : m) on += v;
  EXPECT_EQ(on, 6);
  EXPECT_EQ(m[1 * 8 + 2], 1);
  EXPECT_EQ(m[0], 0);
  d.roi = std::array<int, 4>{6, 0, 5, 2};
  ExpectInputError([&] { LoadMask(d); }, {"--roi", "inside the 8x6"});
}

}  // namespace
}  // namespace photorig::core
