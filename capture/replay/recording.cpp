#include "capture/replay/recording.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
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
  // A "board" state (every LED lit at a short exposure) only when nothing else matches.
  for (int pass = 0; pass < 2 && best == nullptr; ++pass) {
    for (const auto& s : states) {
      if (s.leds != want || (pass == 0) == (s.kind == "board")) continue;
      if (best == nullptr || std::abs(s.exposure_us - exposure_us) < std::abs(best->exposure_us - exposure_us))
        best = &s;
    }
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
    throw core::InputError({file.string(), 0, 0, "format"},
                           "expected \"" + std::string(kRecordingFormat) + "\", got \"" + format + "\"");
  }
  Recording r;
  const json& cam = j.contains("camera") ? j["camera"] : json();
  r.format.width = Get<int>(cam, "width", file, "camera.");
  r.format.height = Get<int>(cam, "height", file, "camera.");
  const auto pf = Get<std::string>(cam, "pixel_format", file, "camera.");
  const auto fourcc = ParseFourcc(pf);
  if (!fourcc || FourccBytesPerPixel(*fourcc) == 0) {
    throw core::InputError({file.string(), 0, 0, "camera.pixel_format"},
                           "expected YUYV, GREY, Y16 or RGB24, got \"" + pf + "\"");
  }
  r.format.fourcc = *fourcc;
  r.fps = Get<double>(cam, "fps", file, "camera.");
  if (!(r.fps > 0 && r.fps <= 10000))
    throw core::InputError({file.string(), 0, 0, "camera.fps"}, "expected (0, 10000]");
  if (r.format.width < 1 || r.format.height < 1 || r.format.width > 16384 || r.format.height > 16384) {
    throw core::InputError({file.string(), 0, 0, "camera.width"}, "expected a size in [1, 16384]");
  }
  const int bpp = FourccBytesPerPixel(r.format.fourcc);
  r.format.bytes_per_line = cam.value("bytes_per_line", r.format.width * bpp);
  if (r.format.bytes_per_line < r.format.width * bpp) {
    throw core::InputError({file.string(), 0, 0, "camera.bytes_per_line"}, "smaller than width × bytes per pixel");
  }
  r.format.image_size = r.format.bytes_per_line * r.format.height;
  const std::size_t frame_bytes = std::size_t(r.format.bytes_per_line) * r.format.height;

  // frames[]: by sequence number.
  struct FrameInfo {
    RecordedFrame frame;
    double exposure_us = 0;
  };
  std::map<int64_t, FrameInfo> frames;
  if (!j.contains("frames") || !j["frames"].is_array())
    throw core::InputError({file.string(), 0, 0, "frames"}, "expected an array");
  for (std::size_t k = 0; k < j["frames"].size(); ++k) {
    const json& f = j["frames"][k];
    const std::string where = "frames[" + std::to_string(k) + "].";
    FrameInfo info;
    info.frame.sequence = Get<int64_t>(f, "sequence", file, where);
    info.frame.file = Get<std::string>(f, "file", file, where);
    if (!SafeRelative(info.frame.file))
      throw core::InputError({file.string(), 0, 0, where + "file"}, "expected a relative path inside the recording");
    info.frame.timestamp_ns = f.value("timestamp_ns", int64_t{0});
    info.frame.settled = f.value("settled", true);
    info.exposure_us = Get<double>(f, "exposure_us", file, where);
    if (!frames.emplace(info.frame.sequence, info).second) {
      throw core::InputError({file.string(), 0, 0, where + "sequence"}, "duplicated sequence number");
    }
  }
  if (!j.contains("states") || !j["states"].is_array() || j["states"].empty()) {
    throw core::InputError({file.string(), 0, 0, "states"}, "expected a non-empty array");
  }
  for (std::size_t i = 0; i < j["states"].size(); ++i) {
    const json& s = j["states"][i];
    const std::string where = "states[" + std::to_string(i) + "].";
    const auto name = Get<std::string>(s, "name", file, where);
    auto leds = Get<std::vector<int>>(s, "leds", file, where);
    std::sort(leds.begin(), leds.end());
    const auto seqs = Get<std::vector<int64_t>>(s, "frames", file, where);
    // Group by exposure, keeping the settled frames (all of them when none is settled).
    std::vector<RecordedState> by_exposure;
    for (int64_t q : seqs) {
      const auto it = frames.find(q);
      if (it == frames.end())
        throw core::InputError({file.string(), 0, 0, where + "frames"},
                               "sequence " + std::to_string(q) + " is not in frames[]");
      RecordedState* st = nullptr;
      for (auto& e : by_exposure) {
        if (e.exposure_us == it->second.exposure_us) st = &e;
      }
      if (st == nullptr) {
        by_exposure.push_back({name, s.value("kind", "light"), leds, it->second.exposure_us, {}});
        st = &by_exposure.back();
      }
      st->frames.push_back(it->second.frame);
    }
    for (auto& st : by_exposure) {
      const bool any_settled =
          std::any_of(st.frames.begin(), st.frames.end(), [](const RecordedFrame& f) { return f.settled; });
      if (any_settled) {
        st.frames.erase(
            std::remove_if(st.frames.begin(), st.frames.end(), [](const RecordedFrame& f) { return !f.settled; }),
            st.frames.end());
      }
      for (auto& f : st.frames) {
        const std::string data = core::ReadFile(dir / f.file);
        if (data.size() != frame_bytes) {
          throw core::InputError(
              {(dir / f.file).string(), 0, 0, where + "frames"},
              "has " + std::to_string(data.size()) + " bytes, expected " + std::to_string(frame_bytes));
        }
        f.bytes.assign(data.begin(), data.end());
      }
      r.states.push_back(std::move(st));
    }
  }
  if (j.contains("gpio_events") && j["gpio_events"].is_array()) {
    for (const auto& e : j["gpio_events"]) {
      LedEvent ev;
      ev.t_ns = e.value("timestamp_ns", int64_t{0});
      ev.id = e.value("led", 0);
      ev.chip = e.value("chip", "");
      ev.line = e.value("line", 0);
      ev.level = e.value("value", 0);
      ev.lit = e.value("on", false);
      r.gpio_events.push_back(ev);
    }
  }
  return r;
}

void WriteRecording(const fs::path& dir, const Recording& rec) {
  fs::create_directories(dir / "frames");
  json frames = json::array();
  json states = json::array();
  std::map<std::string, std::size_t> state_index;
  for (const auto& s : rec.states) {
    auto it = state_index.find(s.name);
    if (it == state_index.end()) {
      it = state_index.emplace(s.name, states.size()).first;
      states.push_back({{"name", s.name}, {"kind", s.kind}, {"leds", s.leds}, {"frames", json::array()}});
    }
    for (const auto& f : s.frames) {
      PHOTORIG_CHECK(SafeRelative(f.file));
      fs::create_directories((dir / f.file).parent_path());
      core::WriteFileAtomic(dir / f.file,
                            std::string_view(reinterpret_cast<const char*>(f.bytes.data()), f.bytes.size()));
      frames.push_back({{"sequence", f.sequence},
                        {"timestamp_ns", f.timestamp_ns},
                        {"file", f.file},
                        {"state", s.name},
                        {"settled", f.settled},
                        {"exposure_us", s.exposure_us},
                        {"bytes", f.bytes.size()}});
      states[it->second]["frames"].push_back(f.sequence);
    }
  }
  json events = json::array();
  for (const auto& e : rec.gpio_events) {
    events.push_back({{"timestamp_ns", e.t_ns},
                      {"led", e.id},
                      {"chip", e.chip},
                      {"line", e.line},
                      {"value", e.level},
                      {"on", e.lit}});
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
                    {"bytes_per_line", rec.format.bytes_per_line},
                    {"ycbcr", rec.format.fourcc == kFourccYuyv ? "bt601-full" : "none"},
                    {"timestamp", "start of exposure"}}},
                  {"states", states},
                  {"frames", frames},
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
      st.name = sets[si].empty() ? std::string("dark") : rigconfig::LedStateName(sets[si][0]);
      st.kind = sets[si].empty() ? "dark" : "light";
      // A level unique to the state (dark is near black), scaled by exposure; a pattern
      // unique to the state in x so that no two states share an image.
      const double level = sets[si].empty() ? 6.0 : 30.0 + 190.0 * double(si) / double(sets.size());
      const double scale = e / ref;
      for (int k = 0; k < o.frames_per_state; ++k) {
        RecordedFrame f;
        f.sequence = seq++;
        char file[32];
        std::snprintf(file, sizeof(file), "frames/%06lld.raw", static_cast<long long>(f.sequence));
        f.file = file;
        f.timestamp_ns = static_cast<int64_t>(f.sequence * 1e9 / o.fps);
        f.bytes.assign(std::size_t(rec.format.bytes_per_line) * o.height, 0);
        std::uniform_int_distribution<int> noise(-2, 2);
        for (int y = 0; y < o.height; ++y) {
          for (int x = 0; x < o.width; ++x) {
            const double pattern = 12.0 * std::sin(0.3 * x * (1 + si % 5) + 0.2 * y + si);
            const int v = std::clamp(
                static_cast<int>(std::lround((level + pattern) * scale)) + (o.frames_per_state > 1 ? noise(rng) : 0), 0,
                255);
            uint8_t* p = f.bytes.data() + std::size_t(y) * rec.format.bytes_per_line + std::size_t(x) * bpp;
            switch (o.fourcc) {
              case kFourccYuyv:
                p[0] = static_cast<uint8_t>(v);
                // Chroma per state: U on even pixels, V on odd ones.
                p[1] = static_cast<uint8_t>(128 + ((x % 2 == 0) ? int(si * 7 % 40) - 20 : 20 - int(si * 11 % 40)));
                break;
              case kFourccGrey:
                p[0] = static_cast<uint8_t>(v);
                break;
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
              default:
                p[0] = static_cast<uint8_t>(v);
                break;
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
