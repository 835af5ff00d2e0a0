// Replays tests/fuzz/corpus/daemon_protocol/ through the photorigd protocol target
// (fuzz_daemon.cpp) in the default suite; a crash or an exception fails the test.
#include <gtest/gtest.h>

#include "tests/fuzz/fuzz_daemon.h"
#include "tests/fuzz/replay.h"

namespace photorig::fuzz {
namespace {

TEST(CorpusReplay, DaemonProtocol) { Replay("daemon_protocol", FuzzDaemonProtocol, 10); }

}  // namespace
}  // namespace photorig::fuzz
