// Replays tests/fuzz/corpus/daemon_protocol/ through the photorigd protocol target
// (fuzz_daemon.cpp) in the default suite; a crash or an exception fails the test.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "tests/fuzz/fuzz_daemon.h"

namespace photorig::fuzz {
namespace {

namespace fs = std::filesystem;

TEST(CorpusReplay, DaemonProtocol) {
  const char* src = std::getenv("PHOTORIG_SOURCE_DIR");
  const fs::path dir = fs::path(src ? src : ".") / "tests" / "fuzz" / "corpus" / "daemon_protocol";
  ASSERT_TRUE(fs::is_directory(dir)) << dir;
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    SCOPED_TRACE(e.path().string());
    EXPECT_NO_THROW(FuzzDaemonProtocol(s.str()));
    ++files;
  }
  EXPECT_GE(files, 10) << "corpus for daemon_protocol is too small";
}

}  // namespace
}  // namespace photorig::fuzz
