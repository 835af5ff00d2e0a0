#pragma once
#include <unistd.h>

#include <string_view>

namespace photorig::fuzz {
int FuzzLp(std::string_view text);
int FuzzCaptureJson(std::string_view text);
int FuzzCalibrationJson(std::string_view text);
int FuzzVectorLines(std::string_view text);
int FuzzRigYaml(std::string_view text);
// Issue 15 item 11 / issue 16 item 7 (core).
int FuzzMaterialHeader(std::string_view text);  // photorig:params / provenance JSON
int FuzzMaterialExr(std::string_view bytes);    // an EXR file: OpenEXR's header, then ours
int FuzzPngInflate(std::string_view bytes);     // the hand-written chunk parser + unfilter
int FuzzImageFile(std::string_view bytes);      // PNG (libpng, PngInflate) / JPEG (libjpeg) paths
// fuzz_module_targets.cpp (sim, calibration, capture).
int FuzzSimMaterial(std::string_view text);  // the simulator's material JSON
int FuzzBoardJson(std::string_view text);    // photorig.board/1
int FuzzRecording(std::string_view text);    // recording.json
}  // namespace photorig::fuzz
