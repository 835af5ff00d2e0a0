// The typed fit report (fit/fit_report.h): ToJson writes each block under its key, and FromJson
// reads back what the streaming fit's pass 1 writes (the tiled fit's globals.json carries it).
#include "fit/fit_report.h"

#include <gtest/gtest.h>

#include <set>

#include "core/error.h"

namespace photorig::fit {
namespace {

FitSummary Pass1() {
  FitSummary s;
  s.model = "phong+srf";
  s.quality = "balanced";
  s.dataset = {"ball", "DiLiGenT folder", "linear", 96, 612, 512};
  s.lights = {{1, 2, 3}, {0, 4}, 4, 1};
  s.warnings = {"a warning"};
  s.geometry = {"directional", "directional lights", false, 15791};
  s.selection = FitSummary::Selection{{{"chosen", "phong+srf"}, {"candidates", nlohmann::json::array()}},
                                      "model selection: ...",
                                      "cross-validated on the pass-1 images reduced 2x"};
  LobeFitSummary lobe;
  lobe.run = true;
  lobe.mode = "pooled";
  lobe.observations = 123;
  lobe.iterations = 4;
  lobe.initial_cost = 1.0 / 3.0;
  lobe.final_cost = 0.1;
  lobe.termination = "converged";
  lobe.converged = true;
  lobe.lobe_note = "lobe kept";
  s.lobe = lobe;
  s.lobe_reduce = 2;
  s.timings_s = {{"pass1_decode", 0.25}, {"normals", 0.125}};
  return s;
}

std::set<std::string> Keys(const nlohmann::json& j) {
  std::set<std::string> keys;
  for (const auto& [k, v] : j.items()) keys.insert(k);
  return keys;
}

TEST(FitReportTest, Pass1RoundTripsExactly) {
  const nlohmann::json j = Pass1().ToJson();
  EXPECT_EQ(FitSummary::FromJson(j, "globals.json").ToJson(), j);
  EXPECT_EQ(j["lobe"]["reduce"], 2);
  EXPECT_EQ(j["selection"]["note"], "cross-validated on the pass-1 images reduced 2x");
  EXPECT_FALSE(j.contains("bytes_per_pixel"));  // not known after pass 1
  EXPECT_FALSE(j.contains("metrics"));
}

TEST(FitReportTest, FromJsonNamesTheFileOnABadReport) {
  nlohmann::json j = Pass1().ToJson();
  j.erase("geometry");
  try {
    FitSummary::FromJson(j, "globals.json");
    FAIL() << "expected InputError";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("globals.json"), std::string::npos) << e.what();
  }
  j = Pass1().ToJson();
  j["format"] = "photorig.fit-report/0";
  EXPECT_THROW(FitSummary::FromJson(j, "globals.json"), core::InputError);
}

TEST(FitReportTest, EveryBlockUnderItsKey) {
  FitSummary s = Pass1();
  const std::set<std::string> pass1 = {"format",   "dataset",  "model",     "quality", "lights",
                                       "warnings", "geometry", "selection", "lobe",    "timings_s"};
  EXPECT_EQ(Keys(s.ToJson()), pass1);
  s.run = true;
  s.normals = FitSummary::Normals{"auto", {}};
  s.linear = FitSummary::Linear{{}, 1e-3};
  s.extended = ExtendedFitSummary{};
  s.bytes_per_pixel = 56;
  s.blend_parts = {core::BlendPart{}};
  s.metrics.emplace().loo.emplace();
  s.streaming.emplace().reason = "tiled fit";
  s.tiles = FitSummary::Tiles{{{{0, 2}, {0, 128}, 1.5}}, 0.5, 0.25, 2.0};
  s.decode_choice = DecodeChoice{};
  s.material = "m.exr";
  s.stack_bytes = 1000;
  s.memory_plan = "fits in memory";
  const nlohmann::json j = s.ToJson();
  std::set<std::string> all = pass1;
  all.insert({"normals", "linear", "extended", "bytes_per_pixel", "blend", "metrics", "streaming", "tiles",
              "decode_choice", "material", "stack_bytes", "memory_plan"});
  EXPECT_EQ(Keys(j), all);
  EXPECT_EQ(j["metrics"]["loo"]["per_light"].size(), 0u);
  EXPECT_EQ(j["metrics"]["rmse_metric"], "rmse_srgb8");
  s.metrics->file_codes = true;  // an 8-bit set read as linear codes
  EXPECT_EQ(s.ToJson()["metrics"]["rmse_metric"], "rmse_code8");
  EXPECT_EQ(j["streaming"]["reason"], "tiled fit");
  EXPECT_EQ(j["tiles"]["count"], 1);
  EXPECT_EQ(j["tiles"]["tiles"][0]["rows"], nlohmann::json({0, 128}));
  EXPECT_EQ(j["decode_choice"]["chosen"], "srgb");
  EXPECT_EQ(j["decode_choice"]["candidates"].size(), 2u);
}

}  // namespace
}  // namespace photorig::fit
