// Replays every file of tests/fuzz/corpus/<target>/ through its fuzz target (default suite).
// Seeds are the interesting inputs: good files, each malformed case, and crashers found by
// fuzzing (kept as regressions). A crash or an unexpected exception fails the test.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>

#include "tests/fuzz/fuzz_targets.h"

namespace photorig::fuzz {
namespace {

namespace fs = std::filesystem;

fs::path CorpusDir(const std::string& target) {
  const char* src = std::getenv("PHOTORIG_SOURCE_DIR");
  return fs::path(src ? src : ".") / "tests" / "fuzz" / "corpus" / target;
}

void Replay(const std::string& target, const std::function<int(std::string_view)>& fn) {
  const fs::path dir = CorpusDir(target);
  ASSERT_TRUE(fs::is_directory(dir)) << dir;
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    SCOPED_TRACE(e.path().string());
    EXPECT_NO_THROW(fn(s.str()));
    ++files;
  }
  EXPECT_GE(files, 3) << "corpus for " << target << " is too small";
}

TEST(CorpusReplay, Lp) { Replay("lp", FuzzLp); }
TEST(CorpusReplay, CaptureJson) { Replay("capture_json", FuzzCaptureJson); }
TEST(CorpusReplay, CalibrationJson) { Replay("calibration_json", FuzzCalibrationJson); }
TEST(CorpusReplay, VectorLines) { Replay("vector_lines", FuzzVectorLines); }
TEST(CorpusReplay, RigYaml) { Replay("rig_yaml", FuzzRigYaml); }
TEST(CorpusReplay, MaterialHeader) { Replay("material_header", FuzzMaterialHeader); }
TEST(CorpusReplay, MaterialExr) { Replay("material_exr", FuzzMaterialExr); }
TEST(CorpusReplay, PngInflate) { Replay("png_inflate", FuzzPngInflate); }
TEST(CorpusReplay, ImageFile) { Replay("image_file", FuzzImageFile); }
#ifdef PHOTORIG_FUZZ_MODULE_TARGETS
TEST(CorpusReplay, SimMaterial) { Replay("sim_material", FuzzSimMaterial); }
TEST(CorpusReplay, BoardJson) { Replay("board_json", FuzzBoardJson); }
TEST(CorpusReplay, Recording) { Replay("recording", FuzzRecording); }
#endif

}  // namespace
}  // namespace photorig::fuzz
