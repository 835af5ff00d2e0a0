// photorigd's log lines: a timestamp, the program and the level on a terminal or in a file; the
// journal's "<N>" priority prefix (and nothing the journal adds itself) when stderr is the
// journal stream that JOURNAL_STREAM names; every line of a message prefixed.

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <fstream>
#include <regex>
#include <sstream>

#include "core/fs.h"
#include "tests/testing/testing.h"

namespace photorig {
namespace {

namespace fs = std::filesystem;

std::string Photorigd() { return (testing::BinDir() / "photorigd").string(); }

// Runs photorigd with a rig that does not exist (it logs the error and exits 2), stderr to
// `log`, and `env` before it; returns the log's text.
std::string RunFailing(const fs::path& log, const std::string& env) {
  std::string out;
  // A shell of its own: RunCommand sends the command's stderr to its output.
  const int rc = testing::RunCommand("sh -c '" + env + " " + Photorigd() +
                                         " --rig /nonexistent/rig.yaml --backend replay --socket " +
                                         (log.parent_path() / "s.sock").string() + " 2>>" + log.string() + "'",
                                     &out);
  EXPECT_EQ(rc, 2) << out;
  return core::ReadFile(log);
}

TEST(DaemonLog, TimestampProgramAndLevelOutsideTheJournal) {
  testing::TempDir dir;
  const std::string text = RunFailing(dir / "plain.log", "env -u JOURNAL_STREAM");
  std::printf("%s", text.c_str());
  const std::regex line(R"(^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d\.\d{3} photorigd error: \S.*)");
  std::istringstream lines(text);
  std::string l;
  int n = 0;
  while (std::getline(lines, l)) {
    EXPECT_TRUE(std::regex_match(l, line)) << "'" << l << "'";
    EXPECT_EQ(l.find("photorig info:"), std::string::npos) << l;
    EXPECT_EQ(l.find("photorigd: "), std::string::npos) << "no program name inside the message: " << l;
    ++n;
  }
  EXPECT_GE(n, 1);
  EXPECT_NE(text.find("/nonexistent/rig.yaml"), std::string::npos) << text;
}

TEST(DaemonLog, JournalPriorityPrefixWhenStderrIsTheJournalStream) {
  testing::TempDir dir;
  const fs::path log = dir / "journal.log";
  testing::WriteText(log, "");
  struct stat st {};
  ASSERT_EQ(stat(log.c_str(), &st), 0);
  // What systemd sets for a unit with StandardError=journal: the stream's device and inode.
  const std::string stream = std::to_string(st.st_dev) + ":" + std::to_string(st.st_ino);
  const std::string text = RunFailing(log, "env JOURNAL_STREAM=" + stream);
  std::printf("%s", text.c_str());
  std::istringstream lines(text);
  std::string l;
  int n = 0;
  while (std::getline(lines, l)) {
    EXPECT_EQ(l.rfind("<3>", 0), 0u) << "error priority prefix: '" << l << "'";
    EXPECT_FALSE(std::regex_search(l, std::regex(R"(\d\d:\d\d:\d\d)"))) << "the journal stamps the time: " << l;
    ++n;
  }
  EXPECT_GE(n, 1);
  // Inherited by a process whose stderr is somewhere else (a file of its own): plain lines.
  const std::string other = RunFailing(dir / "other.log", "env JOURNAL_STREAM=" + stream + "0");
  EXPECT_NE(other.find(" photorigd error: "), std::string::npos) << other;
  EXPECT_EQ(other.find("<3>"), std::string::npos) << other;
}

}  // namespace
}  // namespace photorig
