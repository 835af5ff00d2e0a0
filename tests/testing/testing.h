#pragma once
// Test helpers shared by every module's tests.

#include <gtest/gtest.h>

#include <filesystem>
#include <initializer_list>
#include <optional>
#include <string>

#include "core/error.h"

namespace photorig::testing {

// Root of the real data sets ($PHOTORIG_DATA, else ../shared/data beside the source tree).
std::filesystem::path DataRoot();

// The folder `name` under DataRoot(), or nullopt when it is absent. Tests that need it call
// GTEST_SKIP(); a binary whose every test skipped exits 77, which CTest reports as skipped.
std::optional<std::filesystem::path> FindData(const std::string& name);

// A fresh, empty directory under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// Writes text to a file (creating parent directories).
void WriteText(const std::filesystem::path& path, const std::string& text);

// Directory holding built executables (photorig, photorigd), from $PHOTORIG_BIN.
std::filesystem::path BinDir();

// Runs a shell command, capturing stdout+stderr; returns the exit status.
int RunCommand(const std::string& command, std::string* output);

// Expects f() to throw core::InputError whose message contains every fragment (a file:line,
// a key, the expected form), and says which fragment is missing otherwise.
template <typename F>
void ExpectInputError(F&& f, std::initializer_list<std::string> fragments) {
  try {
    f();
    ADD_FAILURE() << "no error raised";
  } catch (const core::InputError& e) {
    const std::string what = e.what();
    for (const auto& s : fragments) EXPECT_NE(what.find(s), std::string::npos) << "'" << s << "' not in: " << what;
  }
}

}  // namespace photorig::testing

#define PHOTORIG_REQUIRE_DATA(var, name)                                                                             \
  const auto var##_opt = ::photorig::testing::FindData(name);                                                        \
  if (!var##_opt)                                                                                                    \
    GTEST_SKIP() << "data folder '" << name << "' absent under " << ::photorig::testing::DataRoot() << "; skipping"; \
  const std::filesystem::path var = *var##_opt
