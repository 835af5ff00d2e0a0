#include "sim/simulate.h"

#include <algorithm>
#include <cstdio>
#include <future>
#include <memory>
#include <optional>
#include <sstream>

#include "core/capture_set.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/hdr.h"
#include "core/image_io.h"
#include "core/parallel.h"
#include "core/timer.h"
#include "rig-config/plan.h"
#include "rig-config/recording.h"
#include "rig-config/rig_json.h"
#include "sim/pixel_format.h"

namespace photorig::sim {

namespace fs = std::filesystem;
using core::Since;

bool BoardViewOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (count < 0 || count > 100) return fail("board_views must be in [0, 100]");
  if (!(min_tilt_deg >= 0 && min_tilt_deg <= max_tilt_deg && max_tilt_deg <= 80))
    return fail("board view tilts must satisfy 0 <= min <= max <= 80 degrees");
  if (!(white > 0 && white <= 1)) return fail("board_view_white must be in (0, 1]");
  return true;
}

bool SimulateOptions::IsValid(std::string* why) const {
  return sensor.IsValid(why) && timing.IsValid(why) && board_views.IsValid(why) && scene.IsValid(why);
}

std::string SimulateSummary::BriefReport() const {
  if (!ok) return "simulate: not run";
  std::ostringstream s;
  s.precision(3);
  s << "simulated " << leds << " LEDs at " << width << "x" << height << ": " << states << " states, " << recorded_frames
    << " recorded frames, " << capture_frames << " capture frames (" << board_views << " hand-held board views) in "
    << total_seconds << " s (scene " << scene_seconds << " s, render " << render_seconds << " s, frames "
    << frame_seconds << " s, files " << write_seconds << " s) -> " << out.string();
  return s.str();
}

namespace {

// A state of the simulation: a state of the lighting plan (rig-config/plan.h), or a hand-held
// board view.
struct SimState {
  core::CaptureState capture;                       // name, kind, LED ids, exposures
  std::vector<int> led_indices;                     // into rig.leds
  int kept_frames = 1;                              // frames averaged per exposure
  bool in_recording = true;                         // board views are not lighting states: capture set only
  std::optional<Eigen::Isometry3d> cam_from_board;  // hand-held board views
};

// The daemon's plan, then the user's hand-held views of a print of the board (last: the
// recording stays a prefix of the frame sequence), lit as the board state.
std::vector<SimState> PlanSimulation(const rigconfig::Rig& rig, const Scene& scene, const SimulateOptions& options) {
  std::vector<SimState> states;
  for (const core::CaptureState& c : rigconfig::PlanStates(rig)) {
    SimState s;
    s.capture = c;
    for (int id : c.leds) s.led_indices.push_back(rig.FindLed(id));
    s.kept_frames = rigconfig::KeptFrames(rig.sequence.frames_per_state, rig.sequence.dark_frames, c.kind);
    states.push_back(s);
  }
  const auto board = std::find_if(states.begin(), states.end(),
                                  [](const SimState& s) { return s.capture.kind == core::StateKind::kBoard; });
  if (board == states.end() || options.board_views.count == 0) return states;
  const BoardViewOptions& bv = options.board_views;
  const auto poses = scene.HandHeldBoardPoses(bv.count, bv.min_tilt_deg, bv.max_tilt_deg, options.scene.seed);
  const SimState board_state = *board;
  for (std::size_t v = 0; v < poses.size(); ++v) {
    SimState view = board_state;
    char name[32];
    std::snprintf(name, sizeof name, "board_view%02d", static_cast<int>(v));
    view.capture.name = name;
    view.capture.kind = core::StateKind::kBoardView;
    view.in_recording = false;
    view.cam_from_board = poses[v];
    states.push_back(view);
  }
  return states;
}

// Files written in the background, at most a few in flight (fsync is slow; PNG encoding
// overlaps the next state's rendering).
class BackgroundWrites {
 public:
  ~BackgroundWrites() {
    for (auto& f : pending_) {
      if (f.valid()) f.wait();
    }
  }
  template <typename Write>
  void Add(Write&& write) {
    pending_.push_back(std::async(std::launch::async, std::forward<Write>(write)));
    while (pending_.size() > 3) {
      pending_.front().get();
      pending_.erase(pending_.begin());
    }
  }
  void Wait() {
    for (auto& f : pending_) f.get();
    pending_.clear();
  }

 private:
  std::vector<std::future<void>> pending_;
};

// The light of each state in turn, linear at the reference exposure: the previous state's
// image stays for the frames exposed across the switch.
class LightRenderer {
 public:
  LightRenderer(const Scene& scene, const BoardViewOptions& board_views)
      : scene_(scene),
        board_views_(board_views),
        previous_(scene.Render({}, kReferenceExposureUs)),
        current_(previous_.Clone()),
        board_sum_(scene.width(), scene.height(), 3, 0.0f) {}

  void Next(const SimState& state) {
    previous_ = std::move(current_);
    if (state.capture.kind == core::StateKind::kBoard) {
      current_ = board_sum_.Clone();  // linear superposition: every LED = the sum of each alone
    } else if (state.cam_from_board) {
      // Rendered at the reference exposure: scaled so that the frame's exposure gives the level.
      current_ = scene_.RenderBoardView(*state.cam_from_board,
                                        board_views_.white * kReferenceExposureUs / state.capture.exposures_us.front());
    } else {
      current_ = scene_.Render(state.led_indices, kReferenceExposureUs);
      if (state.capture.kind == core::StateKind::kLight) {
        float* acc = board_sum_.data();
        const float* src = current_.data();
        for (std::size_t i = 0; i < board_sum_.size(); ++i) acc[i] += src[i];
      }
    }
  }
  const core::Image& current() const { return current_; }
  const core::Image& previous() const { return previous_; }

 private:
  const Scene& scene_;
  const BoardViewOptions& board_views_;
  core::Image previous_, current_, board_sum_;
};

// The frames of one state: per exposure, settle + kept frames exposed across the switch,
// encoded as the camera delivers them (recorded), the kept ones decoded and summed (the
// capture set's frame).
class Simulation {
 public:
  Simulation(const rigconfig::Rig& rig, const Scene& scene, const SimulateOptions& options, const fs::path& out_dir,
             SimulateSummary* summary)
      : rig_(rig),
        scene_(scene),
        options_(options),
        capture_dir_(out_dir / "capture"),
        recording_dir_(out_dir / "recording"),
        format_(rig.camera.pixel_format),
        channels_(FormatChannels(format_)),
        bytes_per_line_(rig.camera.width * rigconfig::BytesPerPixel(format_)),
        sensor_(options.sensor, options.scene.seed),
        timeline_(rig, options.timing, options.scene.seed),
        light_(scene, options.board_views),
        summary_(summary) {
    if (options.write_capture) fs::create_directories(capture_dir_ / "frames");
    if (options.write_recording) fs::create_directories(recording_dir_ / "frames");
    StartCaptureSet();
  }

  void Run(const std::vector<SimState>& states) {
    bool recording_closed = false;
    for (std::size_t si = 0; si < states.size(); ++si) {
      const SimState& state = states[si];
      const auto t_render = core::SteadyClock::now();
      light_.Next(state);
      summary_->render_seconds += Since(t_render);
      // The recording ends with the daemon's states: every LED off after them.
      if (!state.in_recording && !recording_closed) CloseRecording(&recording_closed);
      std::vector<rigconfig::RecordingGpioEvent> events = timeline_.Switch(state.led_indices);
      if (state.in_recording) recording_.gpio_events.insert(recording_.gpio_events.end(), events.begin(), events.end());
      const std::string& previous = states[si > 0 ? si - 1 : 0].capture.name;
      if (state.in_recording)
        recording_.states.push_back({state.capture.name, state.capture.kind, state.capture.leds, {}});
      core::CaptureFrame frame;
      std::vector<core::Image> brackets;
      for (double exposure : state.capture.exposures_us)
        brackets.push_back(ExposeBracket(state, previous, exposure, &frame));
      if (options_.write_capture) AddCaptureFrame(state, std::move(brackets), std::move(frame));
    }
    if (!recording_closed) CloseRecording(&recording_closed);
  }

  void CloseRecording(bool* closed) {
    for (auto& e : timeline_.AllOff()) recording_.gpio_events.push_back(std::move(e));
    *closed = true;
  }

  // Waits for the frame files, then writes the capture set's and the recording's indexes.
  void Finish() {
    writes_.Wait();
    const std::string created = "1970-01-01T00:00:01Z";  // the simulated clock (start_time_ns)
    if (options_.write_capture) WriteCaptureSet(created);
    if (options_.write_recording) WriteRecording(created);
  }

 private:
  void StartCaptureSet() {
    const rigconfig::Camera& cam = rig_.camera;
    capture_.rig = rigconfig::ToJson(rig_);
    capture_.camera = {cam.width, cam.height, rigconfig::ToString(format_), cam.exposure_us, cam.gain};
    for (const rigconfig::Led& led : rig_.leds) {
      core::CaptureLed c;
      c.id = led.id;
      c.position_mm = led.position_mm;
      c.direction = led.position_mm.normalized();
      c.intensity = led.intensity.cast<float>();
      capture_.leds.push_back(c);
    }
  }

  // One exposure bracket of a state: its frames recorded, the kept ones' mean returned (an
  // empty image when the capture set is not written).
  core::Image ExposeBracket(const SimState& state, const std::string& previous, double exposure,
                            core::CaptureFrame* frame) {
    const int w = rig_.camera.width, h = rig_.camera.height;
    std::vector<uint32_t> sum(options_.write_capture ? std::size_t(w) * h * channels_ : 0, 0);
    const int frames = rig_.sequence.settle_frames + state.kept_frames;
    for (int f = 0; f < frames; ++f) {
      const auto t_frame = core::SteadyClock::now();
      const Timeline::Frame tf = timeline_.NextFrame(exposure, state.in_recording);
      const float gain_cur = static_cast<float>(tf.weight * exposure / kReferenceExposureUs);
      const float gain_prev = static_cast<float>((1 - tf.weight) * exposure / kReferenceExposureUs);
      const core::Image image = sensor_.Expose(light_.current(), gain_cur, light_.previous(), gain_prev, channels_,
                                               tf.sequence, options_.scene.threads);
      auto bytes = std::make_shared<std::vector<uint8_t>>(std::size_t(bytes_per_line_) * h);
      core::ParallelForRange(
          h, options_.scene.threads,
          [&](int j0, int j1) {
            EncodeFrameInto(image.view().Rows(j0, j1 - j0), format_, rig_.camera.transfer,
                            bytes->data() + std::size_t(j0) * bytes_per_line_);
          },
          32);
      if (f >= rig_.sequence.settle_frames && options_.write_capture) {
        AddDecoded(*bytes, &sum);
        if (frame->sequence.empty()) frame->timestamp_ns = tf.start_ns;
        frame->sequence.push_back(tf.sequence);
      }
      summary_->frame_seconds += Since(t_frame);
      if (state.in_recording) Record(state, previous, exposure, tf, std::move(bytes));
    }
    if (!options_.write_capture) return core::Image();
    core::Image mean(w, h, channels_);
    const double norm = 1.0 / (65535.0 * state.kept_frames);
    for (std::size_t i = 0; i < mean.size(); ++i) mean.data()[i] = static_cast<float>(sum[i] * norm);
    return mean;
  }

  // sum += the frame decoded to linear 16-bit values, as the capture decoder would.
  void AddDecoded(const std::vector<uint8_t>& bytes, std::vector<uint32_t>* sum) const {
    const int w = rig_.camera.width;
    core::ParallelForRange(
        rig_.camera.height, options_.scene.threads,
        [&](int j0, int j1) {
          std::vector<uint16_t> decoded(std::size_t(w) * channels_ * (j1 - j0));
          DecodeRowsInto(bytes.data() + std::size_t(j0) * bytes_per_line_, w, j1 - j0, format_, rig_.camera.transfer,
                         decoded.data());
          uint32_t* a = sum->data() + std::size_t(j0) * w * channels_;
          for (std::size_t i = 0; i < decoded.size(); ++i) a[i] += decoded[i];
        },
        32);
  }

  void Record(const SimState& state, const std::string& previous, double exposure, const Timeline::Frame& tf,
              std::shared_ptr<std::vector<uint8_t>> bytes) {
    rigconfig::RecordingFrame r;
    r.sequence = tf.sequence;
    r.timestamp_ns = tf.start_ns;
    r.file = rigconfig::RecordingFrameFile(tf.sequence);
    r.state = state.capture.name;
    r.settled = tf.weight >= 1;
    if (tf.weight > 0) r.blend.push_back({state.capture.name, tf.weight});
    if (tf.weight < 1) r.blend.push_back({previous, 1 - tf.weight});
    r.exposure_us = exposure;
    r.bytes = bytes->size();
    if (options_.write_recording) {
      const auto t_write = core::SteadyClock::now();
      writes_.Add([dir = recording_dir_, r, bytes] {
        rigconfig::WriteRecordingFrame(dir, r,
                                       std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size()));
      });
      summary_->write_seconds += Since(t_write);
    }
    recording_.states.back().frames.push_back(tf.sequence);
    recording_.frames.push_back(std::move(r));
    ++summary_->recorded_frames;
  }

  // The capture set's frame of a state: the mean of its kept frames, brackets merged to HDR
  // (core/hdr.h) and scaled to the shortest.
  void AddCaptureFrame(const SimState& state, std::vector<core::Image> brackets, core::CaptureFrame frame) {
    const auto t_merge = core::SteadyClock::now();
    const std::vector<double>& ex = state.capture.exposures_us;
    const int shortest = static_cast<int>(std::min_element(ex.begin(), ex.end()) - ex.begin());
    core::Image merged =
        ex.size() == 1 ? std::move(brackets[0]) : core::MergeHdr(brackets, ex, shortest, core::kDefaultHdrSaturation);
    frame.file = "frames/" + state.capture.name + ".png";
    frame.exposure_us = ex[shortest];
    frame.frames_averaged = state.kept_frames;
    frame.hdr = ex.size() > 1;
    summary_->frame_seconds += Since(t_merge);
    capture_.states.push_back(state.capture);
    frame.state = static_cast<int>(capture_.states.size()) - 1;
    capture_.frames.push_back(frame);
    writes_.Add([png = capture_dir_ / frame.file, img = std::move(merged)] {
      core::WriteOptions o;
      o.bits = 16;
      o.encode = core::WriteOptions::Encode::kLinear;
      o.metadata = {{"png:compressionLevel", "0"}};  // noisy 16-bit data barely compresses; zlib would cost 3x the time
      core::WriteImage(png, img.view(), o);
    });
    ++summary_->capture_frames;
  }

  void WriteCaptureSet(const std::string& created) {
    // The sample mask: pixels that see the sample (the fit's region).
    core::Image mask(rig_.camera.width, rig_.camera.height, 1, 0.0f);
    for (std::size_t p = 0; p < mask.size(); ++p)
      mask.data()[p] = scene_.surfaces()[p] == Surface::kSample ? 1.0f : 0.0f;
    core::WriteOptions mo;
    mo.bits = 8;
    mo.encode = core::WriteOptions::Encode::kLinear;
    core::WriteImage(capture_dir_ / "mask.png", mask.view(), mo);
    capture_.mask = "mask.png";
    capture_.complete = true;
    capture_.created = created;
    capture_.extra = {{"simulated",
                       {{"seed", options_.scene.seed},
                        {"material", options_.scene.material.name},
                        {"truth", "../truth/truth.json"},
                        {"recording", "../recording/recording.json"}}}};
    core::WriteCaptureSet(capture_dir_, capture_);
  }

  void WriteRecording(const std::string& created) {
    recording_.created = created;
    recording_.rig = rigconfig::ToJson(rig_);
    rigconfig::RecordingCamera& c = recording_.camera;
    c.width = rig_.camera.width;
    c.height = rig_.camera.height;
    c.pixel_format = format_;
    c.bytes_per_line = bytes_per_line_;
    c.transfer = rig_.camera.transfer;
    c.fps = rig_.camera.fps;
    c.timestamp = "start of exposure, simulated CLOCK_MONOTONIC";
    recording_.timing = options_.timing.ForRecording();
    for (const rigconfig::Led& led : rig_.leds)
      recording_.leds.push_back({led.id, led.chip, led.line, led.active_high});
    rigconfig::WriteRecordingIndex(recording_dir_, recording_);
  }

  const rigconfig::Rig& rig_;
  const Scene& scene_;
  const SimulateOptions& options_;
  const fs::path capture_dir_, recording_dir_;
  const rigconfig::PixelFormat format_;
  const int channels_;
  const int bytes_per_line_;
  const Sensor sensor_;
  Timeline timeline_;
  LightRenderer light_;
  SimulateSummary* summary_;
  BackgroundWrites writes_;
  core::CaptureSet capture_;
  rigconfig::RecordingIndex recording_;
};

}  // namespace

SimulateSummary Simulate(const rigconfig::Rig& rig, const SimulateOptions& options, const fs::path& out_dir) {
  const auto t_start = core::SteadyClock::now();
  SimulateSummary summary;
  summary.out = out_dir;
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "simulate options"}, why);
  const Scene scene(rig, options.scene);
  summary.scene_seconds = Since(t_start);
  summary.leds = static_cast<int>(rig.leds.size());
  summary.width = rig.camera.width;
  summary.height = rig.camera.height;

  const std::vector<SimState> states = PlanSimulation(rig, scene, options);
  summary.states = static_cast<int>(states.size());
  std::vector<BoardViewTruth> board_views;
  for (const SimState& s : states) {
    if (s.cam_from_board) board_views.push_back({s.capture.name, *s.cam_from_board});
  }
  summary.board_views = static_cast<int>(board_views.size());

  Simulation simulation(rig, scene, options, out_dir, &summary);
  simulation.Run(states);
  const auto t_files = core::SteadyClock::now();
  simulation.Finish();
  if (options.write_truth) {
    fs::create_directories(out_dir / "truth");
    // The capture set's exposure reference: the median of the light frames' (shortest) exposures.
    std::vector<double> exposures;
    for (const SimState& s : states)
      if (s.capture.kind == core::StateKind::kLight && !s.capture.exposures_us.empty())
        exposures.push_back(*std::min_element(s.capture.exposures_us.begin(), s.capture.exposures_us.end()));
    std::sort(exposures.begin(), exposures.end());
    const double reference = exposures.empty() ? kReferenceExposureUs : exposures[exposures.size() / 2];
    WriteTruth(rig, scene, options.sensor, board_views, reference, out_dir / "truth");
  }
  summary.write_seconds += Since(t_files);
  summary.total_seconds = Since(t_start);
  summary.ok = true;
  return summary;
}

}  // namespace photorig::sim
