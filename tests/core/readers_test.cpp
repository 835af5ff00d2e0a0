// Readers for peers' formats (.lp, DiLiGenT) and photorig's capture set: good inputs are
// read, every malformed one names the file, line or key, and what was expected.
#include <gtest/gtest.h>

#include <sstream>

#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/exr_check.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "core/material_writer.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

namespace fs = std::filesystem;
using testing::ExpectInputError;

void WritePng(const fs::path& p, int w = 8, int h = 6, float v = 0.5f) {
  fs::create_directories(p.parent_path());
  Image im(w, h, 3, v);
  WriteImage(p, im.view(), {.bits = 16});
}

class LpTest : public ::testing::Test {
 protected:
  void SetUp() override {
    WritePng(dir_ / "img a.png");
    WritePng(dir_ / "sub" / "b.png");
    WritePng(dir_ / "c.png");
  }
  testing::TempDir dir_;
};

TEST_F(LpTest, ReadsCrlfCommentsBlanksSpacesAndRelativePaths) {
  testing::WriteText(
      dir_ / "set.lp",
      "# a comment\r\n3\r\n\r\nimg a.png 0 0 2\r\n  sub/b.png\t0.5 0.5 0.7071 \r\n# x\r\nc.png -1 0 1e-0\r\n");
  const Dataset d = OpenDataset(dir_.path());
  EXPECT_EQ(d.format, DatasetFormat::kLp);
  ASSERT_EQ(d.size(), 3);
  EXPECT_EQ(d.images[0].filename(), "img a.png");
  EXPECT_EQ(d.images[1].filename(), "b.png");
  EXPECT_NEAR(d.lights.lights[0].direction_in_sample.z(), 1.0, 1e-12);  // normalised
  EXPECT_NEAR(d.lights.lights[2].direction_in_sample.x(), -std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(d.lights.ElevationDegrees(2), 45.0, 1e-9);
  EXPECT_EQ(d.info.width, 8);
  EXPECT_FALSE(d.mask.has_value());
}

TEST_F(LpTest, WriterRoundTrips) {
  std::vector<LpEntry> entries = {{"img a.png", {0, 0, 3}, 0}, {"c.png", {1, 1, 1}, 0}};
  WriteLp(dir_ / "out.lp", entries);
  const auto back = ReadLp(dir_ / "out.lp");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[0].file, "img a.png");
  EXPECT_NEAR(back[1].direction.x(), 1 / std::sqrt(3.0), 1e-8);
  EXPECT_EQ(back[1].line, 3);
}

TEST_F(LpTest, CountDisagreesWithLines) {
  testing::WriteText(dir_ / "set.lp", "4\nimg a.png 0 0 1\nc.png 0 0 1\n");
  ExpectInputError([&] { OpenDataset(dir_ / "set.lp"); }, {"set.lp:1", "count says 4", "2 light lines"});
}

TEST_F(LpTest, NonNumericValue) {
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 1\nc.png 0 x 1\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:3", "expected a number", "'x'"});
}

TEST_F(LpTest, NonFiniteValue) {
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 1\nc.png nan 0 1\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:3", "finite"});
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 inf\nc.png 0 0 1\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:2", "finite"});
}

TEST_F(LpTest, ZeroVector) {
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 1\nc.png 0 0 0\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:3", "zero light vector"});
}

TEST_F(LpTest, TooFewFieldsAndBadCount) {
  testing::WriteText(dir_ / "set.lp", "1\nc.png 0 1\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:2", "'file lx ly lz'"});
  testing::WriteText(dir_ / "set.lp", "two\nc.png 0 0 1\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:1", "image count"});
  testing::WriteText(dir_ / "set.lp", "1.5\nc.png 0 0 1\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp:1", "positive integer"});
  testing::WriteText(dir_ / "set.lp", "\n# nothing\n");
  ExpectInputError([&] { ReadLp(dir_ / "set.lp"); }, {"set.lp", "empty"});
}

TEST_F(LpTest, MissingImage) {
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 1\nnothere.png 0 0 1\n");
  ExpectInputError([&] { OpenDataset(dir_ / "set.lp"); }, {"set.lp:3", "nothere.png", "not found"});
}

TEST_F(LpTest, UnreadableImage) {
  testing::WriteText(dir_ / "junk.png", "not an image");
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 1\njunk.png 0 0 1\n");
  ExpectInputError([&] { OpenDataset(dir_ / "set.lp"); }, {"junk.png", "not a readable image"});
}

TEST_F(LpTest, MismatchedImageSizes) {
  WritePng(dir_ / "big.png", 9, 6);
  testing::WriteText(dir_ / "set.lp", "2\nimg a.png 0 0 1\nbig.png 0 0 1\n");
  ExpectInputError([&] { OpenDataset(dir_ / "set.lp"); }, {"big.png", "9x6", "8x6", "one size"});
}

TEST_F(LpTest, MaskBesideImagesIsFound) {
  WritePng(dir_ / "thing.mask.png", 8, 6, 1.0f);
  testing::WriteText(dir_ / "set.lp", "1\nc.png 0 0 1\n");
  const Dataset d = OpenDataset(dir_.path());
  ASSERT_TRUE(d.mask.has_value());
  EXPECT_EQ(d.mask->filename(), "thing.mask.png");
  const auto mask = LoadMask(d);
  EXPECT_EQ(mask.size(), 48u);
  EXPECT_EQ(mask[0], 1);
}

TEST_F(LpTest, FolderWithoutDescriptor) {
  testing::TempDir empty;
  ExpectInputError([&] { OpenDataset(empty.path()); }, {"not a data set", "capture.json", ".lp"});
  ExpectInputError([&] { OpenDataset(empty / "nope"); }, {"nope", "no such file"});
}

class DiligentTest : public ::testing::Test {
 protected:
  void SetUp() override {
    WritePng(dir_ / "001.png");
    WritePng(dir_ / "002.png");
    WritePng(dir_ / "mask.png", 8, 6, 1.0f);
    testing::WriteText(dir_ / "filenames.txt", "001.png\n002.png\n");
    testing::WriteText(dir_ / "light_directions.txt", "0 0 1\n0.6 0 0.8\n");
    testing::WriteText(dir_ / "light_intensities.txt", "1 2 3\n1 1 1\n");
  }
  testing::TempDir dir_;
};

TEST_F(DiligentTest, ReadsAndPrefersDiligentOverLp) {
  testing::WriteText(dir_ / "derived.lp", "2\n001.png 0 0 1\n002.png 0 0 1\n");
  const Dataset d = OpenDataset(dir_.path());
  EXPECT_EQ(d.format, DatasetFormat::kDiligent);
  EXPECT_TRUE(d.has_intensities);
  EXPECT_FLOAT_EQ(d.lights.lights[0].intensity.z(), 3.0f);
  EXPECT_NEAR(d.lights.lights[1].direction_in_sample.x(), 0.6, 1e-12);
  EXPECT_TRUE(d.mask.has_value());
}

TEST_F(DiligentTest, CountMismatch) {
  testing::WriteText(dir_ / "light_directions.txt", "0 0 1\n");
  ExpectInputError([&] { OpenDataset(dir_.path()); }, {"light_directions.txt", "1 light directions", "lists 2"});
}

TEST_F(DiligentTest, BadIntensityLine) {
  testing::WriteText(dir_ / "light_intensities.txt", "1 2 3\n1 -1 1\n");
  ExpectInputError([&] { OpenDataset(dir_.path()); }, {"light_intensities.txt:2", "negative"});
  testing::WriteText(dir_ / "light_intensities.txt", "1 2 3\n1 1\n");
  ExpectInputError([&] { OpenDataset(dir_.path()); }, {"light_intensities.txt:2", "expected 3 numbers"});
}

TEST_F(DiligentTest, ZeroDirectionAndMissingImage) {
  testing::WriteText(dir_ / "light_directions.txt", "0 0 1\n0 0 0\n");
  ExpectInputError([&] { OpenDataset(dir_.path()); }, {"light_directions.txt:2", "zero vector"});
  testing::WriteText(dir_ / "light_directions.txt", "0 0 1\n0 0 1\n");
  testing::WriteText(dir_ / "filenames.txt", "001.png\n003.png\n");
  ExpectInputError([&] { OpenDataset(dir_.path()); }, {"filenames.txt:2", "003.png", "not found"});
}

TEST_F(DiligentTest, MaskOfWrongSize) {
  WritePng(dir_ / "mask.png", 4, 4, 1.0f);
  ExpectInputError([&] { OpenDataset(dir_.path()); }, {"mask.png", "4x4", "8x6"});
}

// An EXR header whose attribute declares more bytes than the file holds (found by the fuzzer:
// OpenEXR allocated the declared 1.6 GB for a 1 KB file) is refused before OpenEXR or
// OpenImageIO sees it, by every reader, with the attribute named.
TEST(ExrCheckTest, AttributeLargerThanTheFileIsRefusedByEveryReader) {
  testing::TempDir dir;
  std::string bytes("\x76\x2f\x31\x01\x02\x00\x00\x00", 8);
  bytes += std::string("channels\0chlist\0", 16);
  const uint32_t n = 1633944320u;  // 1.6 GB
  for (int i = 0; i < 4; ++i) bytes.push_back(char((n >> (8 * i)) & 0xff));
  bytes += std::string(64, '\0');
  const fs::path path = dir / "huge.exr";
  WriteFileAtomic(path, bytes);
  std::istringstream in(bytes);
  std::string why;
  EXPECT_FALSE(ExrAttributesFit(in, bytes.size(), &why));
  EXPECT_NE(why.find("channels"), std::string::npos) << why;
  ExpectInputError([&] { ReadMaterial(path); }, {"huge.exr", "channels", "1633944320"});
  ExpectInputError([&] { ReadImage(path); }, {"huge.exr", "channels"});
  ExpectInputError([&] { MaterialRowReader(path, {"mask"}); }, {"huge.exr", "channels"});
}

TEST(ExrCheckTest, WrittenMaterialsAndOtherFilesPass) {
  testing::TempDir dir;
  Material m(5, 3, {"mask", "albedo.r"});
  m.model = "lambert";
  m.provenance = {{"tool", "test"}, {"note", std::string(5000, 'x')}};  // a long attribute
  WriteMaterial(dir / "m.exr", m);
  EXPECT_NO_THROW(CheckExrHeader(dir / "m.exr"));
  EXPECT_EQ(ReadMaterial(dir / "m.exr").width(), 5);
  WriteFileAtomic(dir / "not.exr", "plain text");
  EXPECT_NO_THROW(CheckExrHeader(dir / "not.exr"));  // not EXR: the reader judges it
}

}  // namespace
}  // namespace photorig::core
