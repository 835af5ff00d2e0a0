// The local runner against a stand-in for the photorig executable (a shell script that logs
// each command, records how many run at once, writes the outputs a step writes and fails on
// inputs named "bad*"), so scheduling, records and reruns are checked in milliseconds. The
// real executable runs batches in tests/batch/batch_e2e.sh and the Slurm test.
#include "batch/runner.h"

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "tests/testing/testing.h"

namespace photorig::batch {
namespace {

namespace fs = std::filesystem;
using photorig::testing::TempDir;
using photorig::testing::WriteText;

constexpr const char* kStandIn = R"(#!/bin/sh
# argv: STEP INPUT -o OUT ...
log="$STANDIN_LOG"
echo "$*" >> "$log/commands"
mkdir "$log/running/$$"
ls "$log/running" | wc -l >> "$log/concurrency"
sleep "${STANDIN_SLEEP:-0.05}"
rmdir "$log/running/$$"
case "$2" in */bad*) echo "cannot read $2" >&2; exit 3;; esac
case "$1" in
  fit) echo exr > "$4"; echo '{"model": "lambert", "metrics": {"fit": {"rel_mse": 0.01}, "held_out": {"samples": 0}}}' > material.report.json;;
  calibrate) echo '{}' > "$4";;
  export) mkdir -p "$4";;
esac
)";

class RunnerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir_ / "log/running");
    WriteText(dir_ / "photorig", kStandIn);
    chmod((dir_ / "photorig").c_str(), 0755);
    setenv("STANDIN_LOG", (dir_ / "log").c_str(), 1);
    options_.photorig = dir_ / "photorig";
    options_.log = [](const std::string&) {};
  }
  Manifest Make(const std::vector<std::string>& inputs, const std::string& fit_options = "{}") {
    std::string text =
        "format: photorig.batch/1\noutput: out\ndefaults:\n  steps: [fit, export]\n  fit: " + fit_options +
        "\nentries:\n";
    for (const auto& in : inputs) {
      fs::create_directories(dir_ / in);
      text += "  - " + in + "\n";
    }
    return ParseManifest(text, dir_ / "m.yaml", [](Step, const std::string&) { return std::string(); });
  }
  int MaxConcurrency() {
    std::ifstream in(dir_ / "log/concurrency");
    int best = 0;
    for (int n; in >> n;) best = std::max(best, n);
    return best;
  }
  int Commands() {
    std::ifstream in(dir_ / "log/commands");
    int n = 0;
    for (std::string line; std::getline(in, line);) ++n;
    return n;
  }
  TempDir dir_;
  RunOptions options_;
};

TEST_F(RunnerTest, RunsEveryEntryRecordsAndSkipsDone) {
  const Manifest m = Make({"a", "b", "c"});
  options_.jobs = 2;
  const BatchSummary s = RunLocal(m, {10, 10, 10}, options_);
  EXPECT_EQ(s.Count(EntryResult::Status::kDone), 3);
  EXPECT_LE(MaxConcurrency(), 2);
  EXPECT_EQ(Commands(), 6);  // fit and export for each
  for (const char* name : {"a", "b", "c"}) {
    const fs::path folder = dir_.path() / "out" / name;
    EXPECT_TRUE(fs::exists(folder / "done.json")) << name;
    EXPECT_TRUE(fs::exists(folder / "material.exr")) << name;
    EXPECT_TRUE(fs::is_directory(folder / "export")) << name;
    EXPECT_FALSE(fs::exists(dir_.path() / "out" / ("." + std::string(name) + ".partial")));
    const auto done = nlohmann::json::parse(core::ReadFile(folder / "done.json"));
    EXPECT_EQ(done["figures"]["model"], "lambert");
    EXPECT_FALSE(done["figures"].contains("held_out"));  // no held-out lights: not reported as 0
  }
  const auto report = nlohmann::json::parse(core::ReadFile(dir_.path() / "out/batch-report.json"));
  EXPECT_EQ(report["done"], 3);

  // A second run does nothing; an edited entry (other options) runs again.
  const BatchSummary again = RunLocal(m, {10, 10, 10}, options_);
  EXPECT_EQ(again.Count(EntryResult::Status::kSkipped), 3);
  EXPECT_EQ(Commands(), 6);
  const BatchSummary edited = RunLocal(Make({"a", "b", "c"}, "{model: phong}"), {10, 10, 10}, options_);
  EXPECT_EQ(edited.Count(EntryResult::Status::kDone), 3);
  EXPECT_EQ(Commands(), 12);
}

TEST_F(RunnerTest, OneFailureDoesNotStopTheOthers) {
  const Manifest m = Make({"a", "bad", "c"});
  options_.jobs = 2;
  const BatchSummary s = RunLocal(m, {1, 1, 1}, options_);
  EXPECT_EQ(s.Count(EntryResult::Status::kDone), 2);
  ASSERT_EQ(s.Count(EntryResult::Status::kFailed), 1);
  const EntryResult& bad = s.entries[1];
  EXPECT_EQ(bad.status, EntryResult::Status::kFailed);
  EXPECT_NE(bad.error.find("step fit failed (exit code 3)"), std::string::npos) << bad.error;
  EXPECT_NE(bad.error.find("cannot read"), std::string::npos) << bad.error;  // the log's tail
  EXPECT_TRUE(fs::exists(dir_.path() / "out/bad/failed.json"));
  EXPECT_FALSE(fs::exists(dir_.path() / "out/bad/done.json"));
  EXPECT_FALSE(IsDone(m, m.entries[1]));
  EXPECT_EQ(Commands(), 5);  // a and c: fit + export; bad: fit only
}

TEST_F(RunnerTest, MemoryBudgetSerialisesLargeEntries) {
  const Manifest m = Make({"a", "b", "c", "d"});
  options_.jobs = 4;
  options_.memory_budget_mib = 100;
  setenv("STANDIN_SLEEP", "0.2", 1);
  const BatchSummary s = RunLocal(m, {80, 80, 500, 80}, options_);  // c alone is above the budget
  unsetenv("STANDIN_SLEEP");
  EXPECT_EQ(s.Count(EntryResult::Status::kDone), 4);
  EXPECT_EQ(MaxConcurrency(), 1);  // no two of 80 MiB fit in 100
  EXPECT_EQ(s.memory_budget_mib, 100);
}

TEST_F(RunnerTest, KilledRunLeavesOnlyAPartialThatTheNextRunReplaces) {
  const Manifest m = Make({"a"});
  // What a killed task leaves: a partial folder with half a material, and no final folder.
  const fs::path partial = dir_.path() / "out/.a.partial";
  fs::create_directories(partial);
  WriteText(partial / "material.exr", "half");
  EXPECT_FALSE(IsDone(m, m.entries[0]));
  const EntryResult r = RunEntry(m, m.entries[0], options_);
  EXPECT_EQ(r.status, EntryResult::Status::kDone);
  EXPECT_FALSE(fs::exists(partial));
  EXPECT_EQ(core::ReadFile(dir_.path() / "out/a/material.exr"), "exr\n");
}

TEST_F(RunnerTest, CommandsUseTheEntryFolderAndCalibration) {
  fs::create_directories(dir_ / "cap");
  WriteText(dir_ / "cap/capture.json", "{}");
  const Manifest m = ParseManifest("format: photorig.batch/1\nentries:\n  - input: cap\n    steps: [calibrate, fit]\n",
                                   dir_ / "m.yaml", [](Step, const std::string&) { return std::string(); });
  options_.jobs = 2;
  options_.threads_per_job = 3;
  const auto c = EntryCommands(m.entries[0], "F", options_);
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c[0][1], "calibrate");
  EXPECT_EQ(c[0][4], "F/calibration.json");
  EXPECT_EQ(c[1][1], "fit");
  const std::vector<std::string> tail(c[1].begin() + 5, c[1].end());
  EXPECT_EQ(tail, (std::vector<std::string>{"--calibration", "F/calibration.json", "--threads", "3"}));
}

TEST(RunOptions, Validation) {
  RunOptions o;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  o.photorig = "/bin/true";
  EXPECT_TRUE(o.IsValid(&why));
  o.jobs = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("jobs"), std::string::npos);
}

}  // namespace
}  // namespace photorig::batch
