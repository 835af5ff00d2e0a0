// Replays every file of tests/fuzz/corpus/<target>/ through its fuzz target (default suite).
// Seeds are the interesting inputs: good files, each malformed case, and crashers found by
// fuzzing (kept as regressions). A crash or an unexpected exception fails the test.
#include <gtest/gtest.h>

#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/replay.h"

namespace photorig::fuzz {
namespace {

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
