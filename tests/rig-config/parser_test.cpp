// The rig description parser: the example rigs load, and every error path names the file,
// line, column and key, and says what was expected.

#include <gtest/gtest.h>

#include <cstdlib>
#include <set>

#include "core/error.h"
#include "rig-config/rig.h"
#include "rig-config/rig_json.h"
#include "tests/testing/testing.h"

namespace photorig::rigconfig {
namespace {

// A minimal valid rig; line numbers below refer to this layout.
constexpr const char* kMinimal =
    "camera:\n"                                            // 1
    "  width: 64\n"                                        // 2
    "  height: 48\n"                                       // 3
    "leds:\n"                                              // 4
    "  - {id: 0, line: 4, position_mm: [100, 0, 50]}\n"    // 5
    "  - {id: 1, line: 5, position_mm: [-100, 0, 50]}\n";  // 6

struct Expect {
  int line;
  int column;
  std::string key;
  std::string says;  // a substring of the message
};

void ExpectErrorAt(const std::string& yaml, const Expect& e, int source_line) {
  SCOPED_TRACE("case at parser_test.cpp:" + std::to_string(source_line) + "\n" + yaml);
  try {
    ParseRig(yaml, "test.yaml");
    ADD_FAILURE() << "no error; expected one at " << e.line << ":" << e.column << " (" << e.key << ")";
  } catch (const core::InputError& err) {
    EXPECT_EQ(err.location().file, "test.yaml");
    EXPECT_EQ(err.location().line, e.line) << err.what();
    EXPECT_EQ(err.location().column, e.column) << err.what();
    EXPECT_EQ(err.location().key, e.key) << err.what();
    EXPECT_NE(err.message().find(e.says), std::string::npos) << "message: " << err.what() << "\nwanted: " << e.says;
    const std::string what = err.what();
    EXPECT_EQ(what.rfind("test.yaml:" + std::to_string(e.line) + ":" + std::to_string(e.column), 0), 0u) << what;
  }
}

#define ExpectError(yaml, ...) ExpectErrorAt(yaml, Expect __VA_ARGS__, __LINE__)

std::string Camera(const std::string& extra) { return "camera:\n  width: 64\n  height: 48\n" + extra; }
const std::string kLeds = "leds:\n  - {id: 0, line: 4, position_mm: [100, 0, 50]}\n";

TEST(RigParser, MinimalRigGetsDefaults) {
  const Rig rig = ParseRig(kMinimal, "minimal.yaml");
  EXPECT_EQ(rig.name, "minimal");
  EXPECT_EQ(rig.camera.width, 64);
  EXPECT_EQ(rig.camera.pixel_format, PixelFormat::kYuyv);
  EXPECT_EQ(rig.camera.transfer, Transfer::kSrgb);
  EXPECT_DOUBLE_EQ(rig.camera.intrinsics.fx, 64);
  EXPECT_DOUBLE_EQ(rig.camera.intrinsics.cy, 24);
  ASSERT_EQ(rig.leds.size(), 2u);
  EXPECT_EQ(rig.leds[1].chip, "gpiochip0");
  EXPECT_TRUE(rig.leds[1].active_high);
  EXPECT_EQ(rig.leds[1].position_mm, Eigen::Vector3d(-100, 0, 50));
  EXPECT_EQ(rig.CaptureOrder(), (std::vector<int>{0, 1}));
  EXPECT_EQ(rig.Exposures(), (std::vector<double>{rig.camera.exposure_us}));
  EXPECT_FALSE(rig.targets.board.has_value());
}

TEST(RigParser, BundledRigsLoadAndMatchTheirFiles) {
  const char* src = std::getenv("PHOTORIG_SOURCE_DIR");
  const std::vector<std::string> names = BundledRigNames();
  ASSERT_EQ(names.size(), 3u);
  for (const auto& name : names) {
    SCOPED_TRACE(name);
    const Rig rig = LoadRigOrBundled(name);
    EXPECT_EQ(rig.name, name);
    ASSERT_TRUE(rig.targets.board.has_value());
    EXPECT_EQ(rig.targets.spheres.size(), 2u);
    const nlohmann::json j = ToJson(rig);
    EXPECT_EQ(j["format"], kRigFormat);
    EXPECT_EQ(j["leds"].size(), rig.leds.size());
    if (src != nullptr) {
      const Rig from_file = LoadRig(std::filesystem::path(src) / "rig-config" / (name + ".yaml"));
      EXPECT_EQ(ToJson(from_file), j);
    }
  }
  EXPECT_EQ(LoadRigOrBundled("dome-24").leds.size(), 24u);
  EXPECT_EQ(LoadRigOrBundled("dome-40").leds.size(), 40u);
  EXPECT_EQ(LoadRigOrBundled("arc-8").leds.size(), 8u);
  const Rig def = LoadRigOrBundled(kDefaultRigName);
  EXPECT_EQ(def.camera.width, 640);
  EXPECT_EQ(def.camera.height, 480);
}

TEST(RigParser, FullSchemaRoundTripsToJson) {
  const std::string yaml =
      "format: photorig.rig/1\n"
      "name: full\n"
      "camera:\n"
      "  device: /dev/video2\n"
      "  width: 320\n  height: 240\n  pixel_format: Y16\n  fps: 60\n  exposure_us: 500\n  gain: 2\n"
      "  white_balance: {auto: true, red_gain: 1.5, blue_gain: 0.8}\n"
      "  intrinsics_guess: {fx: 300, fy: 301, cx: 160, cy: 120, distortion: [0.1, -0.01, 0.001, 0, 0]}\n"
      "  mount: {position_mm: [0, 0, 200], look_at_mm: [0, 1, 0], up: [0, 1, 0]}\n"
      "leds:\n"
      "  - {id: 7, chip: gpiochip1, line: 3, active: low, position_mm: [10, 0, 90], intensity: [1, 0.9, 0.8],"
      " max_on_ms: 100}\n"
      "  - {id: 2, chip: gpiochip1, line: 4, position_mm: [-10, 0, 90], intensity: 2}\n"
      "sequence: {order: [2, 7], settle_frames: 0, settle_ms: 5, frames_per_state: 4, dark_frames: 2,"
      " exposure_brackets_us: [100, 400]}\n"
      "targets:\n"
      "  apriltag_board: {family: tag36h11, tag_size_mm: 10, rows: 3, cols: 4, spacing_mm: 5, first_id: 10,"
      " centre_mm: [1, 2], skip_under_sample: false}\n"
      "  mirror_spheres: [{radius_mm: 5, centre_mm: [30, 0, 5]}]\n"
      "sample: {centre_mm: [0, 1], size_mm: [20, 10]}\n";
  const Rig rig = ParseRig(yaml, "full.yaml");
  EXPECT_EQ(rig.name, "full");
  EXPECT_EQ(rig.camera.pixel_format, PixelFormat::kY16);
  EXPECT_EQ(rig.camera.transfer, Transfer::kLinear);
  EXPECT_TRUE(rig.camera.white_balance.automatic);
  EXPECT_DOUBLE_EQ(rig.camera.intrinsics.fy, 301);
  EXPECT_DOUBLE_EQ(rig.camera.intrinsics.distortion[2], 0.001);
  EXPECT_FALSE(rig.leds[0].active_high);
  EXPECT_EQ(rig.leds[1].intensity, Eigen::Vector3d(2, 2, 2));
  EXPECT_EQ(rig.CaptureOrder(), (std::vector<int>{1, 0}));
  EXPECT_EQ(rig.Exposures(), (std::vector<double>{100, 400}));
  ASSERT_TRUE(rig.targets.board);
  EXPECT_EQ(rig.targets.board->first_id, 10);
  // Grid geometry: pitch 15 mm, 4 columns centred at x = 1.
  EXPECT_EQ(rig.targets.board->TagCentre(0, 0), Eigen::Vector2d(1 - 22.5, 2 + 15));
  EXPECT_EQ(rig.sample.size_mm, Eigen::Vector2d(20, 10));
  const nlohmann::json j = ToJson(rig);
  EXPECT_EQ(j["camera"]["pixel_format"], "Y16");
  EXPECT_EQ(j["leds"][0]["active"], "low");
  EXPECT_EQ(j["sequence"]["order"], nlohmann::json::array({2, 7}));
  EXPECT_EQ(j["targets"]["apriltag_board"]["rows"], 3);
}

TEST(RigParserErrors, Syntax) {
  ExpectError("camera: [1, 2\n", {2, 1, "", "YAML syntax error"});
  ExpectError("", {1, 1, "", "empty rig description"});
  ExpectError("- 1\n- 2\n", {1, 1, "", "expected a mapping"});
}

TEST(RigParserErrors, MissingRequiredKeys) {
  ExpectError("camera:\n  width: 64\n  height: 48\n", {1, 1, "leds", "missing required key 'leds'"});
  ExpectError("leds: []\n", {1, 1, "camera", "missing required key 'camera'"});
  ExpectError("camera:\n  width: 64\n" + kLeds, {2, 3, "camera.height", "missing required key 'height'"});
  ExpectError(Camera("") + "leds:\n  - {line: 4, position_mm: [1, 0, 5]}\n",
              {5, 5, "leds[0].id", "missing required key 'id'"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, position_mm: [1, 0, 5]}\n", {5, 5, "leds[0].line", "GPIO line offset"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 1}\n", {5, 5, "leds[0].position_mm", "[x, y, z]"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1, cx: 1}\n") + kLeds,
              {4, 21, "camera.intrinsics_guess.cy", "missing required key 'cy'"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {rows: 2, cols: 2}\n",
              {7, 19, "targets.apriltag_board.tag_size_mm", "black square"});
  ExpectError(Camera("") + kLeds + "targets:\n  mirror_spheres: [{radius_mm: 3}]\n",
              {7, 20, "targets.mirror_spheres[0].centre_mm", "missing required key 'centre_mm'"});
}

TEST(RigParserErrors, UnknownKeys) {
  ExpectError(Camera("") + kLeds + "lights: 3\n",
              {6, 1, "lights", "unknown key 'lights'; expected one of: format, name, camera"});
  ExpectError(Camera("  widht: 3\n") + kLeds, {4, 3, "camera.widht", "unknown key 'widht'"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, pos: [1, 2, 3], position_mm: [1, 0, 5]}\n",
              {5, 22, "leds[0].pos", "expected one of: id, chip, line, active, position_mm"});
  ExpectError(Camera("  white_balance: {automatic: true}\n") + kLeds,
              {4, 19, "camera.white_balance.automatic", "unknown key"});
  ExpectError(Camera("  mount: {position_mm: [0, 0, 9], at: [0, 0, 0]}\n") + kLeds,
              {4, 35, "camera.mount.at", "unknown key"});
  ExpectError(Camera("") + kLeds + "sequence: {frames: 2}\n", {6, 12, "sequence.frames", "unknown key"});
  ExpectError(Camera("") + kLeds + "sample: {center_mm: [0, 0]}\n",
              {6, 10, "sample.center_mm", "expected one of: centre_mm, size_mm"});
  ExpectError(Camera("") + kLeds + "targets: {board: 1}\n", {6, 11, "targets.board", "unknown key"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 5, rows: 1, cols: 1, size: 3}\n",
              {7, 54, "targets.apriltag_board.size", "unknown key"});
  ExpectError(Camera("") + kLeds + "targets:\n  mirror_spheres: [{radius_mm: 3, centre_mm: [0, 0, 3], r: 1}]\n",
              {7, 57, "targets.mirror_spheres[0].r", "unknown key"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1, cx: 1, cy: 1, k1: 0}\n") + kLeds,
              {4, 50, "camera.intrinsics_guess.k1", "unknown key"});
}

TEST(RigParserErrors, DuplicateKeys) {
  ExpectError(Camera("  width: 65\n") + kLeds, {4, 3, "camera.width", "duplicate key 'width' (first given at line 2)"});
}

TEST(RigParserErrors, WrongTypes) {
  ExpectError("camera:\n  width: wide\n  height: 48\n" + kLeds,
              {2, 10, "camera.width", "expected an integer in [16, 16384], got 'wide'"});
  ExpectError("camera:\n  width: 64.5\n  height: 48\n" + kLeds, {2, 10, "camera.width", "expected an integer"});
  ExpectError("camera:\n  width: \"64\"\n  height: 48\n" + kLeds,
              {2, 10, "camera.width", "got the quoted string \"64\""});
  ExpectError("camera: 5\n" + kLeds, {1, 9, "camera", "expected a mapping (camera settings)"});
  ExpectError(Camera("  exposure_us: [1]\n") + kLeds,
              {4, 16, "camera.exposure_us", "expected a number in [1, 1e+07] µs, got a list"});
  ExpectError(Camera("  exposure_us: .nan\n") + kLeds, {4, 16, "camera.exposure_us", "finite"});
  ExpectError(Camera("  device:\n") + kLeds, {4, 3, "camera.device", "expected a non-empty string, got nothing"});
  ExpectError(Camera("  pixel_format: MJPG\n") + kLeds,
              {4, 17, "camera.pixel_format", "unknown value 'MJPG'; expected one of YUYV | GREY | Y16 | RGB24"});
  ExpectError(Camera("  pixel_format: [YUYV]\n") + kLeds, {4, 17, "camera.pixel_format", "expected one of"});
  ExpectError(Camera("  transfer: gamma\n") + kLeds, {4, 13, "camera.transfer", "expected one of srgb | linear"});
  ExpectError(Camera("  white_balance: {auto: maybe}\n") + kLeds,
              {4, 25, "camera.white_balance.auto", "expected true or false"});
  ExpectError(Camera("  white_balance: on\n") + kLeds, {4, 18, "camera.white_balance", "expected a mapping"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1, cx: 1, cy: 1, distortion: [1, 2]}\n") + kLeds,
              {4, 62, "camera.intrinsics_guess.distortion", "[k1, k2, p1, p2, k3]"});
  ExpectError(Camera("") + "leds: {id: 0}\n", {4, 7, "leds", "expected a list of LEDs"});
  ExpectError(Camera("") + "leds: []\n", {4, 7, "leds", "expected at least 1 LEDs"});
  ExpectError(Camera("") + "leds:\n  - 5\n", {5, 5, "leds[0]", "expected a mapping (an LED"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, position_mm: [1, 0]}\n",
              {5, 35, "leds[0].position_mm", "expected [x, y, z] (3 numbers, mm), got a list"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, position_mm: [1, a, 5]}\n",
              {5, 39, "leds[0].position_mm[1]", "expected a number"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, active: up, position_mm: [1, 0, 5]}\n",
              {5, 30, "leds[0].active", "expected one of high | low"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, intensity: [1, 1], position_mm: [1, 0, 5]}\n",
              {5, 33, "leds[0].intensity", "[x, y, z]"});
  ExpectError(Camera("") + kLeds + "sequence: {order: 3}\n", {6, 19, "sequence.order", "expected a list of LED ids"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {family: tag25h9, tag_size_mm: 5, rows: 1, cols: 1}\n",
              {7, 28, "targets.apriltag_board.family", "expected one of tag36h11"});
  ExpectError(
      Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 5, rows: 1, cols: 1, skip_under_sample: 2}\n",
      {7, 73, "targets.apriltag_board.skip_under_sample", "true or false"});
  ExpectError(Camera("") + kLeds + "targets:\n  mirror_spheres: {radius_mm: 3}\n",
              {7, 19, "targets.mirror_spheres", "a list of mirror spheres"});
  ExpectError("format: photorig.rig/2\n" + Camera("") + kLeds, {1, 9, "format", "expected photorig.rig/1"});
  ExpectError("name: [a]\n" + Camera("") + kLeds, {1, 7, "name", "expected a non-empty string"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, chip: , position_mm: [1, 0, 5]}\n",
              {5, 22, "leds[0].chip", "non-empty string"});
}

TEST(RigParserErrors, OutOfRange) {
  ExpectError("camera:\n  width: 65\n  height: 48\n" + kLeds,
              {2, 10, "camera.width", "expected an even width, got 65"});
  EXPECT_NO_THROW(ParseRig("camera:\n  width: 65\n  height: 48\n  pixel_format: GREY\n" + kLeds, "grey.yaml"));
  ExpectError("camera:\n  width: 8\n  height: 48\n" + kLeds,
              {2, 10, "camera.width", "value 8 out of range; expected an integer in [16, 16384]"});
  ExpectError(Camera("  fps: 0\n") + kLeds, {4, 8, "camera.fps", "expected (0, 1000] frames per second"});
  ExpectError(Camera("  exposure_us: 0.5\n") + kLeds, {4, 16, "camera.exposure_us", "value 0.5 out of range"});
  ExpectError(Camera("  gain: -1\n") + kLeds, {4, 9, "camera.gain", "out of range"});
  ExpectError(Camera("  white_balance: {red_gain: 0}\n") + kLeds, {4, 29, "camera.white_balance.red_gain", "(0, 8]"});
  ExpectError(Camera("  white_balance: {blue_gain: 9}\n") + kLeds, {4, 30, "camera.white_balance.blue_gain", "(0, 8]"});
  ExpectError(Camera("  intrinsics_guess: {fx: 0, fy: 1, cx: 1, cy: 1}\n") + kLeds,
              {4, 26, "camera.intrinsics_guess.fx", "out of range"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1e7, cx: 1, cy: 1}\n") + kLeds,
              {4, 33, "camera.intrinsics_guess.fy", "out of range"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1, cx: 65, cy: 1}\n") + kLeds,
              {4, 40, "camera.intrinsics_guess.cx", "[0, 64] pixels"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1, cx: 6, cy: 49}\n") + kLeds,
              {4, 47, "camera.intrinsics_guess.cy", "[0, 48] pixels"});
  ExpectError(Camera("  intrinsics_guess: {fx: 1, fy: 1, cx: 6, cy: 4, distortion: [0, 0, 0, 0, 11]}\n") + kLeds,
              {4, 75, "camera.intrinsics_guess.distortion[4]", "[-10, 10]"});
  ExpectError(Camera("  mount: {position_mm: [0, 0, -1]}\n") + kLeds,
              {4, 24, "camera.mount.position_mm", "above the sample plane"});
  ExpectError(Camera("  mount: {position_mm: [0, 0, 5], look_at_mm: [0, 0, 5]}\n") + kLeds,
              {4, 47, "camera.mount.look_at_mm", "equals position_mm"});
  ExpectError(Camera("  mount: {position_mm: [0, 0, 5], up: [0, 0, 1]}\n") + kLeds,
              {4, 39, "camera.mount.up", "parallel to the viewing direction"});
  ExpectError(Camera("") + "leds:\n  - {id: -1, line: 4, position_mm: [1, 0, 5]}\n",
              {5, 10, "leds[0].id", "[0, 9999]"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 5000, position_mm: [1, 0, 5]}\n",
              {5, 19, "leds[0].line", "[0, 4095]"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, position_mm: [1, 0, 0]}\n",
              {5, 35, "leds[0].position_mm", "above the sample plane"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, position_mm: [1e9, 0, 1]}\n",
              {5, 36, "leds[0].position_mm[0]", "out of range"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, intensity: -1, position_mm: [1, 0, 5]}\n",
              {5, 33, "leds[0].intensity", "[0, 100]"});
  ExpectError(Camera("") + "leds:\n  - {id: 0, line: 4, max_on_ms: 0, position_mm: [1, 0, 5]}\n",
              {5, 33, "leds[0].max_on_ms", "(0, 600000] ms"});
  ExpectError(Camera("") + kLeds + "sequence: {settle_frames: 101}\n", {6, 27, "sequence.settle_frames", "[0, 100]"});
  ExpectError(Camera("") + kLeds + "sequence: {settle_ms: -1}\n", {6, 23, "sequence.settle_ms", "[0, 10000] ms"});
  ExpectError(Camera("") + kLeds + "sequence: {frames_per_state: 0}\n",
              {6, 30, "sequence.frames_per_state", "[1, 256]"});
  ExpectError(Camera("") + kLeds + "sequence: {dark_frames: 300}\n", {6, 25, "sequence.dark_frames", "[0, 256]"});
  ExpectError(Camera("") + kLeds + "sequence: {exposure_brackets_us: []}\n",
              {6, 34, "sequence.exposure_brackets_us", "at least 1"});
  ExpectError(Camera("") + kLeds + "sequence: {exposure_brackets_us: [100, 0]}\n",
              {6, 40, "sequence.exposure_brackets_us[1]", "[1, 1e+07] µs"});
  ExpectError(Camera("") + kLeds + "sequence: {order: [0, 9]}\n", {6, 23, "sequence.order[1]", "no LED has id 9"});
  ExpectError(Camera("") + kLeds + "sequence: {order: [0, 0]}\n", {6, 23, "sequence.order[1]", "listed twice"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 0, rows: 1, cols: 1}\n",
              {7, 33, "targets.apriltag_board.tag_size_mm", "(0, 1000] mm"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 8, rows: 0, cols: 1}\n",
              {7, 42, "targets.apriltag_board.rows", "[1, 100]"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 8, rows: 1, cols: 101}\n",
              {7, 51, "targets.apriltag_board.cols", "[1, 100]"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 8, rows: 1, cols: 1, spacing_mm: 1}\n",
              {7, 66, "targets.apriltag_board.spacing_mm", "at least tag_size_mm / 4"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 8, rows: 10, cols: 10, first_id: 500}\n",
              {7, 66, "targets.apriltag_board.first_id", "exceed tag36h11's 587 codes"});
  ExpectError(Camera("") + kLeds + "targets:\n  apriltag_board: {tag_size_mm: 8, rows: 30, cols: 30}\n",
              {7, 19, "targets.apriltag_board", "exceeds tag36h11's 587 codes"});
  ExpectError(Camera("") + kLeds + "targets:\n  mirror_spheres: [{radius_mm: 0, centre_mm: [0, 0, 1]}]\n",
              {7, 32, "targets.mirror_spheres[0].radius_mm", "(0, 1000] mm"});
  ExpectError(Camera("") + kLeds + "targets:\n  mirror_spheres: [{radius_mm: 2, centre_mm: [0, 0, -3]}]\n",
              {7, 46, "targets.mirror_spheres[0].centre_mm", "below the sample plane"});
  ExpectError(Camera("") + kLeds + "sample: {size_mm: [0, 3]}\n",
              {6, 19, "sample.size_mm", "positive width and height"});
  ExpectError(Camera("") + kLeds + "sample: {centre_mm: [0]}\n", {6, 21, "sample.centre_mm", "[x, y] (2 numbers, mm)"});
}

TEST(RigParserErrors, DuplicateLedsAndLines) {
  ExpectError(Camera("") +
                  "leds:\n"
                  "  - {id: 3, line: 4, position_mm: [1, 0, 5]}\n"
                  "  - {id: 3, line: 5, position_mm: [1, 0, 5]}\n",
              {6, 10, "leds[1].id", "duplicate LED id 3 (first given at line 5)"});
  ExpectError(Camera("") +
                  "leds:\n"
                  "  - {id: 3, chip: gpiochip1, line: 4, position_mm: [1, 0, 5]}\n"
                  "  - {id: 4, chip: gpiochip1, line: 4, position_mm: [1, 0, 5]}\n",
              {6, 36, "leds[1].line", "GPIO line gpiochip1:4 already used by the LED at line 5"});
  // Same line on another chip is fine.
  EXPECT_NO_THROW(ParseRig(Camera("") + "leds:\n"
                                        "  - {id: 3, chip: gpiochip0, line: 4, position_mm: [1, 0, 5]}\n"
                                        "  - {id: 4, chip: gpiochip1, line: 4, position_mm: [1, 0, 5]}\n",
                           "ok.yaml"));
}

TEST(RigLoad, FilesAndBundledNames) {
  testing::TempDir dir;
  testing::WriteText(dir / "r.yaml", kMinimal);
  EXPECT_EQ(LoadRig(dir / "r.yaml").name, "r");
  EXPECT_EQ(LoadRigOrBundled((dir / "r.yaml").string()).leds.size(), 2u);
  EXPECT_THROW(LoadRig(dir / "missing.yaml"), core::InputError);
  try {
    LoadRigOrBundled("no-such-rig");
    ADD_FAILURE() << "expected an error";
  } catch (const core::InputError& e) {
    EXPECT_NE(std::string(e.what()).find("dome-24"), std::string::npos) << e.what();
  }
  testing::WriteText(dir / "bad.yaml", std::string(kMinimal) + "extra: 1\n");
  try {
    LoadRig(dir / "bad.yaml");
    ADD_FAILURE() << "expected an error";
  } catch (const core::InputError& e) {
    EXPECT_EQ(e.location().file, (dir / "bad.yaml").string());
    EXPECT_EQ(e.location().line, 7);
  }
}

}  // namespace
}  // namespace photorig::rigconfig
