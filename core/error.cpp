#include "core/error.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace photorig::core {

std::string InputLocation::ToString() const {
  std::string s = file;
  if (line > 0) {
    s += ":" + std::to_string(line);
    if (column > 0) s += ":" + std::to_string(column);
  }
  if (!key.empty()) s += s.empty() ? key : " (" + key + ")";
  return s.empty() ? "<input>" : s;
}

InputError::InputError(InputLocation location, const std::string& message)
    : std::runtime_error(location.ToString() + ": " + message), location_(std::move(location)), message_(message) {}

SystemError::SystemError(int code, const std::string& what) : std::runtime_error(what), code_(code) {}

void ThrowErrno(std::string_view what, int errnum) {
  throw SystemError(errnum, std::string(what) + ": " + std::strerror(errnum));
}

void ThrowInput(const std::filesystem::path& file, int line, const std::string& message) {
  throw InputError(InputLocation{file.string(), line, 0, ""}, message);
}

namespace internal {
void CheckFailed(const char* file, int line, const char* expr, const std::string& values) {
  std::fprintf(stderr, "photorig: internal check failed at %s:%d: %s %s\n", file, line, expr, values.c_str());
  std::fflush(stderr);
  std::abort();
}
}  // namespace internal

}  // namespace photorig::core
