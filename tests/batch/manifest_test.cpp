#include "batch/manifest.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/testing/testing.h"

namespace photorig::batch {
namespace {

namespace fs = std::filesystem;
using photorig::testing::TempDir;
using photorig::testing::WriteText;

// fit knows --model and --holdout; calibrate --light-model; export --format.
std::string Check(Step step, const std::string& option) {
  const std::map<Step, std::set<std::string>> known = {
      {Step::kCalibrate, {"light-model"}}, {Step::kFit, {"model", "holdout", "threads"}}, {Step::kExport, {"format"}}};
  return known.at(step).count(option) ? "" : "'" + option + "' is not an option";
}

class ManifestTest : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(dir_ / "sets/a");
    fs::create_directories(dir_ / "sets/b");
    fs::create_directories(dir_ / "other/a");
    WriteText(dir_ / "sets/a/capture.json", "{}");
  }
  Manifest Parse(const std::string& text) { return ParseManifest(text, dir_ / "m.yaml", Check); }
  // The InputError's message and key for `text`.
  std::pair<std::string, std::string> Error(const std::string& text) {
    try {
      Parse(text);
    } catch (const core::InputError& e) {
      return {e.what(), e.location().key};
    }
    ADD_FAILURE() << "no error for:\n" << text;
    return {};
  }
  TempDir dir_;
};

TEST_F(ManifestTest, DefaultsAndEntriesMerge) {
  const Manifest m = Parse(R"(
format: photorig.batch/1
output: out
defaults:
  steps: [fit, calibrate]
  fit: {model: auto, holdout: 4}
entries:
  - input: sets/a
  - input: sets/b
    name: bee
    steps: [fit]
    fit: {model: phong+srf}
)");
  ASSERT_EQ(m.entries.size(), 2u);
  EXPECT_EQ(m.output, dir_.path() / "out");
  const Entry& a = m.entries[0];
  EXPECT_EQ(a.name, "a");
  EXPECT_EQ(a.input, dir_.path() / "sets/a");
  ASSERT_EQ(a.steps.size(), 2u);
  EXPECT_EQ(a.steps[0], Step::kCalibrate);  // pipeline order, whatever the list's order
  EXPECT_EQ(a.args.at(Step::kFit), (std::vector<std::string>{"--holdout", "4", "--model", "auto"}));
  const Entry& b = m.entries[1];
  EXPECT_EQ(b.name, "bee");
  EXPECT_EQ(b.index, 1);
  // The entry's value replaces the default's; the other defaults stay.
  EXPECT_EQ(b.args.at(Step::kFit), (std::vector<std::string>{"--holdout", "4", "--model", "phong+srf"}));
  EXPECT_NE(a.key, b.key);
}

TEST_F(ManifestTest, KeyChangesWithOptionsOnly) {
  const std::string base = "format: photorig.batch/1\nentries:\n  - input: sets/b\n    fit: {model: ";
  const Manifest m1 = Parse(base + "auto}\n");
  const Manifest m2 = Parse(base + "auto}\n");
  const Manifest m3 = Parse(base + "lambert}\n");
  EXPECT_EQ(m1.entries[0].key, m2.entries[0].key);
  EXPECT_NE(m1.entries[0].key, m3.entries[0].key);
}

TEST_F(ManifestTest, JsonIsAccepted) {
  const Manifest m = Parse(R"({"format": "photorig.batch/1", "entries": ["sets/a", {"input": "sets/b"}]})");
  ASSERT_EQ(m.entries.size(), 2u);
  EXPECT_EQ(m.entries[0].steps, std::vector<Step>{Step::kFit});
}

TEST_F(ManifestTest, BooleansAndListsBecomeFlags) {
  const Manifest m = ParseManifest(
      "format: photorig.batch/1\nentries:\n  - input: sets/b\n    fit: {model: [a, b], holdout: false, threads: "
      "true}\n",
      dir_ / "m.yaml", Check);
  EXPECT_EQ(m.entries[0].args.at(Step::kFit), (std::vector<std::string>{"--model", "a", "--model", "b", "--threads"}));
}

TEST_F(ManifestTest, ErrorsNameTheEntryAndKey) {
  const std::string head = "format: photorig.batch/1\n";
  auto [what, key] = Error(head + "entries:\n  - input: sets/a\n    colour: red\n");
  EXPECT_EQ(key, "entries[0].colour");
  EXPECT_NE(what.find("unknown key 'colour'"), std::string::npos) << what;
  EXPECT_NE(what.find("m.yaml:4:5"), std::string::npos) << what;  // file and line

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/missing\n");
  EXPECT_EQ(key, "entries[0].input");
  EXPECT_NE(what.find("not a folder"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - sets/a\n  - other/a\n");
  EXPECT_EQ(key, "entries[1].name");
  EXPECT_NE(what.find("also that of entries[0]"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/b\n    steps: [calibrate, fit]\n");
  EXPECT_EQ(key, "entries[0].steps");
  EXPECT_NE(what.find("needs a capture set"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/a\n    steps: [export]\n");
  EXPECT_NE(what.find("export needs step fit"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/a\n    fit: {lamda: 3}\n");
  EXPECT_EQ(key, "entries[0].fit.lamda");
  EXPECT_NE(what.find("'lamda' is not an option"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/a\n    fit: {output: x.exr}\n");
  EXPECT_NE(what.find("set by the batch"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/a\n    steps: [fit]\n    export: {format: web}\n");
  EXPECT_NE(what.find("does not run"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/a\n    steps: [fit, fit]\n");
  EXPECT_NE(what.find("twice"), std::string::npos) << what;

  std::tie(what, key) = Error(head + "entries:\n  - input: sets/a\n    name: ../up\n");
  EXPECT_NE(what.find("not a folder name"), std::string::npos) << what;

  std::tie(what, key) = Error("format: photorig.batch/9\nentries: [sets/a]\n");
  EXPECT_EQ(key, "format");
  std::tie(what, key) = Error(head + "entries: []\n");
  EXPECT_EQ(key, "entries");
  std::tie(what, key) = Error(head + "entries: [sets/a\n");
  EXPECT_NE(what.find("not YAML or JSON"), std::string::npos) << what;
}

}  // namespace
}  // namespace photorig::batch
