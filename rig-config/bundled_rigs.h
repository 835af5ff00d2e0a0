#pragma once
// Internal: the example rigs of rig-config/*.yaml, compiled in (bundled_rigs.cpp is generated
// by CMake from the YAML files, so the bundled text is always the file's text).

#include <string_view>
#include <vector>

namespace photorig::rigconfig::internal {

struct BundledRig {
  std::string_view name;  // file stem, e.g. "dome-24"
  std::string_view text;  // the YAML
};

const std::vector<BundledRig>& BundledRigs();

}  // namespace photorig::rigconfig::internal
