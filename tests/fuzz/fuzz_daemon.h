#pragma once
// The photorigd protocol fuzz target (fuzz_daemon.cpp); kept apart from fuzz_targets.h
// because it links photorig_capture.
#include <string_view>

namespace photorig::fuzz {
int FuzzDaemonProtocol(std::string_view bytes);
}  // namespace photorig::fuzz
