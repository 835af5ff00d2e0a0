#include "capture/replay/recording.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "core/error.h"
#include "core/fs.h"

namespace photorig::capture {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

template <typename T>
T Get(const json& j, const char* key, const fs::path& file, const std::string& where) {
  if (!j.is_object() || !j.contains(key)) {
    throw core::InputError({file.string(), 0, 0, where + key}, std::string("missing key '") + key + "'");
  }
  try {
    return j.at(key).get<T>();
  } catch (const json::exception&) {
    throw core::InputError({file.string(), 0, 0, where + key}, std::string("wrong type for '") + key + "'");
  }
}

bool SafeRelative(const std::string& p) {
  if (p.empty()) return false;
  const fs::path path(p);
  if (path.is_absolute()) return false;
  for (const auto& part : path) {
    if (part == "..") return false;
  }
  return true;
}

}  // namespace

const RecordedState* Recording::Find(const std::vector<int>& leds, double exposure_us) const {
  std::vector<int> want = leds;
  std::sort(want.begin(), want.end());
  const RecordedState* best = nullptr;
  for (const auto& s : states) {
    if (s.leds != want) continue;
    if (best == nullptr || std::abs(s.exposure_us - exposure_us) < std::abs(best->exposure_us - exposure_us)) best = &s;
  }
  return best;
}

Recording ReadRecording(const fs::path& dir_in) {
  fs::path dir = dir_in;
  if (!fs::exists(dir / "recording.json") && fs::exists(dir / "recording" / "recording.json")) dir = dir / "recording";
  const fs::path file = dir / "recording.json";
  json j;
  try {
    j = json::parse(core::ReadFile(file));
  } catch (const json::parse_error& e) {
    throw core::InputError({file.string(), 0, 0, ""}, std::string("not valid JSON: ") + e.what());
  }
  const auto format = Get<std::string>(j, "format", file, "");
  if (format != kRecordingFormat) {
    throw core::InputError({file.string(), 0, 0, "format"}, "expected \"" + std::string(kRecordingFormat) + "\", got \"" + format + "\"");
  }
  Recording r;
  const json& cam = j.contains("camera") ? j["camera"] : json();
  r.format.width = Get<int>(cam, "width", file, "camera.");
  r.format.height = Get<int>(cam, "height", file, "camera.");
  const auto pf = Get<std::string>(cam, "pixel_format", file, "camera.");
  const auto fourcc = ParseFourcc(pf);
  if (!fourcc) throw core::InputError({file.string(), 0, 0, "camera.pixel_format"}, "unknown pixel format \"" + pf + "\"");
  r.format.fourcc = *fourcc;
  r.fps = Get<double>(cam, "fps", file, "camera.");
  if (!(r.fps > 0 && r.fps <= 10000)) throw core::InputError({file.string(), 0, 0, "camera.fps"}, "expected (0, 10000]");
  if (r.format.width < 1 || r.format.height < 1 || r.format.width > 16384 || r.format.height > 16384) {
    throw core::InputError({file.string(), 0, 0, "camera.width"}, "expected a size in [1, 16384]");
  }
  const int bpp = FourccBytesPerPixel(r.format.fourcc);
  r.format.bytes_per_line = cam.value("bytes_per_line", r.format.width * bpp);
  r.format.image_size = r.format.bytes_per_line * r.format.height;
  if (!j.contains("states") || !j["states"].is_array() || j["states"].empty()) {
    throw core::InputError({file.string(), 0, 0, "states"}, "expected a non-empty array");
  }
  for (std::size_t i = 0; i < j["states"].size(); ++i) {
    const json& s = j["states"][i];
    const std::string where = "states[" + std::to_string(i) + "].";
    RecordedState st;
    st.name = s.value("name", "state" + std::to_string(i));
    st.leds = Get<std::vector<int>>(s, "leds", file, where);
    std::sort(st.leds.begin(), st.leds.end());
    st.exposure_us = Get<double>(s, "exposure_us", file, where);
    const json frames = s.contains("frames") ? s["frames"] : json();
    if (!frames.is_array() || frames.empty()) throw core::InputError({file.string(), 0, 0, where + "frames"}, "expected a non-empty array");
    for (std::size_t k = 0; k < frames.size(); ++k) {
      const std::string fw = where + "frames[" + std::to_string(k) + "].";
      RecordedFrame f;
      f.file = Get<std::string>(frames[k], "file", file, fw);
      if (!SafeRelative(f.file)) throw core::InputError({file.string(), 0, 0, fw + "file"}, "expected a relative path inside the recording");
      f.timestamp_ns = frames[k].value("timestamp_ns", int64_t{0});
      f.sequence = frames[k].value("sequence", int64_t(k));
      const std::string data = core::ReadFile(dir / f.file);
      if (bpp > 0 && data.size() < std::size_t(r.format.bytes_per_line) * r.format.height) {
        throw core::InputError({(dir / f.file).string(), 0, 0, fw + "file"},
                               "has " + std::to_string(data.size()) + " bytes, expected " +
                                   std::to_string(std::size_t(r.format.bytes_per_line) * r.format.height));
      }
      f.bytes.assign(data.begin(), data.end());
      st.frames.push_back(std::move(f));
    }
    r.states.push_back(std::move(st));
  }
  if (j.contains("gpio_events") && j["gpio_events"].is_array()) {
    for (const auto& e : j["gpio_events"]) {
      LedEvent ev;
      ev.t_ns = e.value("t_ns", int64_t{0});
      ev.id = e.value("led", 0);
      ev.chip = e.value("chip", "");
      ev.line = e.value("line", 0);
      ev.level = e.value("level", 0);
      ev.lit = e.value("lit", ev.level != 0);
      r.gpio_events.push_back(ev);
    }
  }
  return r;
}

void WriteRecording(const fs::path& dir, const Recording& rec) {
  fs::create_directories(dir / "frames");
  json states = json::array();
  for (const auto& s : rec.states) {
    json frames = json::array();
    for (const auto& f : s.frames) {
      PHOTORIG_CHECK(SafeRelative(f.file));
      fs::create_directories((dir / f.file).parent_path());
      core::WriteFileAtomic(dir / f.file, std::string_view(reinterpret_cast<const char*>(f.bytes.data()), f.bytes.size()));
      frames.push_back({{"file", f.file}, {"timestamp_ns", f.timestamp_ns}, {"sequence", f.sequence}});
    }
    states.push_back({{"name", s.name}, {"leds", s.leds}, {"exposure_us", s.exposure_us}, {"frames", frames}});
  }
  json events = json::array();
  for (const auto& e : rec.gpio_events) {
    events.push_back({{"t_ns", e.t_ns}, {"led", e.id}, {"chip", e.chip}, {"line", e.line}, {"level", e.level}, {"lit", e.lit}});
  }
  std::string pf = FourccText(rec.format.fourcc);
  if (rec.format.fourcc == kFourccY16) pf = "Y16";
  if (rec.format.fourcc == kFourccRgb24) pf = "RGB24";
  const json j = {{"format", kRecordingFormat},
                  {"camera",
                   {{"width", rec.format.width},
                    {"height", rec.format.height},
                    {"pixel_format", pf},
                    {"fps", rec.fps},
                    {"bytes_per_line", rec.format.bytes_per_line}}},
                  {"states", states},
                  {"gpio_events", events}};
  core::WriteFileAtomic(dir / "recording.json", j.dump(1));
}

Recording SynthesizeRecording(const rigconfig::Rig& rig, const SynthRecordingOptions& o) {
  PHOTORIG_CHECK(o.width > 0 && o.height > 0 && o.frames_per_state > 0);
  Recording rec;
  rec.fps = o.fps;
  rec.format.fourcc = o.fourcc;
  rec.format.width = o.width;
  rec.format.height = o.height;
  const int bpp = FourccBytesPerPixel(o.fourcc);
  PHOTORIG_CHECK(bpp > 0);
  rec.format.bytes_per_line = o.width * bpp;
  rec.format.image_size = rec.format.bytes_per_line * o.height;
  std::mt19937 rng(o.seed);
  const std::vector<double> exposures = rig.Exposures();
  const double ref = *std::max_element(exposures.begin(), exposures.end());
  std::vector<std::vector<int>> sets;
  if (o.include_dark) sets.push_back({});
  for (const auto& led : rig.leds) sets.push_back({led.id});
  int64_t seq = 0;
  for (std::size_t si = 0; si < sets.size(); ++si) {
    for (double e : exposures) {
      RecordedState st;
      st.leds = sets[si];
      st.exposure_us = e;
      st.name = (sets[si].empty() ? std::string("dark") : "led" + std::to_string(sets[si][0])) + "-e" +
                std::to_string(static_cast<int64_t>(e));
      // A level unique to the state (dark is near black), scaled by exposure; a pattern
      // unique to the state in x so that no two states share an image.
      const double level = sets[si].empty() ? 6.0 : 30.0 + 190.0 * double(si) / double(sets.size());
      const double scale = e / ref;
      for (int k = 0; k < o.frames_per_state; ++k) {
        RecordedFrame f;
        f.file = "frames/" + st.name + "-" + std::to_string(k) + ".raw";
        f.sequence = seq++;
        f.timestamp_ns = static_cast<int64_t>(f.sequence * 1e9 / o.fps);
        f.bytes.assign(std::size_t(rec.format.bytes_per_line) * o.height, 0);
        std::uniform_int_distribution<int> noise(-2, 2);
        for (int y = 0; y < o.height; ++y) {
          for (int x = 0; x < o.width; ++x) {
            const double pattern = 12.0 * std::sin(0.3 * x * (1 + si % 5) + 0.2 * y + si);
            const int v = std::clamp(static_cast<int>(std::lround((level + pattern) * scale)) +
                                         (o.frames_per_state > 1 ? noise(rng) : 0), 0, 255);
            uint8_t* p = f.bytes.data() + std::size_t(y) * rec.format.bytes_per_line + std::size_t(x) * bpp;
            switch (o.fourcc) {
              case kFourccYuyv:
                p[0] = static_cast<uint8_t>(v);
                // Chroma per state: U on even pixels, V on odd ones.
                p[1] = static_cast<uint8_t>(128 + ((x % 2 == 0) ? int(si * 7 % 40) - 20 : 20 - int(si * 11 % 40)));
                break;
              case kFourccGrey: p[0] = static_cast<uint8_t>(v); break;
              case kFourccY16: {
                const uint16_t w = static_cast<uint16_t>(v * 257);
                p[0] = static_cast<uint8_t>(w & 0xff);
                p[1] = static_cast<uint8_t>(w >> 8);
                break;
              }
              case kFourccRgb24:
                p[0] = static_cast<uint8_t>(v);
                p[1] = static_cast<uint8_t>(std::clamp(v + int(si % 7) * 3 - 9, 0, 255));
                p[2] = static_cast<uint8_t>(std::clamp(v - int(si % 5) * 4 + 8, 0, 255));
                break;
              default: p[0] = static_cast<uint8_t>(v); break;
            }
          }
        }
        st.frames.push_back(std::move(f));
      }
      rec.states.push_back(std::move(st));
    }
  }
  return rec;
}

}  // namespace photorig::capture
