#pragma once
// The photorigd protocol (docs/formats.md, "Capture: daemon protocol"): JSON lines over a
// Unix stream socket. Every request is one JSON object on one line with a "cmd"; the
// daemon answers each with exactly one reply line {"reply": cmd, "ok": true|false, ...}
// ("id" echoed when given); errors carry "error" (a code) and "message". Clients that
// start, resume or watch a capture also receive event lines {"event": "progress"|"finished", ...}.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace photorig::capture {

inline constexpr const char* kProtocolVersion = "photorig.daemon/1";
inline constexpr std::size_t kMaxRequestBytes = 64 * 1024;  // longer lines get error "too_large"

// $XDG_RUNTIME_DIR/photorig/photorigd.sock, else /run/photorig/photorigd.sock.
std::filesystem::path DefaultSocketPath();
// $XDG_DATA_HOME/photorig/captures, else $HOME/.local/share/photorig/captures.
std::filesystem::path DefaultDataRoot();

// A capture name: 1-64 characters of [A-Za-z0-9._-], not starting with '.' or '-'
// (so no path separators, no "..", no hidden files, no option look-alikes).
bool IsValidCaptureName(const std::string& name, std::string* why);

nlohmann::json ErrorReply(const std::string& cmd, const std::string& code, const std::string& message);

}  // namespace photorig::capture
