#pragma once
// Replays every file of tests/fuzz/corpus/<target>/ through a fuzz target in the default suite
// (corpus_replay.cpp, daemon_corpus_replay.cpp): a crash or an exception fails the test.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <string_view>

namespace photorig::fuzz {

inline std::filesystem::path CorpusDir(const std::string& target) {
  const char* src = std::getenv("PHOTORIG_SOURCE_DIR");
  return std::filesystem::path(src ? src : ".") / "tests" / "fuzz" / "corpus" / target;
}

// `min_files`: the corpus must hold at least this many seeds.
inline void Replay(const std::string& target, const std::function<int(std::string_view)>& fn, int min_files = 3) {
  const std::filesystem::path dir = CorpusDir(target);
  ASSERT_TRUE(std::filesystem::is_directory(dir)) << dir;
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    std::stringstream s;
    s << in.rdbuf();
    SCOPED_TRACE(e.path().string());
    EXPECT_NO_THROW(fn(s.str()));
    ++files;
  }
  EXPECT_GE(files, min_files) << "corpus for " << target << " is too small";
}

}  // namespace photorig::fuzz
