#pragma once
// The one test for a path that a file names relative to its own folder (a capture set's frame,
// a recording's frame): readers refuse anything else, so that what a file names stays inside
// its folder.

#include <filesystem>
#include <string_view>

namespace photorig::core {

// True for a non-empty relative path without a ".." component.
inline bool IsSafeRelativePath(std::string_view p) {
  if (p.empty()) return false;
  const std::filesystem::path path(p);
  if (path.is_absolute()) return false;
  for (const auto& part : path) {
    if (part == "..") return false;
  }
  return true;
}

}  // namespace photorig::core
