#pragma once
// What every fuzz target file uses: InputError as the expected outcome of malformed input, and
// a per-process temporary file for the readers that take a path.
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "core/error.h"

namespace photorig::fuzz {

// Runs f; a core::InputError is the expected outcome for malformed input (anything else
// escapes, and libFuzzer reports it).
template <typename F>
int Guard(F&& f) {
  try {
    f();
  } catch (const core::InputError&) {
  }
  return 0;
}

// A per-process temporary folder; `name` inside it holds the bytes.
inline std::filesystem::path AsFile(std::string_view bytes, const std::string& name) {
  static const std::filesystem::path dir = [] {
    std::filesystem::path d = std::filesystem::temp_directory_path() / ("photorig-fuzz-" + std::to_string(getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  const std::filesystem::path p = dir / name;
  std::ofstream(p, std::ios::binary | std::ios::trunc).write(bytes.data(), std::streamsize(bytes.size()));
  return p;
}

}  // namespace photorig::fuzz
