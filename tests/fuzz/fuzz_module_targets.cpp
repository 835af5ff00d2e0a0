// Fuzz targets for the readers of modules above core (sim, calibration, capture): the
// simulator's material JSON, the board definition and the recording. Same contract as
// fuzz_targets.cpp: any input parses or raises core::InputError. These readers take paths,
// so each input is written to a file first.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "calibration/board.h"
#include "capture/replay/recording.h"
#include "core/error.h"
#include "sim/material.h"
#include "tests/fuzz/fuzz_targets.h"
#include "tests/fuzz/fuzz_util.h"

namespace photorig::fuzz {
namespace {}  // namespace

int FuzzSimMaterial(std::string_view text) {
  const std::filesystem::path p = AsFile(text, "material.json");
  return Guard([&] {
    const sim::MaterialSpec m = sim::LoadMaterialSpec(p.string());
    std::string why;
    if (!m.IsValid(&why)) __builtin_trap();  // what the reader returns is valid
  });
}

int FuzzBoardJson(std::string_view text) {
  const std::filesystem::path p = AsFile(text, "board.json");
  return Guard([&] {
    const calibration::TagBoard b = calibration::ReadBoard(p);
    std::string why;
    if (!b.IsValid(&why)) __builtin_trap();
  });
}

int FuzzRecording(std::string_view text) {
  const std::filesystem::path p = AsFile(text, "recording.json");
  return Guard([&] {
    const capture::Recording r = capture::ReadRecording(p.parent_path());
    (void)r;
  });
}

}  // namespace photorig::fuzz
