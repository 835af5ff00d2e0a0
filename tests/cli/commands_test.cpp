// The command tree as a new user meets it (issue 19, "The CLI"): parent options after the
// subcommand, `photorig help`, unknown commands, help without artefacts, one form for -o and
// --light, the generated completion, `photorigd --version`.
#include <gtest/gtest.h>

#include <string>

#include "tests/testing/testing.h"

namespace photorig {
namespace {

std::string Photorig() { return (testing::BinDir() / "photorig").string(); }

int RunCli(const std::string& args, std::string* out) { return testing::RunCommand(Photorig() + " " + args, out); }

bool Has(const std::string& s, const std::string& part) { return s.find(part) != std::string::npos; }

TEST(CliCommands, UnknownCommandIsNamedAndTheCommandsListed) {
  std::string out;
  EXPECT_EQ(RunCli("bogus", &out), 2) << out;
  EXPECT_TRUE(Has(out, "unknown command 'bogus'")) << out;
  for (const char* c : {"fit", "calibrate", "capture", "demo", "render", "view"}) EXPECT_TRUE(Has(out, c)) << c;
}

TEST(CliCommands, HelpCommand) {
  std::string out;
  EXPECT_EQ(RunCli("help", &out), 0) << out;
  EXPECT_TRUE(Has(out, "Subcommands")) << out;
  EXPECT_EQ(RunCli("help fit", &out), 0) << out;
  EXPECT_TRUE(Has(out, "--model")) << out;
  EXPECT_EQ(RunCli("help capture status", &out), 0) << out;
  EXPECT_EQ(RunCli("help nosuch", &out), 2) << out;
  EXPECT_TRUE(Has(out, "unknown command 'nosuch'")) << out;
  EXPECT_EQ(RunCli("", &out), 0) << out;  // no command: the help
  EXPECT_TRUE(Has(out, "Subcommands")) << out;
}

TEST(CliCommands, FitModelHelpListsEveryModel) {
  std::string out;
  ASSERT_EQ(RunCli("fit --help", &out), 0) << out;
  for (const char* m : {"phong+srf", "ptm-lrgb", "hsh3", "lambert", "phong+srf2", "ward+srf", "multi-phong+srf"})
    EXPECT_TRUE(Has(out, m)) << m;
}

TEST(CliCommands, HelpHasNoFlagArtefactsAndOneOutputForm) {
  for (const char* c : {"info", "simulate", "calibrate", "capture", "leds", "fit", "eval", "render", "view", "demo",
                        "bench trade", "bench loo"}) {
    std::string out;
    ASSERT_EQ(RunCli(std::string(c) + " --help", &out), 0) << c << ": " << out;
    EXPECT_FALSE(Has(out, "{false}")) << c << ": " << out;
    EXPECT_FALSE(Has(out, "{true}")) << c << ": " << out;
    if (Has(out, "-o,")) {
      EXPECT_TRUE(Has(out, "-o,--output")) << c << ": " << out;
    }
  }
  std::string render, view;
  ASSERT_EQ(RunCli("render --help", &render), 0);
  ASSERT_EQ(RunCli("view --help", &view), 0);
  EXPECT_TRUE(Has(render, "--light X,Y,Z")) << render;
  EXPECT_TRUE(Has(view, "--light X,Y,Z")) << view;
}

TEST(CliCommands, ParentOptionsAfterTheSubcommand) {
  testing::TempDir dir;
  const std::string socket = (dir / "none.sock").string();
  std::string before, after;
  RunCli("capture --socket " + socket + " status", &before);
  RunCli("capture status --socket " + socket, &after);
  // Both reach the daemon's socket (absent here) rather than failing to parse.
  EXPECT_TRUE(Has(after, socket)) << after;
  EXPECT_FALSE(Has(after, "not expected")) << after;
  EXPECT_TRUE(Has(before, socket)) << before;
}

TEST(CliCommands, BashCompletionFromTheCommandTree) {
  std::string out;
  ASSERT_EQ(RunCli("completion bash", &out), 0) << out;
  EXPECT_TRUE(Has(out, "complete -F _photorig photorig")) << out;
  EXPECT_TRUE(Has(out, "'capture status')")) << out;
  EXPECT_TRUE(Has(out, "--model")) << out;
  std::string help;
  RunCli("--help", &help);
  EXPECT_FALSE(Has(help, "completion")) << "hidden from the help: " << help;
}

TEST(CliCommands, DaemonVersion) {
  std::string out;
  ASSERT_EQ(testing::RunCommand((testing::BinDir() / "photorigd").string() + " --version", &out), 0) << out;
  EXPECT_TRUE(Has(out, "photorigd 0.1.0")) << out;
}

}  // namespace
}  // namespace photorig
