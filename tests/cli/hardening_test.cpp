// Issue 15, as a careless or hostile user meets the binary: every numeric option refuses
// NaN/Inf/out-of-range values with exit 2 and the option's name; outputs never replace a
// device, FIFO, link, folder or one of the data set's own files, and are checked before any
// work; what cannot be fitted is refused (exit 2) and what is degenerate is warned about.
#include <sys/stat.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "tests/testing/testing.h"

namespace photorig {
namespace {

namespace fs = std::filesystem;

std::string Photorig() { return (testing::BinDir() / "photorig").string(); }

int RunPhotorig(const std::string& args, std::string* out) {
  return testing::RunCommand(Photorig() + " " + args + " 2>&1", out);
}

// A flat Lambertian sample (albedo 0.5) under `dirs` (z toward the camera): image k is
// 0.5 · max(0, l_k.z) everywhere, times `scale` (0 gives black images). Writes set.lp.
void WriteLpSet(const fs::path& dir, const std::vector<std::array<double, 3>>& dirs, float scale = 1.0f, int width = 12,
                int height = 10) {
  std::string lp = std::to_string(dirs.size()) + "\n";
  for (std::size_t k = 0; k < dirs.size(); ++k) {
    const auto& d = dirs[k];
    const double n = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    core::Image im(width, height, 3, scale * 0.5f * static_cast<float>(std::max(0.0, d[2] / n)));
    const std::string name = "i" + std::to_string(k) + ".png";
    core::WriteImage(dir / name, im.view(), {.bits = 16});
    lp += name + " " + std::to_string(d[0]) + " " + std::to_string(d[1]) + " " + std::to_string(d[2]) + "\n";
  }
  testing::WriteText(dir / "set.lp", lp);
}

const std::vector<std::array<double, 3>> kDome = {{0, 0, 1},       {0.5, 0, 0.87},  {-0.5, 0, 0.87},  {0, 0.5, 0.87},
                                                  {0, -0.5, 0.87}, {0.7, 0.7, 0.3}, {-0.7, 0.7, 0.3}, {0.7, -0.7, 0.3}};

// --- item 6: numeric options ---------------------------------------------------------------

TEST(CliHardening, EveryNumericOptionRefusesNanInfAndOutOfRange) {
  testing::TempDir dir;
  testing::WriteText(dir / "img.png", "x");  // positionals that must exist (ExistingFile)
  const std::string d = dir.path().string(), img = (dir / "img.png").string();
  struct Case {
    std::string args, option;
  };
  const std::vector<Case> cases = {
      {"render m.exr --light 0,0,1 -o " + d + "/r.png --exposure nan", "--exposure"},
      {"render m.exr --light 0,0,1 -o " + d + "/r.png --exposure inf", "--exposure"},
      {"render m.exr --light 0,0,1 -o " + d + "/r.png --exposure 1e39", "--exposure"},
      {"render m.exr --light 0,0,1 -o " + d + "/r.png --exposure 0", "--exposure"},
      {"render m.exr --light 0,0,1 -o " + d + "/r.png --exposure -2", "--exposure"},
      {"fit " + d + " -o " + d + "/m.exr --lambda -1", "--lambda"},
      {"fit " + d + " -o " + d + "/m.exr --lambda nan", "--lambda"},
      {"fit " + d + " -o " + d + "/m.exr --lambda 1e12", "--lambda"},
      {"fit " + d + " -o " + d + "/m.exr --sample-pixels -5", "--sample-pixels"},
      {"fit " + d + " -o " + d + "/m.exr --sample-pixels 0", "--sample-pixels"},
      {"fit " + d + " -o " + d + "/m.exr --cv-pixels nan", "--cv-pixels"},
      {"fit " + d + " -o " + d + "/m.exr --select-tolerance inf", "--select-tolerance"},
      {"fit " + d + " -o " + d + "/m.exr --holdout -3", "--holdout"},
      {"fit " + d + " -o " + d + "/m.exr --threads -1", "--threads"},
      {"fit " + d + " -o " + d + "/m.exr --light-stride 0", "--light-stride"},
      {"fit " + d + " -o " + d + "/m.exr --cv-folds -1", "--cv-folds"},
      {"fit " + d + " -o " + d + "/m.exr --max-memory nan", "--max-memory"},
      {"fit " + d + " -o " + d + "/m.exr --metric-pixels -2", "--metric-pixels"},
      {"fit " + d + " -o " + d + "/m.exr --band-rows 0", "--band-rows"},
      {"fit " + d + " -o " + d + "/m.exr --reduce 9", "--reduce"},
      {"eval m.exr " + d + " --threads -2", "--threads"},
      {"info " + d + " --threads nan", "--threads"},
      {"simulate -o " + d + "/sim --supersampling 0", "--supersampling"},
      {"simulate -o " + d + "/sim --board-views nan", "--board-views"},
      {"simulate -o " + d + "/sim --threads -1", "--threads"},
      {"calibrate board -o " + d + "/b --dpi nan", "--dpi"},
      {"calibrate board -o " + d + "/b --tag-size 0", "--tag-size"},
      {"calibrate board -o " + d + "/b --rows -1", "--rows"},
      {"calibrate board -o " + d + "/b --margin inf", "--margin"},
      {"calibrate board -o " + d + "/b --spacing -1", "--spacing"},
      {"calibrate intrinsics " + img + " --square -1", "--square"},
      {"calibrate lights " + img + " --min-radius nan", "--min-radius"},
      {"calibrate " + d + " --quad-decimate 0", "--quad-decimate"},
      {"calibrate " + d + " --quad-sigma nan", "--quad-sigma"},
      {"bench trade " + d + " --holdout 1", "--holdout"},
      {"bench loo " + d + " --every 0", "--every"},
      {"bench loo " + d + " --cv-pixels inf", "--cv-pixels"},
      {"view m.exr --snapshot " + d + "/s.png --exposure nan", "--exposure"},
      {"view m.exr --snapshot " + d + "/s.png --error-gain -1", "--error-gain"},
      {"demo -o " + d + "/demo --holdout nan", "--holdout"},
      {"capture start x --timeout -1", "--timeout"},
      {"leds test --ms nan", "--ms"},
  };
  for (const Case& c : cases) {
    std::string out;
    EXPECT_EQ(RunPhotorig(c.args, &out), 2) << c.args << "\n" << out;
    EXPECT_NE(out.find(c.option), std::string::npos) << c.args << "\n" << out;
    EXPECT_EQ(out.find("internal check failed"), std::string::npos) << c.args << "\n" << out;
  }
  EXPECT_FALSE(fs::exists(dir / "m.exr"));
  EXPECT_FALSE(fs::exists(dir / "sim"));
}

TEST(CliHardening, RenderExposureNanDoesNotAbortAndAValidOneWorks) {
  testing::TempDir dir;
  WriteLpSet(dir.path(), kDome);
  std::string out;
  ASSERT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --model lambert --no-html",
                        &out),
            0)
      << out;
  const std::string render = "render " + (dir / "m.exr").string() + " --light 0,0,1 -o " + (dir / "r.exr").string();
  EXPECT_EQ(RunPhotorig(render + " --exposure nan", &out), 2) << out;
  EXPECT_EQ(RunPhotorig(render + " --exposure 1e39", &out), 2) << out;
  EXPECT_FALSE(fs::exists(dir / "r.exr"));
  EXPECT_EQ(RunPhotorig(render + " --exposure 2", &out), 0) << out;
  const core::Image r = core::ReadImage(dir / "r.exr");
  EXPECT_NEAR(r.at(5, 5, 0), 2 * 0.5, 0.02);  // exposure 2 × albedo 0.5 × cos 0
}

// --- item 5 and item 10: outputs -----------------------------------------------------------

TEST(CliHardening, OutputsNeverReplaceInputsDevicesFifosOrLinks) {
  testing::TempDir dir;
  WriteLpSet(dir.path(), kDome);
  const std::string set = dir.path().string();
  const std::string lp_before = core::ReadFile(dir / "set.lp");
  const std::string png_before = core::ReadFile(dir / "i0.png");
  ASSERT_EQ(::mkfifo((dir / "fifo.exr").c_str(), 0600), 0);
  testing::WriteText(dir / "victim.txt", "precious");
  fs::create_symlink(dir / "victim.txt", dir / "link.exr");
  fs::create_directory(dir / "folder");
  fs::create_directory(dir / "bench.csv");
  struct Case {
    std::string args, fragment;
  };
  const std::vector<Case> cases = {
      {"fit " + set + " -o " + set + "/set.lp --no-html", "data set's own files"},
      {"fit " + set + " -o " + set + "/i0.png --no-html", "data set's own files"},
      {"fit " + set + " -o /dev/null --no-html", "character device"},
      {"fit " + set + " -o " + set + "/fifo.exr --no-html", "FIFO"},
      {"fit " + set + " -o " + set + "/link.exr --no-html", "symbolic link"},
      {"fit " + set + " -o " + set + "/folder --no-html", "folder"},
      {"fit " + set + " -o " + set + "/m.exr --report " + set + "/folder --no-html", "--report"},
      {"fit " + set + " -o " + set + "/m.exr --report " + set + "/i1.png --no-html", "data set's own files"},
      {"fit " + set + " -o " + set + "/m.exr --html " + set + "/set.lp", "--html"},
      {"fit " + set + " -o " + set + "/m.exr --report " + set + "/m.exr --no-html", "same file"},
      {"fit " + set + " -o " + set + "/no/such/m.exr --no-html", "does not exist"},
      {"eval m.exr " + set + " --report " + set + "/set.lp", "data set's own files"},
      {"bench loo " + set + " -o " + set + "/bench", "a folder"},
      {"calibrate board -o " + set + "/link", "symbolic link"},  // link.exr is not it; make one
  };
  fs::create_symlink(dir / "victim.txt", dir / "link.png");
  for (const Case& c : cases) {
    std::string out;
    EXPECT_EQ(RunPhotorig(c.args, &out), 2) << c.args << "\n" << out;
    EXPECT_NE(out.find(c.fragment), std::string::npos) << c.args << "\n" << out;
  }
  // Nothing was written or replaced, nothing half-written left behind (item 10: --report at a
  // folder used to leave a new material and exit 1).
  EXPECT_FALSE(fs::exists(dir / "m.exr"));
  EXPECT_FALSE(fs::exists(dir / "m.report.json"));
  EXPECT_EQ(core::ReadFile(dir / "set.lp"), lp_before);
  EXPECT_EQ(core::ReadFile(dir / "i0.png"), png_before);
  EXPECT_EQ(core::ReadFile(dir / "victim.txt"), "precious");
  EXPECT_TRUE(fs::is_fifo(dir / "fifo.exr"));
  EXPECT_TRUE(fs::is_symlink(dir / "link.exr"));
  EXPECT_TRUE(fs::is_character_file("/dev/null"));
  // The material itself as render's output.
  std::string out;
  ASSERT_EQ(RunPhotorig("fit " + set + " -o " + set + "/m.exr --model lambert --no-html", &out), 0) << out;
  const std::string m_before = core::ReadFile(dir / "m.exr");
  EXPECT_EQ(RunPhotorig("render " + set + "/m.exr --light 0,0,1 -o " + set + "/m.exr", &out), 2) << out;
  EXPECT_EQ(core::ReadFile(dir / "m.exr"), m_before);
}

TEST(CliHardening, ImageEntriesThatAreNotFilesSayWhatTheyAre) {
  testing::TempDir dir;
  WriteLpSet(dir.path(), kDome);
  ASSERT_EQ(::mkfifo((dir / "fifo.png").c_str(), 0600), 0);
  fs::create_directory(dir / "sub.png");
  struct Case {
    std::string entry, fragment;
  };
  for (const Case& c : {Case{"fifo.png", "is a FIFO"}, Case{"sub.png", "is a folder"}, Case{"/dev/zero", "is a device"},
                        Case{"none.png", "not found"}}) {
    std::string lp = "8\n";
    for (int k = 0; k < 7; ++k) lp += "i" + std::to_string(k) + ".png 0 0 1\n";
    lp += c.entry + " 0 0.5 0.8\n";
    testing::WriteText(dir / "set.lp", lp);
    std::string out;
    EXPECT_EQ(RunPhotorig("info " + (dir / "set.lp").string() + " --no-pixels", &out), 2) << out;
    EXPECT_NE(out.find(c.fragment), std::string::npos) << c.entry << ": " << out;
    EXPECT_NE(out.find("set.lp:9"), std::string::npos) << out;
  }
}

// --- item 8: what cannot be fitted, and what is degenerate ------------------------------------

TEST(CliHardening, UnfittableSetsAreRefused) {
  struct Case {
    std::string what;
    std::vector<std::array<double, 3>> dirs;
    float scale;
    std::string fragment;
  };
  const std::vector<Case> cases = {
      {"all lights below the horizon",
       {{0.5, 0, -0.8}, {-0.5, 0, -0.8}, {0, 0.5, -0.8}, {0, -0.5, -0.8}},
       1,
       "horizon"},
      {"two lights", {{0, 0, 1}, {0.5, 0, 0.8}}, 1, "at least 3"},
      {"one light", {{0, 0, 1}}, 1, "at least 3"},
      {"all-black images", kDome, 0, "signal"},
  };
  for (const Case& c : cases) {
    testing::TempDir dir;
    WriteLpSet(dir.path(), c.dirs, c.scale);
    std::string out;
    EXPECT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --no-html", &out), 2)
        << c.what << "\n"
        << out;
    EXPECT_NE(out.find(c.fragment), std::string::npos) << c.what << "\n" << out;
    EXPECT_FALSE(fs::exists(dir / "m.exr")) << c.what;
  }
  // An empty mask.
  testing::TempDir dir;
  WriteLpSet(dir.path(), kDome);
  core::Image mask(12, 10, 1, 0.0f);
  core::WriteImage(dir / "mask.png", mask.view(), {.bits = 8});
  std::string out;
  EXPECT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --no-html", &out), 2)
      << out;
  EXPECT_NE(out.find("mask selects no pixel"), std::string::npos) << out;
  EXPECT_FALSE(fs::exists(dir / "m.exr"));
}

TEST(CliHardening, DegenerateFitsWarnInTheReport) {
  testing::TempDir dir;
  WriteLpSet(dir.path(), kDome);
  // Black on the left half of every image but the first two: those pixels have 2 usable lights.
  for (int k = 2; k < 8; ++k) {
    const fs::path p = dir / ("i" + std::to_string(k) + ".png");
    core::Image im = core::ReadImage(p);
    for (int y = 0; y < im.height(); ++y)
      for (int x = 0; x < im.width() / 2; ++x)
        for (int c = 0; c < 3; ++c) im.at(x, y, c) = 0;
    core::WriteImage(p, im.view(), {.bits = 16});
  }
  std::string out;
  ASSERT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --model lambert --no-html",
                        &out),
            0)
      << out;
  EXPECT_NE(out.find("fewer than 3 usable lights"), std::string::npos) << out;  // the log
  const auto report = nlohmann::json::parse(core::ReadFile(dir / "m.report.json"));
  ASSERT_TRUE(report.contains("warnings")) << report.dump(1);
  ASSERT_EQ(report["warnings"].size(), 1u) << report.dump(1);
  EXPECT_NE(report["warnings"][0].get<std::string>().find("50% of the masked pixels"), std::string::npos)
      << report["warnings"];
  // A healthy set has none.
  testing::TempDir good;
  WriteLpSet(good.path(), kDome);
  ASSERT_EQ(
      RunPhotorig("fit " + good.path().string() + " -o " + (good / "m.exr").string() + " --model lambert --no-html",
                  &out),
      0)
      << out;
  EXPECT_TRUE(nlohmann::json::parse(core::ReadFile(good / "m.report.json"))["warnings"].empty());
}

TEST(CliHardening, UnusableIntensitiesExposuresAndSizesAreRefused) {
  // DiLiGenT: an intensity of 1e-300 (a float 0).
  {
    testing::TempDir dir;
    WriteLpSet(dir.path(), kDome);
    std::string names, dirs, intens;
    for (std::size_t k = 0; k < kDome.size(); ++k) {
      names += "i" + std::to_string(k) + ".png\n";
      dirs +=
          std::to_string(kDome[k][0]) + " " + std::to_string(kDome[k][1]) + " " + std::to_string(kDome[k][2]) + "\n";
      intens += k == 1 ? "1e-300 1 1\n" : "1 1 1\n";
    }
    testing::WriteText(dir / "filenames.txt", names);
    testing::WriteText(dir / "light_directions.txt", dirs);
    testing::WriteText(dir / "light_intensities.txt", intens);
    std::string out;
    EXPECT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --no-html", &out), 2)
        << out;
    EXPECT_NE(out.find("light_intensities.txt:2"), std::string::npos) << out;
  }
  // capture.json: an LED intensity of 0; a camera size that is not the frames'; intrinsics
  // of another size; a mix of known and unknown exposures.
  const auto capture = [](const fs::path& dir, const std::function<void(core::CaptureSet*)>& edit) {
    core::CaptureSet set;
    set.camera = {12, 10, "YUYV", 10000, 1.0};
    fs::create_directories(dir / "frames");
    for (int id = 0; id < 8; ++id) {
      core::CaptureLed led;
      led.id = id;
      led.direction = Eigen::Vector3d(kDome[id][0], kDome[id][1], kDome[id][2]).normalized();
      led.intensity = Eigen::Vector3f(1, 1, 1);
      set.leds.push_back(led);
      set.states.push_back({"led" + std::to_string(id), core::StateKind::kLight, {id}, {10000}});
      core::Image im(12, 10, 3, 0.5f * static_cast<float>(led.direction->z()));
      const std::string file = "frames/led" + std::to_string(id) + ".png";
      core::WriteImage(dir / file, im.view(), {.bits = 16});
      set.frames.push_back({id, file, 10000, 1, 0, {}, false});
    }
    edit(&set);
    core::WriteCaptureSet(dir, set);
  };
  struct Case {
    std::string what;
    std::function<void(core::CaptureSet*)> edit;
    std::string fragment;
  };
  const std::vector<Case> cases = {
      {"intensity 0", [](core::CaptureSet* s) { s->leds[3].intensity = Eigen::Vector3f(1, 0, 1); }, "intensity"},
      {"camera size", [](core::CaptureSet* s) { s->camera.width = 640; }, "/camera/width"},
      {"exposure mix",
       [](core::CaptureSet* s) {
         s->camera.exposure_us = 0;
         s->frames[2].exposure_us = 0;
       },
       "exposure"},
  };
  for (const Case& c : cases) {
    testing::TempDir dir;
    capture(dir.path(), c.edit);
    std::string out;
    EXPECT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --no-html", &out), 2)
        << c.what << "\n"
        << out;
    EXPECT_NE(out.find(c.fragment), std::string::npos) << c.what << "\n" << out;
  }
  testing::TempDir dir;
  capture(dir.path(), [](core::CaptureSet*) {});
  std::string out;
  ASSERT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m.exr").string() + " --model lambert --no-html",
                        &out),
            0)
      << out;
  core::Calibration cal;
  core::CameraGeometry g;
  g.intrinsics = {640, 480, 800, 800, 320, 240, {0, 0, 0, 0, 0}, "brown5"};
  g.cam_from_sample = Eigen::Isometry3d::Identity();
  g.cam_from_sample.translation() = Eigen::Vector3d(0, 0, 300);
  cal.camera = g;
  for (int id = 0; id < 8; ++id) {
    core::LedCalibration led;
    led.id = id;
    led.direction_in_sample = Eigen::Vector3d(kDome[id][0], kDome[id][1], kDome[id][2]).normalized();
    cal.leds.push_back(led);
  }
  core::WriteCalibration(dir / "calibration.json", cal);
  EXPECT_EQ(RunPhotorig("fit " + dir.path().string() + " -o " + (dir / "m2.exr").string() + " --no-html", &out), 2)
      << out;
  EXPECT_NE(out.find("intrinsics are for 640x480"), std::string::npos) << out;
}

}  // namespace
}  // namespace photorig
