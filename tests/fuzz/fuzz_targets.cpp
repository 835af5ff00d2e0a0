// One libFuzzer entry point per parser of user input. Built two ways:
//  - with clang -fsanitize=fuzzer (PHOTORIG_BUILD_FUZZERS=ON, tests/fuzz/run-fuzzers.sh) to fuzz;
//  - with corpus_replay.cpp as main, in the default test suite, replaying tests/fuzz/corpus/.
// The contract under test: any input either parses or raises core::InputError — never a
// crash, a CHECK, another exception type, or a NaN that slips through.
#include "tests/fuzz/fuzz_targets.h"

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"
#include "core/text_reader.h"
#include "rig-config/rig.h"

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

}  // namespace

int FuzzLp(std::string_view text) {
  return Guard([&] {
    for (const auto& e : core::ParseLp(text, "fuzz.lp")) {
      if (!e.direction.allFinite() || std::abs(e.direction.norm() - 1.0) > 1e-9) __builtin_trap();
    }
  });
}

int FuzzCaptureJson(std::string_view text) {
  return Guard([&] {
    const auto j = core::JsonReader::Parse(std::string(text), "capture.json");
    const core::CaptureSet set = core::CaptureSetFromJson(j, "capture.json");
    // A set that parsed must serialise and parse again to the same document.
    const auto again = core::CaptureSetFromJson(core::ToJson(set), "again.json");
    if (again.frames.size() != set.frames.size() || again.states.size() != set.states.size()) __builtin_trap();
  });
}

int FuzzCalibrationJson(std::string_view text) {
  return Guard([&] {
    const auto j = core::JsonReader::Parse(std::string(text), "calibration.json");
    const core::Calibration c = core::CalibrationFromJson(j, "calibration.json");
    // What parsed must serialise (no NaN reaches a file) and parse again.
    core::CalibrationFromJson(core::ToJson(c), "again.json");
    for (const auto& led : c.leds) {
      if (!led.direction_in_sample.allFinite()) __builtin_trap();
    }
  });
}

int FuzzVectorLines(std::string_view text) {
  return Guard([&] {
    for (const auto& v : core::ParseVectorLines(text, "light_directions.txt", "light direction", true)) {
      if (!v.allFinite()) __builtin_trap();
    }
    core::ParseVectorLines(text, "light_intensities.txt", "intensity", false);
  });
}

int FuzzRigYaml(std::string_view text) {
  return Guard([&] { rigconfig::ParseRig(std::string(text), "fuzz.yaml"); });
}

}  // namespace photorig::fuzz
