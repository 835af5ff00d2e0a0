// End to end as a new user with a DIY dome's folder of photographs: `photorig simulate --diy`
// (JPEG frames, two mirror spheres, EXIF focal length, no board, no capture.json), then
// `photorig calibrate spheres FOLDER` and `photorig fit FOLDER -o m.exr` with no further
// option: the fit must use the calibration's lights and its sample mask, and `photorig info
// FOLDER` must say so.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/image_io.h"
#include "tests/testing/testing.h"

namespace photorig {
namespace {

namespace fs = std::filesystem;

std::string Photorig() { return (testing::BinDir() / "photorig").string(); }

nlohmann::json ReadJson(const fs::path& p) {
  std::ifstream in(p);
  EXPECT_TRUE(in.good()) << p;
  return nlohmann::json::parse(in);
}

TEST(DiyFolder, CalibrateSpheresThenFitUsesTheCalibrationAndTheMask) {
  testing::TempDir dir;
  const fs::path images = dir / "sim/images";
  std::string out;
  ASSERT_EQ(testing::RunCommand(Photorig() + " simulate dome-24 -o " + (dir / "sim").string() +
                                    " --diy --supersampling 2 --threads 2 2>&1",
                                &out),
            0)
      << out;
  // No option but the folder.
  ASSERT_EQ(testing::RunCommand(Photorig() + " calibrate spheres " + images.string() + " 2>&1", &out), 0) << out;
  EXPECT_NE(out.find("2 sphere(s)"), std::string::npos) << out;
  for (const char* file :
       {"calibration.json", "calibration.lp", "calibration.dome", "sample_mask.png", "calibration-report/report.html"})
    EXPECT_TRUE(fs::exists(images / file)) << file;
  const nlohmann::json cal = ReadJson(images / "calibration.json");
  ASSERT_EQ(cal["images"].size(), 24u);

  // `info` names the calibration and the mask.
  ASSERT_EQ(testing::RunCommand(Photorig() + " info " + images.string() + " --json --no-pixels 2>/dev/null", &out), 0)
      << out;
  const nlohmann::json info = nlohmann::json::parse(out);
  EXPECT_NE(info["format"].get<std::string>().find("calibrate spheres"), std::string::npos) << info.dump();
  EXPECT_EQ(info["descriptor"], "calibration.json");
  EXPECT_EQ(info["mask"], "sample_mask.png");
  EXPECT_EQ(info["lights"], 24);
  // Two spheres, the focal length from EXIF, no diameter: per-pixel directions (LED positions
  // in units of the sphere radius, with the camera that goes with them).
  EXPECT_EQ(info["light_model"], "point");
  EXPECT_EQ(info["calibrated_camera"], true);
  ASSERT_EQ(testing::RunCommand(Photorig() + " info " + images.string() + " 2>/dev/null", &out), 0);
  EXPECT_NE(out.find("calibrate spheres"), std::string::npos) << out;
  EXPECT_NE(out.find("sample_mask.png"), std::string::npos) << out;

  // `fit` with no option but the output (and the box's two threads).
  const fs::path material = dir / "m.exr";
  ASSERT_EQ(testing::RunCommand(
                Photorig() + " fit " + images.string() + " -o " + material.string() + " --threads 2 2>&1", &out),
            0)
      << out;
  ASSERT_TRUE(fs::exists(material));
  const nlohmann::json report = ReadJson(dir / "m.report.json");
  EXPECT_NE(report["dataset"]["format"].get<std::string>().find("calibrate spheres"), std::string::npos);
  EXPECT_EQ(report["dataset"]["lights"], 24);
  EXPECT_EQ(report["geometry"]["light_model"], "point") << report["geometry"].dump();
  // The fit's pixels are the mask's: the sample only, not the frame (spheres, background).
  const core::Image mask = core::ReadImage(images / "sample_mask.png", {core::ReadOptions::Decode::kLinear, 1});
  std::int64_t on = 0;
  for (std::size_t i = 0; i < mask.size(); ++i) on += mask.data()[i] > 0.5f;
  ASSERT_GT(on, 0);
  EXPECT_EQ(report["geometry"]["mask_pixels"].get<std::int64_t>(), on);
  EXPECT_LT(double(on), 0.2 * mask.width() * mask.height());
}

}  // namespace
}  // namespace photorig
