#include "core/capture_set.h"

#include <chrono>
#include <ctime>
#include <set>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"
#include "core/lights.h"
#include "core/safe_path.h"

namespace photorig::core {

namespace {
constexpr std::pair<StateKind, std::string_view> kStateKinds[] = {
    {StateKind::kLight, "light"},          {StateKind::kDark, "dark"},     {StateKind::kBoard, "board"},
    {StateKind::kBoardView, "board_view"}, {StateKind::kSphere, "sphere"}, {StateKind::kWhite, "white"},
    {StateKind::kAmbient, "ambient"}};
}  // namespace

std::string_view StateKindName(StateKind kind) {
  for (const auto& [k, name] : kStateKinds)
    if (k == kind) return name;
  return "light";
}

std::optional<StateKind> ParseStateKind(std::string_view name) {
  for (const auto& [k, n] : kStateKinds)
    if (n == name) return k;
  return std::nullopt;
}

std::string StateKindNames() {
  std::string out;
  const std::size_t n = std::size(kStateKinds);
  for (std::size_t i = 0; i < n; ++i)
    out += std::string(i == 0 ? "" : (i + 1 == n ? " or " : ", ")) + std::string(kStateKinds[i].second);
  return out;
}
namespace {

std::string NowIso8601() {
  const std::time_t t = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof(buf), "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace

int CaptureSet::FrameOfState(int state) const {
  for (std::size_t i = 0; i < frames.size(); ++i) {
    if (frames[i].state == state) return static_cast<int>(i);
  }
  return -1;
}

std::vector<int> CaptureSet::MissingStates() const {
  std::vector<bool> have(states.size(), false);
  for (const auto& f : frames) {
    if (f.state >= 0 && f.state < static_cast<int>(states.size())) have[f.state] = true;
  }
  std::vector<int> missing;
  for (std::size_t i = 0; i < states.size(); ++i) {
    if (!have[i]) missing.push_back(static_cast<int>(i));
  }
  return missing;
}

const CaptureLed* CaptureSet::FindLed(int id) const {
  for (const auto& led : leds) {
    if (led.id == id) return &led;
  }
  return nullptr;
}

nlohmann::json ToJson(const CaptureSet& set) {
  nlohmann::json j;
  j["format"] = kCaptureFormat;
  j["created"] = set.created.empty() ? NowIso8601() : set.created;
  j["complete"] = set.complete;
  j["rig"] = set.rig;
  j["camera"] = {{"width", set.camera.width},
                 {"height", set.camera.height},
                 {"pixel_format", set.camera.pixel_format},
                 {"exposure_us", set.camera.exposure_us},
                 {"gain", set.camera.gain}};
  auto& leds = j["leds"] = nlohmann::json::array();
  for (const auto& led : set.leds) {
    nlohmann::json l = {{"id", led.id}, {"intensity", Vec3Json(led.intensity)}};
    if (led.position_mm) l["position_mm"] = Vec3Json(*led.position_mm);
    if (led.direction) l["direction"] = Vec3Json(*led.direction);
    leds.push_back(l);
  }
  auto& states = j["states"] = nlohmann::json::array();
  for (const auto& s : set.states) {
    states.push_back(
        {{"name", s.name}, {"kind", StateKindName(s.kind)}, {"leds", s.leds}, {"exposures_us", s.exposures_us}});
  }
  auto& frames = j["frames"] = nlohmann::json::array();
  for (const auto& f : set.frames) {
    frames.push_back({{"state", f.state},
                      {"file", f.file},
                      {"exposure_us", f.exposure_us},
                      {"frames_averaged", f.frames_averaged},
                      {"timestamp_ns", f.timestamp_ns},
                      {"sequence", f.sequence},
                      {"hdr", f.hdr}});
  }
  if (!set.calibration.empty()) j["calibration"] = set.calibration;
  if (!set.mask.empty()) j["mask"] = set.mask;
  if (!set.extra.empty()) j["extra"] = set.extra;
  return j;
}

CaptureSet CaptureSetFromJson(const nlohmann::json& doc, const std::filesystem::path& source) {
  const JsonReader r(doc, source);
  if (!doc.is_object()) r.Fail("a JSON object (a photorig capture set)");
  const std::string format = r.At("format").String();
  if (format != kCaptureFormat) {
    r.At("format").Fail(std::string("\"") + kCaptureFormat + "\" (this build reads version 1)");
  }
  CaptureSet set;
  set.created = r.String("created", "");
  set.complete = r.Has("complete") ? r.At("complete").Bool() : false;
  if (r.Has("rig")) set.rig = doc["rig"];
  const JsonReader cam = r.At("camera");
  set.camera.width = static_cast<int>(cam.At("width").Int());
  set.camera.height = static_cast<int>(cam.At("height").Int());
  if (set.camera.width <= 0 || set.camera.height <= 0) cam.At("width").Fail("a positive image size");
  set.camera.pixel_format = cam.String("pixel_format", "");
  set.camera.exposure_us = cam.Number("exposure_us", 0.0);
  if (!(set.camera.exposure_us >= 0)) cam.At("exposure_us").Fail("an exposure in µs > 0 (or 0 / absent: unknown)");
  set.camera.gain = cam.Number("gain", 0.0);

  std::set<int> led_ids;
  const JsonReader leds = r.At("leds");
  for (std::size_t i = 0; i < leds.ArraySize(); ++i) {
    const JsonReader l = leds.At(i);
    CaptureLed led;
    led.id = static_cast<int>(l.At("id").Int());
    if (!led_ids.insert(led.id).second) l.At("id").Fail("a unique LED id (this one is duplicated)");
    if (l.Has("intensity")) {
      const Eigen::Vector3d v = l.At("intensity").Vec3();
      if ((v.array() < 0).any() || (v.array() > 1e30).any()) l.At("intensity").Fail("RGB intensities in [0, 1e30]");
      led.intensity = v.cast<float>();
    }
    if (l.Has("position_mm")) led.position_mm = l.At("position_mm").Vec3();
    if (l.Has("direction")) {
      Eigen::Vector3d d = l.At("direction").Vec3();
      if (!NormalizeDirection(&d)) l.At("direction").Fail("a non-zero direction vector");
      led.direction = d;
    }
    set.leds.push_back(led);
  }

  std::set<std::string> names;
  const JsonReader states = r.At("states");
  for (std::size_t i = 0; i < states.ArraySize(); ++i) {
    const JsonReader s = states.At(i);
    CaptureState state;
    state.name = s.At("name").String();
    if (!names.insert(state.name).second) s.At("name").Fail("a unique state name");
    const auto kind = ParseStateKind(s.String("kind", "light"));
    if (!kind) s.At("kind").Fail("one of " + StateKindNames());
    state.kind = *kind;
    if (s.Has("leds")) {
      const JsonReader lr = s.At("leds");
      for (std::size_t k = 0; k < lr.ArraySize(); ++k) {
        const int id = static_cast<int>(lr.At(k).Int());
        if (!led_ids.count(id)) lr.At(k).Fail("the id of an LED listed under /leds");
        state.leds.push_back(id);
      }
    }
    if (s.Has("exposures_us")) {
      const JsonReader er = s.At("exposures_us");
      for (std::size_t k = 0; k < er.ArraySize(); ++k) {
        const double e = er.At(k).Number();
        if (e <= 0) er.At(k).Fail("a positive exposure in microseconds");
        state.exposures_us.push_back(e);
      }
    }
    set.states.push_back(state);
  }

  std::set<int> framed;
  const JsonReader frames = r.At("frames");
  for (std::size_t i = 0; i < frames.ArraySize(); ++i) {
    const JsonReader f = frames.At(i);
    CaptureFrame frame;
    frame.state = static_cast<int>(f.At("state").Int());
    if (frame.state < 0 || frame.state >= static_cast<int>(set.states.size()))
      f.At("state").Fail("an index into /states (0.." + std::to_string(int(set.states.size()) - 1) + ")");
    if (!framed.insert(frame.state).second) f.At("state").Fail("a state that has no other frame");
    frame.file = f.At("file").String();
    if (!IsSafeRelativePath(frame.file)) f.At("file").Fail("a relative path inside the capture folder (no '..')");
    frame.exposure_us = f.Number("exposure_us", 0.0);
    if (!(frame.exposure_us >= 0)) f.At("exposure_us").Fail("an exposure in µs > 0 (or 0 / absent: the camera's)");
    frame.frames_averaged = f.Has("frames_averaged") ? static_cast<int>(f.At("frames_averaged").Int()) : 1;
    frame.timestamp_ns = f.Has("timestamp_ns") ? f.At("timestamp_ns").Int() : 0;
    if (f.Has("sequence")) {
      const JsonReader sq = f.At("sequence");
      for (std::size_t k = 0; k < sq.ArraySize(); ++k) frame.sequence.push_back(sq.At(k).Int());
    }
    frame.hdr = f.Has("hdr") ? f.At("hdr").Bool() : false;
    set.frames.push_back(frame);
  }
  set.calibration = r.String("calibration", "");
  if (!set.calibration.empty() && !IsSafeRelativePath(set.calibration))
    r.At("calibration").Fail("a relative path inside the capture folder");
  set.mask = r.String("mask", "");
  if (!set.mask.empty() && !IsSafeRelativePath(set.mask))
    r.At("mask").Fail("a relative path inside the capture folder");
  if (r.Has("extra")) set.extra = doc["extra"];
  return set;
}

CaptureSet ReadCaptureSet(const std::filesystem::path& dir_or_file) {
  std::filesystem::path file = dir_or_file;
  std::error_code ec;
  if (std::filesystem::is_directory(dir_or_file, ec)) file = dir_or_file / "capture.json";
  const std::string text = ReadFile(file);
  return CaptureSetFromJson(JsonReader::Parse(text, file), file);
}

void WriteCaptureSet(const std::filesystem::path& dir, const CaptureSet& set) {
  WriteFileAtomic(dir / "capture.json", ToJson(set).dump(2) + "\n");
}

}  // namespace photorig::core
