// `photorig info` as a user runs it: the binary, its exit codes and its JSON.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/image_io.h"
#include "tests/testing/testing.h"

namespace photorig {
namespace {

std::string Photorig() { return (testing::BinDir() / "photorig").string(); }

TEST(CliInfo, SyntheticLpSetAsJson) {
  testing::TempDir dir;
  for (int i = 0; i < 3; ++i) {
    core::Image im(10, 4, 3, 0.25f);
    im.at(0, 0, 0) = 1.0f;  // one saturated sample per image
    im.at(1, 0, 1) = 0.0f;  // one black sample per image
    core::WriteImage(dir / ("i" + std::to_string(i) + ".png"), im.view(), {.bits = 16});
  }
  testing::WriteText(dir / "set.lp", "3\ni0.png 0 0 1\ni1.png 1 0 1\ni2.png 0 1 0.0001\n");
  std::string out;
  ASSERT_EQ(testing::RunCommand(Photorig() + " info " + dir.path().string() + " --json 2>/dev/null", &out), 0) << out;
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["images"], 3);
  EXPECT_EQ(j["width"], 10);
  EXPECT_EQ(j["bit_depth"], 16);
  EXPECT_EQ(j["transfer"], "linear");
  EXPECT_EQ(j["lights"], 3);
  EXPECT_NEAR(j["elevation_deg"]["max"].get<double>(), 90.0, 1e-9);
  EXPECT_NEAR(j["elevation_deg"]["min"].get<double>(), 0.0, 0.01);
  EXPECT_NEAR(j["saturated_fraction"].get<double>(), 1.0 / 120, 1e-9);
  EXPECT_NEAR(j["black_fraction"].get<double>(), 1.0 / 120, 1e-9);
  EXPECT_DOUBLE_EQ(j["mask_coverage"].get<double>(), 1.0);
}

TEST(CliInfo, MalformedLpNamesLineAndFails) {
  testing::TempDir dir;
  testing::WriteText(dir / "bad.lp", "2\nx.png 0 0 1\ny.png 0 zero 1\n");
  std::string out;
  EXPECT_EQ(testing::RunCommand(Photorig() + " info " + (dir / "bad.lp").string(), &out), 2);
  EXPECT_NE(out.find("bad.lp:3"), std::string::npos) << out;
  EXPECT_NE(out.find("expected a number"), std::string::npos) << out;
}

TEST(CliInfo, HelpEverywhereAndUnknownOption) {
  std::string out;
  EXPECT_EQ(testing::RunCommand(Photorig() + " --help", &out), 0);
  EXPECT_NE(out.find("info"), std::string::npos);
  EXPECT_EQ(testing::RunCommand(Photorig() + " info --help", &out), 0);
  EXPECT_NE(out.find("--json"), std::string::npos);
  EXPECT_NE(testing::RunCommand(Photorig() + " info --bogus x", &out), 0);
}

TEST(CliInfo, RealDiligentBall) {
  PHOTORIG_REQUIRE_DATA(dir, "diligent_ball");
  std::string out;
  ASSERT_EQ(testing::RunCommand(Photorig() + " info " + dir.string() + " --json 2>/dev/null", &out), 0) << out;
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["images"], 96);
  EXPECT_EQ(j["width"], 612);
  EXPECT_EQ(j["height"], 512);
  EXPECT_EQ(j["bit_depth"], 16);
  EXPECT_EQ(j["transfer"], "linear");
  EXPECT_EQ(j["lights"], 96);
}

TEST(CliInfo, RealUwGreyAndMarble) {
  PHOTORIG_REQUIRE_DATA(uw, "uw_psm_chrome");
  PHOTORIG_REQUIRE_DATA(marble, "simplertidome_marble_sphere");
  std::string out;
  ASSERT_EQ(testing::RunCommand(Photorig() + " info " + (uw / "gray").string() + " --json 2>/dev/null", &out), 0);
  EXPECT_EQ(nlohmann::json::parse(out)["images"], 12);
  ASSERT_EQ(testing::RunCommand(Photorig() + " info " + marble.string() + " --json --no-pixels 2>/dev/null", &out), 0);
  const auto j = nlohmann::json::parse(out);
  EXPECT_EQ(j["lights"], 40);
  EXPECT_EQ(j["transfer"], "sRGB");
}

}  // namespace
}  // namespace photorig
