#include "rig-config/recording.h"

#include <cstdio>
#include <set>

#include "core/error.h"
#include "core/fs.h"
#include "core/json_util.h"
#include "core/safe_path.h"

namespace photorig::rigconfig {
namespace {

namespace fs = std::filesystem;
using core::JsonReader;
using nlohmann::json;

PixelFormat ParsePixelFormat(const JsonReader& r) {
  const std::string s = r.String();
  // The rig's names, and the four characters V4L2 uses for the two that differ.
  if (s == "YUYV") return PixelFormat::kYuyv;
  if (s == "GREY") return PixelFormat::kGrey;
  if (s == "Y16" || s == "Y16 ") return PixelFormat::kY16;
  if (s == "RGB24" || s == "RGB3") return PixelFormat::kRgb24;
  r.Fail("YUYV, GREY, Y16 or RGB24");
}

int IntIn(const JsonReader& r, int64_t lo, int64_t hi) {
  const int64_t v = r.Int();
  if (v < lo || v > hi) r.Fail("an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return static_cast<int>(v);
}

RecordingCamera ReadCamera(const JsonReader& r) {
  RecordingCamera c;
  c.width = IntIn(r.At("width"), 1, 16384);
  c.height = IntIn(r.At("height"), 1, 16384);
  c.pixel_format = ParsePixelFormat(r.At("pixel_format"));
  c.fps = r.At("fps").Number();
  if (!(c.fps > 0 && c.fps <= 10000)) r.At("fps").Fail("frames per second in (0, 10000]");
  const int min_bpl = c.width * BytesPerPixel(c.pixel_format);
  c.bytes_per_line = r.Has("bytes_per_line") ? IntIn(r.At("bytes_per_line"), min_bpl, 1 << 20) : min_bpl;
  if (r.Has("transfer")) {
    const std::string t = r.At("transfer").String();
    if (t == "srgb") {
      c.transfer = Transfer::kSrgb;
    } else if (t == "linear") {
      c.transfer = Transfer::kLinear;
    } else {
      r.At("transfer").Fail("srgb or linear");
    }
  }
  c.timestamp = r.String("timestamp", c.timestamp);
  return c;
}

RecordingFrame ReadFrame(const JsonReader& r) {
  RecordingFrame f;
  f.sequence = r.At("sequence").Int();
  f.file = r.At("file").String();
  if (!core::IsSafeRelativePath(f.file)) r.At("file").Fail("a relative path inside the recording (no '..')");
  f.timestamp_ns = r.Has("timestamp_ns") ? r.At("timestamp_ns").Int() : 0;
  f.state = r.String("state", "");
  f.settled = r.Has("settled") ? r.At("settled").Bool() : true;
  if (r.Has("blend")) {
    const JsonReader b = r.At("blend");
    for (std::size_t i = 0; i < b.ArraySize(); ++i)
      f.blend.push_back({b.At(i).At("state").String(), b.At(i).At("weight").Number()});
  }
  f.exposure_us = r.At("exposure_us").Number();
  f.bytes = r.Has("bytes") ? static_cast<std::size_t>(r.At("bytes").Int()) : 0;
  return f;
}

RecordingState ReadState(const JsonReader& r, const std::set<int64_t>& sequences) {
  RecordingState s;
  s.name = r.At("name").String();
  const auto kind = core::ParseStateKind(r.String("kind", "light"));
  if (!kind) r.At("kind").Fail("one of " + core::StateKindNames());
  s.kind = *kind;
  const JsonReader leds = r.At("leds");
  for (std::size_t i = 0; i < leds.ArraySize(); ++i) s.leds.push_back(IntIn(leds.At(i), 0, 9999));
  const JsonReader frames = r.At("frames");
  for (std::size_t i = 0; i < frames.ArraySize(); ++i) {
    s.frames.push_back(frames.At(i).Int());
    if (!sequences.count(s.frames.back())) frames.At(i).Fail("a sequence number listed in frames[]");
  }
  return s;
}

}  // namespace

fs::path RecordingJsonPath(const fs::path& dir) {
  if (!fs::exists(dir / "recording.json") && fs::exists(dir / "recording" / "recording.json"))
    return dir / "recording" / "recording.json";
  return dir / "recording.json";
}

RecordingIndex ReadRecordingIndex(const fs::path& dir) {
  const fs::path file = RecordingJsonPath(dir);
  const json j = JsonReader::Parse(core::ReadFile(file), file);
  const JsonReader r(j, file);
  if (r.At("format").String() != kRecordingFormat) r.At("format").Fail(std::string("\"") + kRecordingFormat + "\"");
  RecordingIndex index;
  index.created = r.String("created", "");
  if (r.Has("rig")) index.rig = r.At("rig").json();
  index.camera = ReadCamera(r.At("camera"));
  if (r.Has("timing")) {
    const JsonReader t = r.At("timing");
    RecordingTiming timing;
    timing.delivery_delay_frames = t.Number("delivery_delay_frames", timing.delivery_delay_frames);
    timing.switch_delay_us = t.Number("switch_delay_us", timing.switch_delay_us);
    timing.led_latency_us = t.Number("led_latency_us", timing.led_latency_us);
    timing.frame_jitter_us = t.Number("frame_jitter_us", timing.frame_jitter_us);
    index.timing = timing;
  }
  if (r.Has("leds")) {
    const JsonReader leds = r.At("leds");
    for (std::size_t i = 0; i < leds.ArraySize(); ++i) {
      const JsonReader l = leds.At(i);
      index.leds.push_back({IntIn(l.At("id"), 0, 9999), l.At("chip").String(), IntIn(l.At("line"), 0, 4095),
                            l.String("active", "high") != "low"});
    }
  }
  const JsonReader frames = r.At("frames");
  std::set<int64_t> sequences;
  for (std::size_t k = 0; k < frames.ArraySize(); ++k) {
    index.frames.push_back(ReadFrame(frames.At(k)));
    if (!sequences.insert(index.frames.back().sequence).second)
      frames.At(k).At("sequence").Fail("a sequence number not used by an earlier frame");
  }
  const JsonReader states = r.At("states");
  if (states.ArraySize() == 0) states.Fail("a non-empty array of states");
  for (std::size_t i = 0; i < states.ArraySize(); ++i) index.states.push_back(ReadState(states.At(i), sequences));
  if (r.Has("gpio_events")) {
    const JsonReader events = r.At("gpio_events");
    for (std::size_t i = 0; i < events.ArraySize(); ++i) {
      const JsonReader e = events.At(i);
      RecordingGpioEvent ev;
      ev.timestamp_ns = e.Has("timestamp_ns") ? e.At("timestamp_ns").Int() : 0;
      ev.chip = e.String("chip", "");
      ev.line = e.Has("line") ? IntIn(e.At("line"), 0, 4095) : 0;
      ev.value = e.Has("value") ? IntIn(e.At("value"), 0, 1) : 0;
      ev.led = e.Has("led") ? IntIn(e.At("led"), 0, 9999) : 0;
      ev.on = e.Has("on") ? e.At("on").Bool() : false;
      index.gpio_events.push_back(ev);
    }
  }
  return index;
}

std::vector<uint8_t> ReadRecordingFrame(const fs::path& dir, const RecordingCamera& camera,
                                        const RecordingFrame& frame) {
  const fs::path path = dir / frame.file;
  const std::string data = core::ReadFile(path);
  if (data.size() != camera.FrameBytes()) {
    throw core::InputError({path.string(), 0, 0, ""}, "has " + std::to_string(data.size()) + " bytes, expected " +
                                                          std::to_string(camera.FrameBytes()) +
                                                          " (bytes_per_line × height)");
  }
  return std::vector<uint8_t>(data.begin(), data.end());
}

void WriteRecordingFrame(const fs::path& dir, const RecordingFrame& frame, std::string_view bytes) {
  PHOTORIG_CHECK(core::IsSafeRelativePath(frame.file));
  fs::create_directories((dir / frame.file).parent_path());
  core::WriteFileAtomic(dir / frame.file, bytes);
}

void WriteRecordingIndex(const fs::path& dir, const RecordingIndex& index) {
  const RecordingCamera& c = index.camera;
  json camera = {{"width", c.width},
                 {"height", c.height},
                 {"pixel_format", ToString(c.pixel_format)},
                 {"bytes_per_line", c.BytesPerLine()},
                 {"ycbcr", c.pixel_format == PixelFormat::kYuyv ? "bt601-full" : "none"},
                 {"fps", c.fps},
                 {"frame_interval_ns", 1e9 / c.fps},
                 {"timestamp", c.timestamp}};
  if (c.transfer) camera["transfer"] = ToString(*c.transfer);
  json states = json::array();
  for (const RecordingState& s : index.states)
    states.push_back({{"name", s.name}, {"kind", core::StateKindName(s.kind)}, {"leds", s.leds}, {"frames", s.frames}});
  json frames = json::array();
  for (const RecordingFrame& f : index.frames) {
    json frame = {{"sequence", f.sequence}, {"timestamp_ns", f.timestamp_ns}, {"file", f.file},  {"state", f.state},
                  {"settled", f.settled},   {"exposure_us", f.exposure_us},   {"bytes", f.bytes}};
    if (!f.blend.empty()) {
      json blend = json::array();
      for (const RecordingBlend& b : f.blend) blend.push_back({{"state", b.state}, {"weight", b.weight}});
      frame["blend"] = blend;
    }
    frames.push_back(std::move(frame));
  }
  json events = json::array();
  for (const RecordingGpioEvent& e : index.gpio_events) {
    events.push_back({{"timestamp_ns", e.timestamp_ns},
                      {"chip", e.chip},
                      {"line", e.line},
                      {"value", e.value},
                      {"led", e.led},
                      {"on", e.on}});
  }
  json j = {{"format", kRecordingFormat},
            {"camera", camera},
            {"states", states},
            {"frames", frames},
            {"gpio_events", events}};
  if (!index.created.empty()) j["created"] = index.created;
  if (!index.rig.is_null()) j["rig"] = index.rig;
  if (index.timing) {
    j["timing"] = {{"delivery_delay_frames", index.timing->delivery_delay_frames},
                   {"switch_delay_us", index.timing->switch_delay_us},
                   {"led_latency_us", index.timing->led_latency_us},
                   {"frame_jitter_us", index.timing->frame_jitter_us}};
  }
  if (!index.leds.empty()) {
    json leds = json::array();
    for (const RecordingLed& l : index.leds)
      leds.push_back({{"id", l.id}, {"chip", l.chip}, {"line", l.line}, {"active", l.active_high ? "high" : "low"}});
    j["leds"] = leds;
  }
  fs::create_directories(dir);
  core::WriteFileAtomic(dir / "recording.json", j.dump(1));
}

std::string RecordingFrameFile(int64_t sequence) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "frames/%06lld.raw", static_cast<long long>(sequence));
  return buf;
}

}  // namespace photorig::rigconfig
