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

namespace photorig::fuzz {
namespace {

template <typename F>
int Guard(F&& f) {
  try {
    f();
  } catch (const core::InputError&) {
    // Expected for malformed input.
  }
  return 0;
}

// A per-process temporary folder; `name` inside it holds the bytes.
std::filesystem::path Write(std::string_view bytes, const std::string& name) {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d =
        std::filesystem::temp_directory_path() / ("photorig-fuzz-modules-" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::filesystem::path p = dir / name;
  std::ofstream(p, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
  return p;
}

}  // namespace

int FuzzSimMaterial(std::string_view text) {
  const std::filesystem::path p = Write(text, "material.json");
  return Guard([&] {
    const sim::MaterialSpec m = sim::LoadMaterialSpec(p.string());
    std::string why;
    if (!m.IsValid(&why)) __builtin_trap();  // what the reader returns is valid
  });
}

int FuzzBoardJson(std::string_view text) {
  const std::filesystem::path p = Write(text, "board.json");
  return Guard([&] {
    const calibration::TagBoard b = calibration::ReadBoard(p);
    std::string why;
    if (!b.IsValid(&why)) __builtin_trap();
  });
}

int FuzzRecording(std::string_view text) {
  const std::filesystem::path p = Write(text, "recording.json");
  return Guard([&] {
    const capture::Recording r = capture::ReadRecording(p.parent_path());
    (void)r;
  });
}

}  // namespace photorig::fuzz
