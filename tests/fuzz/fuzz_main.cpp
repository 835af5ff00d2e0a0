// libFuzzer entry: PHOTORIG_FUZZ_TARGET selects which parser this binary fuzzes.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "tests/fuzz/fuzz_daemon.h"  // FuzzDaemonProtocol (linked only into its own binary)
#include "tests/fuzz/fuzz_targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return photorig::fuzz::PHOTORIG_FUZZ_TARGET(std::string_view(reinterpret_cast<const char*>(data), size));
}
