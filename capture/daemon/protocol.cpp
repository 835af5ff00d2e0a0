#include "capture/daemon/protocol.h"

#include <cstdlib>

namespace photorig::capture {

std::filesystem::path DefaultSocketPath() {
  if (const char* x = std::getenv("XDG_RUNTIME_DIR"); x != nullptr && *x != '\0') {
    return std::filesystem::path(x) / "photorig" / "photorigd.sock";
  }
  return "/run/photorig/photorigd.sock";
}

std::filesystem::path DefaultDataRoot() {
  if (const char* x = std::getenv("XDG_DATA_HOME"); x != nullptr && *x != '\0') {
    return std::filesystem::path(x) / "photorig" / "captures";
  }
  const char* home = std::getenv("HOME");
  return std::filesystem::path(home != nullptr ? home : ".") / ".local" / "share" / "photorig" / "captures";
}

bool IsValidCaptureName(const std::string& name, std::string* why) {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (name.empty() || name.size() > 64) return fail("a capture name has 1 to 64 characters");
  if (name[0] == '.' || name[0] == '-') return fail("a capture name may not start with '.' or '-'");
  for (unsigned char c : name) {
    const bool ok =
        (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' || c == '_' || c == '-';
    if (!ok) return fail("a capture name uses only letters, digits, '.', '_' and '-'");
  }
  return true;
}

nlohmann::json ErrorReply(const std::string& cmd, const std::string& code, const std::string& message) {
  return {{"reply", cmd}, {"ok", false}, {"error", code}, {"message", message}};
}

}  // namespace photorig::capture
