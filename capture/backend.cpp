#include "capture/backend.h"

#include <algorithm>
#include <cstring>

#include "capture/gpio/gpiod_leds.h"
#include "capture/v4l2/v4l2_camera.h"
#include "core/error.h"
#include "core/log.h"

namespace photorig::capture {

bool ReplayOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (fps < 0 || fps > 10000) return fail("replay fps: not in [0, 10000]");
  if (latency_frames < 0 || latency_frames > 100) return fail("latency_frames: not in [0, 100]");
  if (drop_every < 0) return fail("drop_every: negative");
  if (stall_ms < 0) return fail("stall_ms: negative");
  return true;
}

Backend::Backend(const rigconfig::Rig& rig, BackendOptions options) : rig_(rig), options_(std::move(options)) {
  const std::vector<LedLine> lines = LedLinesFromRig(rig_);
  if (options_.kind == BackendOptions::Kind::kHw) {
    leds_ = std::make_unique<SafeLedDriver>(OpenGpiodLeds(lines), lines);
    return;
  }
  std::string why;
  if (!options_.replay.IsValid(&why)) throw core::InputError({"", 0, 0, "replay"}, why);
  if (!options_.replay.recording.empty()) {
    recording_ = std::make_shared<Recording>(ReadRecording(options_.replay.recording));
  } else {
    SynthRecordingOptions so = options_.replay.synth;
    if (so.width <= 0) so.width = rig_.camera.width;
    if (so.height <= 0) so.height = rig_.camera.height;
    if (so.fps <= 0) so.fps = rig_.camera.fps;
    if (so.fourcc == 0) so.fourcc = *ParseFourcc(rigconfig::ToString(rig_.camera.pixel_format));
    recording_ = std::make_shared<Recording>(SynthesizeRecording(rig_, so));
  }
  auto fake = std::make_unique<FakeLedDriver>(lines, options_.replay.led_log);
  fake_leds_ = fake.get();
  leds_ = std::make_unique<SafeLedDriver>(std::move(fake), lines);
}

Backend::~Backend() = default;

std::unique_ptr<FrameSource> Backend::OpenCamera() {
  V4l2CameraOptions co;
  co.device = rig_.camera.device;
  co.width = rig_.camera.width;
  co.height = rig_.camera.height;
  co.fps = rig_.camera.fps;
  co.exposure_us = rig_.camera.exposure_us;
  co.gain = rig_.camera.gain;
  co.auto_white_balance = rig_.camera.white_balance.automatic;
  co.red_gain = rig_.camera.white_balance.red_gain;
  co.blue_gain = rig_.camera.white_balance.blue_gain;
  co.buffer_count = options_.buffer_count;
  const auto fourcc = ParseFourcc(rigconfig::ToString(rig_.camera.pixel_format));
  PHOTORIG_CHECK(fourcc.has_value());
  co.fourcc = *fourcc;
  if (options_.kind == BackendOptions::Kind::kHw) return std::make_unique<V4l2Camera>(co, MakeSystemV4l2Io());

  const Recording& rec = *recording_;
  // The replay camera offers the recording's format and size; the rig must ask for them.
  co.fourcc = rec.format.fourcc;
  co.width = rec.format.width;
  co.height = rec.format.height;
  const double fps = options_.replay.fps > 0 ? options_.replay.fps : rec.fps;
  co.fps = fps;
  FakeV4l2Options fo;
  fo.device = co.device;
  fo.formats = {{rec.format.fourcc, rec.format.width, rec.format.height}};
  fo.fps = fps;
  fo.latency_frames = options_.replay.latency_frames;
  if (cameras_opened_ == 0) {
    fo.drop_every = options_.replay.drop_every;
    fo.drop_sequences = options_.replay.drop_sequences;
    fo.corrupt_sequences = options_.replay.corrupt_sequences;
    fo.stall_at_sequence = options_.replay.stall_at_sequence;
    fo.stall_ms = options_.replay.stall_ms;
    fo.unplug_at_sequence = options_.replay.unplug_at_sequence;
  }
  ++cameras_opened_;
  FakeLedDriver* leds = fake_leds_;
  std::shared_ptr<const Recording> recording = recording_;
  // The replay rule: the frame served is the recorded frame of whichever LEDs were lit at
  // the frame's content instant (exposure start − latency), at the closest exposure.
  auto fill = [leds, recording](const FakeFrameRequest& req, uint8_t* dst, std::size_t capacity) -> std::size_t {
    const RecordedState* st = recording->Find(leds->LitAt(req.content_ns), req.exposure_us);
    if (st == nullptr) {
      // A lighting state that was never recorded: black (YUYV black has neutral chroma).
      const std::size_t n = std::min<std::size_t>(capacity, std::size_t(req.format.bytes_per_line) * req.format.height);
      std::memset(dst, 0, n);
      if (req.format.fourcc == kFourccYuyv) {
        for (std::size_t i = 1; i < n; i += 2) dst[i] = 128;
      }
      return n;
    }
    const auto& f = st->frames[static_cast<std::size_t>(req.sequence) % st->frames.size()];
    const std::size_t n = std::min(capacity, f.bytes.size());
    std::memcpy(dst, f.bytes.data(), n);
    return n;
  };
  return std::make_unique<V4l2Camera>(co, std::make_shared<FakeV4l2Device>(fo, fill));
}

}  // namespace photorig::capture
