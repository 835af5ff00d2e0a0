// What an output path may be (docs/formats.md, "Output paths"): every writer creates its
// temporary under an unpredictable name without following links, and refuses to replace
// anything but a regular file; CheckOutputPath refuses the data set's own files.
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <map>
#include <string>

#include "core/calibration_file.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/material.h"
#include "tests/testing/testing.h"

namespace photorig::core {
namespace {

namespace fs = std::filesystem;
using testing::ExpectInputError;

// Every name the writers used to give their temporary (".<stem>.tmp<pid>_<n><ext>") for the
// first `n` writes of this process, planted as a symbolic link to `victim`.
void PlantLinks(const fs::path& dir, const std::string& stem, const std::string& ext, const fs::path& victim) {
  for (int i = 0; i < 256; ++i)
    fs::create_symlink(victim, dir / ("." + stem + ".tmp" + std::to_string(getpid()) + "_" + std::to_string(i) + ext));
}

TEST(Outputs, PlantedLinksAtTemporaryNamesAreNeverFollowed) {
  testing::TempDir dir;
  const fs::path victim = dir / "victim.txt";
  testing::WriteText(victim, "precious");
  for (const char* ext : {".txt", ".png", ".exr", ".tif"}) PlantLinks(dir.path(), "out", ext, victim);
  WriteFileAtomic(dir / "out.txt", "text");
  Image im(8, 4, 3, 0.5f);
  WriteImage(dir / "out.png", im.view(), {.bits = 16});
  WriteImage(dir / "out.tif", im.view(), {.bits = 16});
  Material m(8, 4, {"a", "b"});
  WriteMaterial(dir / "out.exr", m);
  EXPECT_EQ(ReadFile(victim), "precious");
  EXPECT_EQ(ReadFile(dir / "out.txt"), "text");
  EXPECT_EQ(ReadImage(dir / "out.png").width(), 8);
  EXPECT_EQ(ReadMaterial(dir / "out.exr").width(), 8);
  // Nothing left behind but the outputs, the victim and the planted links.
  for (const auto& e : fs::directory_iterator(dir.path())) {
    const std::string name = e.path().filename().string();
    EXPECT_TRUE(e.is_symlink() || name.rfind("out.", 0) == 0 || name == "victim.txt") << name;
  }
}

TEST(Outputs, TemporaryNamesAreUnpredictable) {
  testing::TempDir dir;
  const AtomicFile a(dir / "m.exr");
  const AtomicFile b(dir / "m.exr");
  EXPECT_NE(a.temp_path(), b.temp_path());
  EXPECT_EQ(a.temp_path().filename(), "m.exr");  // the extension picks the library's writer
  struct stat st {};
  ASSERT_EQ(::lstat(a.temp_path().parent_path().c_str(), &st), 0);
  EXPECT_TRUE(S_ISDIR(st.st_mode));
  EXPECT_EQ(st.st_mode & 0777, 0700u);  // a private folder: nobody else can plant in it
  // ".m.tmp" and 16 random hex digits (no process id, no counter).
  const std::string name = a.temp_path().parent_path().filename().string();
  ASSERT_EQ(name.size(), std::string(".m.tmp").size() + 16) << name;
  EXPECT_EQ(name.rfind(".m.tmp", 0), 0u) << name;
  EXPECT_EQ(name.find_first_not_of("0123456789abcdef", 6), std::string::npos) << name;
}

TEST(Outputs, WritersRefuseToReplaceLinksFifosAndFolders) {
  testing::TempDir dir;
  const fs::path victim = dir / "victim.txt";
  testing::WriteText(victim, "precious");
  fs::create_symlink(victim, dir / "link.exr");
  ASSERT_EQ(::mkfifo((dir / "fifo.png").c_str(), 0600), 0);
  fs::create_directory(dir / "folder.json");
  Image im(4, 4, 3, 0.5f);
  Material m(4, 4, {"a"});
  ExpectInputError([&] { WriteMaterial(dir / "link.exr", m); }, {"link.exr", "symbolic link"});
  ExpectInputError([&] { WriteImage(dir / "link.exr", im.view(), {.bits = 32}); }, {"symbolic link"});
  ExpectInputError([&] { WriteImage(dir / "fifo.png", im.view(), {.bits = 8}); }, {"fifo.png", "FIFO"});
  ExpectInputError([&] { WriteFileAtomic(dir / "folder.json", "{}"); }, {"folder.json", "a folder"});
  EXPECT_TRUE(fs::is_symlink(dir / "link.exr"));
  EXPECT_EQ(ReadFile(victim), "precious");
  EXPECT_TRUE(fs::is_fifo(dir / "fifo.png"));
  EXPECT_TRUE(fs::is_directory(dir / "folder.json"));
}

TEST(Outputs, CheckOutputPathRefusesDevicesInputsAndMissingFolders) {
  testing::TempDir dir;
  ExpectInputError([] { CheckOutputPath("/dev/null", "-o"); }, {"/dev/null", "-o", "character device"});
  ExpectInputError([&] { CheckOutputPath(dir / "no" / "m.exr", "--report"); }, {"--report", "does not exist"});
  ExpectInputError([&] { CheckOutputPath(dir.path(), "--html"); }, {"--html", "a folder"});
  testing::WriteText(dir / "set.lp", "1\na.png 0 0 1\n");
  testing::WriteText(dir / "a.png", "x");
  fs::create_hard_link(dir / "a.png", dir / "alias.png");
  const std::vector<fs::path> inputs = {dir / "set.lp", dir / "a.png"};
  ExpectInputError([&] { CheckOutputPath(dir / "set.lp", "-o", inputs); }, {"-o", "data set's own files"});
  ExpectInputError([&] { CheckOutputPath(dir / "alias.png", "-o", inputs); }, {"data set's own files"});
  EXPECT_NO_THROW(CheckOutputPath(dir / "new.exr", "-o", inputs));
  EXPECT_NO_THROW(CheckOutputPath("relative-new.exr", "-o", inputs));
}

// --- issue 15 item 10: messages that name the real fault -----------------------------------

TEST(Readers, ANonJsonProvenanceIsBlamedOnProvenance) {
  const std::map<std::string, std::string> ok = {
      {"photorig:format", kMaterialFormat}, {"photorig:params", "{\"n\": 60}"}, {"photorig:provenance", "{}"}};
  EXPECT_EQ(ParseMaterialHeader(ok, "m.exr").params["n"], 60);
  auto bad = ok;
  bad["photorig:provenance"] = "not json";
  ExpectInputError([&] { ParseMaterialHeader(bad, "m.exr"); }, {"m.exr", "photorig:provenance", "expected a JSON"});
  try {
    ParseMaterialHeader(bad, "m.exr");
  } catch (const InputError& e) {
    EXPECT_EQ(e.location().key, "photorig:provenance");  // not photorig:params
  }
  bad = ok;
  bad["photorig:params"] = "[1, 2]";
  ExpectInputError([&] { ParseMaterialHeader(bad, "m.exr"); }, {"photorig:params", "array"});
}

TEST(Readers, ADuplicateLedIdInACalibrationIsNamed) {
  testing::TempDir dir;
  Calibration c;
  for (int id : {0, 1, 1}) {
    LedCalibration led;
    led.id = id;
    led.direction_in_sample = Eigen::Vector3d(0, 0, 1);
    c.leds.push_back(led);
  }
  WriteCalibration(dir / "calibration.json", c);
  ExpectInputError([&] { ReadCalibration(dir / "calibration.json"); },
                   {"calibration.json", "/leds/2/id", "duplicate id 1"});
}

// --- issue 15 item 9: the flat field -------------------------------------------------------

TEST(FlatField, ApplyDividesKeepsSaturationAndAveragesBlocks) {
  Image flat(4, 2, 1, 1.0f);
  flat.at(0, 0) = 0.5f;
  flat.at(1, 0) = 0.25f;
  flat.at(3, 1) = 0.0f;  // off the sample: left alone
  ImageStack stack(1, 4, 2, 3, StackStorage::kFloat);
  auto v = stack.F32(0);
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 4; ++x)
      for (int c = 0; c < 3; ++c) v.data()[(y * 4 + x) * 3 + c] = 0.2f;
  v.data()[3 * 1] = 1.0f;  // pixel (1, 0) saturated
  ApplyFlatField(flat, 0, 1, 0.995f, &stack);
  EXPECT_FLOAT_EQ(stack.Value(0, 0, 0, 0), 0.4f);
  EXPECT_GE(stack.Value(0, 1, 0, 0), 0.995f);  // still saturated
  EXPECT_FLOAT_EQ(stack.Value(0, 1, 0, 1), 0.8f);
  EXPECT_FLOAT_EQ(stack.Value(0, 2, 0, 0), 0.2f);
  EXPECT_FLOAT_EQ(stack.Value(0, 3, 1, 0), 0.2f);
  // A 2x reduced stack: pixel (0, 0) covers flat (0..1, 0..1), mean (0.5 + 0.25 + 1 + 1) / 4.
  ImageStack reduced(1, 2, 1, 3, StackStorage::kFloat);
  reduced.F32(0).data()[0] = 0.6875f;
  ApplyFlatField(flat, 0, 2, 0.995f, &reduced);
  EXPECT_FLOAT_EQ(reduced.Value(0, 0, 0, 0), 1.0f);
}

}  // namespace
}  // namespace photorig::core
