#include "capture/replay/recording.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>

#include "core/error.h"
#include "rig-config/recording.h"

namespace photorig::capture {
namespace {

namespace fs = std::filesystem;

uint32_t FourccOf(rigconfig::PixelFormat format) { return *ParseFourcc(rigconfig::ToString(format)); }

rigconfig::PixelFormat PixelFormatOf(uint32_t fourcc) {
  for (auto f : {rigconfig::PixelFormat::kYuyv, rigconfig::PixelFormat::kGrey, rigconfig::PixelFormat::kY16,
                 rigconfig::PixelFormat::kRgb24}) {
    if (FourccOf(f) == fourcc) return f;
  }
  PHOTORIG_CHECK(false && "a recording holds YUYV, GREY, Y16 or RGB24 frames");
  return rigconfig::PixelFormat::kYuyv;
}

}  // namespace

const RecordedState* Recording::Find(const std::vector<int>& leds, double exposure_us) const {
  std::vector<int> want = leds;
  std::sort(want.begin(), want.end());
  const RecordedState* best = nullptr;
  // A "board" state (every LED lit at a short exposure) only when nothing else matches.
  for (int pass = 0; pass < 2 && best == nullptr; ++pass) {
    for (const auto& s : states) {
      if (s.leds != want || (pass == 0) == (s.kind == core::StateKind::kBoard)) continue;
      if (best == nullptr || std::abs(s.exposure_us - exposure_us) < std::abs(best->exposure_us - exposure_us))
        best = &s;
    }
  }
  return best;
}

Recording ReadRecording(const fs::path& dir) {
  const rigconfig::RecordingIndex index = rigconfig::ReadRecordingIndex(dir);
  const fs::path folder = rigconfig::RecordingJsonPath(dir).parent_path();
  Recording r;
  r.format.fourcc = FourccOf(index.camera.pixel_format);
  r.format.width = index.camera.width;
  r.format.height = index.camera.height;
  r.format.bytes_per_line = index.camera.BytesPerLine();
  r.format.image_size = static_cast<int>(index.camera.FrameBytes());
  r.fps = index.camera.fps;
  std::map<int64_t, const rigconfig::RecordingFrame*> by_sequence;
  for (const auto& f : index.frames) by_sequence[f.sequence] = &f;
  for (const rigconfig::RecordingState& s : index.states) {
    std::vector<int> leds = s.leds;
    std::sort(leds.begin(), leds.end());
    // Group by exposure, keeping the settled frames (all of them when none is settled).
    std::vector<RecordedState> by_exposure;
    for (int64_t q : s.frames) {
      const rigconfig::RecordingFrame& f = *by_sequence.at(q);
      auto st = std::find_if(by_exposure.begin(), by_exposure.end(),
                             [&](const RecordedState& e) { return e.exposure_us == f.exposure_us; });
      if (st == by_exposure.end())
        st = by_exposure.insert(by_exposure.end(), {s.name, s.kind, leds, f.exposure_us, {}});
      st->frames.push_back({f.file, f.timestamp_ns, f.sequence, f.settled, {}});
    }
    for (auto& st : by_exposure) {
      const bool any_settled =
          std::any_of(st.frames.begin(), st.frames.end(), [](const RecordedFrame& f) { return f.settled; });
      if (any_settled) {
        st.frames.erase(
            std::remove_if(st.frames.begin(), st.frames.end(), [](const RecordedFrame& f) { return !f.settled; }),
            st.frames.end());
      }
      for (auto& f : st.frames)
        f.bytes = rigconfig::ReadRecordingFrame(folder, index.camera, *by_sequence.at(f.sequence));
      r.states.push_back(std::move(st));
    }
  }
  for (const rigconfig::RecordingGpioEvent& e : index.gpio_events)
    r.gpio_events.push_back({e.timestamp_ns, e.led, e.chip, e.line, e.on, e.value});
  return r;
}

void WriteRecording(const fs::path& dir, const Recording& rec) {
  rigconfig::RecordingIndex index;
  index.camera.width = rec.format.width;
  index.camera.height = rec.format.height;
  index.camera.pixel_format = PixelFormatOf(rec.format.fourcc);
  index.camera.bytes_per_line = rec.format.bytes_per_line;
  index.camera.fps = rec.fps;
  std::map<std::string, std::size_t> state_index;  // a bracketed state is one entry
  for (const auto& s : rec.states) {
    auto it = state_index.find(s.name);
    if (it == state_index.end()) {
      it = state_index.emplace(s.name, index.states.size()).first;
      index.states.push_back({s.name, s.kind, s.leds, {}});
    }
    for (const auto& f : s.frames) {
      rigconfig::RecordingFrame frame;
      frame.sequence = f.sequence;
      frame.timestamp_ns = f.timestamp_ns;
      frame.file = f.file;
      frame.state = s.name;
      frame.settled = f.settled;
      frame.exposure_us = s.exposure_us;
      frame.bytes = f.bytes.size();
      rigconfig::WriteRecordingFrame(dir, frame,
                                     std::string_view(reinterpret_cast<const char*>(f.bytes.data()), f.bytes.size()));
      index.frames.push_back(std::move(frame));
      index.states[it->second].frames.push_back(f.sequence);
    }
  }
  for (const LedEvent& e : rec.gpio_events) index.gpio_events.push_back({e.t_ns, e.chip, e.line, e.level, e.id, e.lit});
  rigconfig::WriteRecordingIndex(dir, index);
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
      st.kind = sets[si].empty() ? core::StateKind::kDark : core::StateKind::kLight;
      // A level unique to the state (dark is near black), scaled by exposure; a pattern
      // unique to the state in x so that no two states share an image.
      const double level = sets[si].empty() ? 6.0 : 30.0 + 190.0 * double(si) / double(sets.size());
      const double scale = e / ref;
      for (int k = 0; k < o.frames_per_state; ++k) {
        RecordedFrame f;
        f.sequence = seq++;
        f.file = rigconfig::RecordingFrameFile(f.sequence);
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
