#include "sim/simulate.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <future>
#include <memory>
#include <optional>
#include <random>
#include <sstream>

#include "core/calibration_file.h"
#include "core/capture_set.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/json_util.h"
#include "core/log.h"
#include "core/material.h"
#include "rig-config/rig_json.h"
#include "sim/parallel.h"
#include "sim/pixel_format.h"

namespace photorig::sim {

namespace fs = std::filesystem;
using nlohmann::json;

bool SimulateOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(full_well_e > 0)) return fail("full_well_e must be > 0");
  if (!(read_noise_e >= 0)) return fail("read_noise_e must be >= 0");
  if (!(black_level >= 0 && black_level < 0.5)) return fail("black_level must be in [0, 0.5)");
  if (!(frame_jitter_us >= 0) || !(delivery_delay_frames >= 0) || !(switch_delay_us >= 0) || !(led_latency_us >= 0))
    return fail("timing options must be >= 0");
  if (board_views < 0 || board_views > 100) return fail("board_views must be in [0, 100]");
  if (!(board_view_min_tilt_deg >= 0 && board_view_min_tilt_deg <= board_view_max_tilt_deg &&
        board_view_max_tilt_deg <= 80))
    return fail("board view tilts must satisfy 0 <= min <= max <= 80 degrees");
  if (!(board_view_white > 0 && board_view_white <= 1)) return fail("board_view_white must be in (0, 1]");
  return scene.IsValid(why);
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

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); }

constexpr double kReferenceExposureUs = 8000;

uint64_t SplitMix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Inverse normal CDF on a 65536-interval table (Acklam's rational approximation), so that
// one 64-bit draw of std::mt19937_64 gives two standard normal samples cheaply and
// identically on every platform. Tails are cut at the table's ends (|z| < 4.6).
class NormalTable {
 public:
  NormalTable() {
    table_.resize(kSize + 1);
    for (int i = 0; i <= kSize; ++i) {
      const double p = std::clamp((i + 0.0) / kSize, 0.5 / kSize, 1 - 0.5 / kSize);
      table_[i] = static_cast<float>(InverseCdf(p));
    }
  }
  // u: 32 random bits.
  float operator()(uint32_t u) const {
    const uint32_t i = u >> 16;
    const float t = (u & 0xffff) * (1.0f / 65536.0f);
    return table_[i] + (table_[i + 1] - table_[i]) * t;
  }

 private:
  static constexpr int kSize = 65536;
  static double InverseCdf(double p) {
    static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,  -2.759285104469687e+02,
                               1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
    static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                               6.680131188771972e+01, -1.328068155288572e+01};
    static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                               -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
    static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                               3.754408661907416e+00};
    const double lo = 0.02425, hi = 1 - lo;
    if (p < lo) {
      const double q = std::sqrt(-2 * std::log(p));
      return (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
             ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
    }
    if (p > hi) {
      const double q = std::sqrt(-2 * std::log(1 - p));
      return -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
             ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
    }
    const double q = p - 0.5, r = q * q;
    return (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
           (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
  }
  std::vector<float> table_;
};

struct PlannedState {
  core::CaptureState capture;                       // name, kind, LED ids, exposures
  std::vector<int> led_indices;                     // into rig.leds
  int kept_frames = 1;                              // frames averaged per exposure
  bool in_capture = true;                           // the all-off state is recorded even with dark_frames = 0
  bool in_recording = true;                         // hand-held board views are not lighting states: capture set only
  std::optional<Eigen::Isometry3d> cam_from_board;  // hand-held board views
};

std::string FrameFileName(int64_t seq) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06lld.raw", static_cast<long long>(seq));
  return buf;
}

json Matrix4Json(const Eigen::Isometry3d& t) {
  json rows = json::array();
  for (int r = 0; r < 4; ++r) rows.push_back({t.matrix()(r, 0), t.matrix()(r, 1), t.matrix()(r, 2), t.matrix()(r, 3)});
  return rows;
}

void WriteFloatImage(const fs::path& path, const core::Image& image,
                     const std::map<std::string, std::string>& meta = {}) {
  core::WriteOptions o;
  o.bits = 32;
  o.metadata = meta;
  core::WriteImage(path, image.view(), o);
}

}  // namespace

SimulateSummary Simulate(const rigconfig::Rig& rig, const SimulateOptions& options, const fs::path& out_dir) {
  const auto t_start = Clock::now();
  SimulateSummary summary;
  summary.out = out_dir;
  std::string why;
  if (!options.IsValid(&why)) throw core::InputError(core::InputLocation{"", 0, 0, "simulate options"}, why);
  const rigconfig::Camera& cam = rig.camera;
  const rigconfig::Sequence& seq = rig.sequence;
  const rigconfig::PixelFormat format = cam.pixel_format;
  const int channels = FormatChannels(format);
  const int w = cam.width, h = cam.height;

  const Scene scene(rig, options.scene);
  summary.scene_seconds = Seconds(t_start);
  summary.leds = static_cast<int>(rig.leds.size());
  summary.width = w;
  summary.height = h;

  // The sequence: the all-off (dark) state, each LED alone, then every LED at once at a
  // shorter exposure for the board ("board": evenly lit for AprilTag detection).
  const std::vector<double> exposures = rig.Exposures();
  std::vector<PlannedState> states;
  {
    PlannedState dark;
    dark.capture = {"dark", "dark", {}, exposures};
    dark.kept_frames = std::max(1, seq.dark_frames);
    dark.in_capture = seq.dark_frames > 0;
    states.push_back(dark);
    for (int i : rig.CaptureOrder()) {
      PlannedState s;
      s.capture = {rigconfig::LedStateName(rig.leds[i].id), "light", {rig.leds[i].id}, exposures};
      s.led_indices = {i};
      s.kept_frames = seq.frames_per_state;
      states.push_back(s);
    }
    PlannedState board;
    board.capture.name = "board";
    board.capture.kind = "board";
    for (std::size_t i = 0; i < rig.leds.size(); ++i) {
      board.capture.leds.push_back(rig.leds[i].id);
      board.led_indices.push_back(static_cast<int>(i));
    }
    board.capture.exposures_us = {rig.BoardExposureUs()};
    board.kept_frames = seq.frames_per_state;
    states.push_back(board);
    // The user's hand-held views of a print of the board (last: the recording stays a
    // prefix of the frame sequence), lit as the board state.
    if (rig.targets.board && options.board_views > 0) {
      const auto poses = scene.HandHeldBoardPoses(options.board_views, options.board_view_min_tilt_deg,
                                                  options.board_view_max_tilt_deg, options.scene.seed);
      for (std::size_t v = 0; v < poses.size(); ++v) {
        PlannedState view = board;
        char name[32];
        std::snprintf(name, sizeof name, "board_view%02d", static_cast<int>(v));
        view.capture.name = name;
        view.capture.kind = "board_view";
        view.in_recording = false;
        view.cam_from_board = poses[v];
        states.push_back(view);
        ++summary.board_views;
      }
    }
  }
  summary.states = static_cast<int>(states.size());

  const fs::path capture_dir = out_dir / "capture", recording_dir = out_dir / "recording",
                 truth_dir = out_dir / "truth";
  if (options.write_capture) fs::create_directories(capture_dir / "frames");
  if (options.write_recording) fs::create_directories(recording_dir / "frames");
  if (options.write_truth) fs::create_directories(truth_dir);

  const NormalTable normal;
  const double frame_interval_ns = 1e9 / cam.fps;
  std::mt19937_64 timing_rng(SplitMix(options.scene.seed ^ 0x74696d65ULL));
  std::normal_distribution<double> jitter(0.0, 1.0);

  json rec_frames = json::array(), gpio_events = json::array(), rec_states = json::array();
  core::CaptureSet capture;
  capture.rig = rigconfig::ToJson(rig);
  capture.camera = {w, h, rigconfig::ToString(format), cam.exposure_us, cam.gain};
  for (const rigconfig::Led& led : rig.leds) {
    core::CaptureLed c;
    c.id = led.id;
    c.position_mm = led.position_mm;
    c.direction = led.position_mm.normalized();
    c.intensity = led.intensity.cast<float>();
    capture.leds.push_back(c);
  }

  // The light timeline and the images of the previous and current states (linear, at the
  // reference exposure).
  core::Image prev_image = scene.Render({}, kReferenceExposureUs);
  core::Image cur_image = prev_image.Clone();
  core::Image board_sum(w, h, 3, 0.0f);
  int64_t light_change_ns = std::numeric_limits<int64_t>::min();
  int64_t last_arrival_ns = options.start_time_ns - static_cast<int64_t>(frame_interval_ns);
  int64_t last_recorded_arrival_ns = last_arrival_ns;  // the recording ends with the daemon's states
  std::vector<bool> lit(rig.leds.size(), false);
  int64_t sequence_number = 0;
  std::vector<std::future<void>> pending_writes;

  for (std::size_t si = 0; si < states.size(); ++si) {
    const PlannedState& state = states[si];
    // Render this state's light (linear superposition gives the board from the others).
    auto t_render = Clock::now();
    prev_image = std::move(cur_image);
    if (state.capture.kind == "board") {
      cur_image = board_sum.Clone();
    } else if (state.cam_from_board) {
      // Rendered at the reference exposure: scaled so that the frame's exposure gives the level.
      cur_image = scene.RenderBoardView(
          *state.cam_from_board, options.board_view_white * kReferenceExposureUs / state.capture.exposures_us.front());
    } else {
      cur_image = scene.Render(state.led_indices, kReferenceExposureUs);
      if (state.capture.kind == "light") {
        float* acc = board_sum.data();
        const float* src = cur_image.data();
        for (std::size_t i = 0; i < board_sum.size(); ++i) acc[i] += src[i];
      }
    }
    summary.render_seconds += Seconds(t_render);

    // Switch the LEDs: the daemon writes the lines after the previous frame arrived.
    const int64_t t_switch = last_arrival_ns + static_cast<int64_t>(options.switch_delay_us * 1000);
    std::vector<bool> want(rig.leds.size(), false);
    for (int i : state.led_indices) want[i] = true;
    int64_t t_event = t_switch;
    for (std::size_t i = 0; i < rig.leds.size(); ++i) {
      if (want[i] == lit[i] && si > 0) continue;
      const rigconfig::Led& led = rig.leds[i];
      const bool on = want[i];
      gpio_events.push_back({{"timestamp_ns", t_event},
                             {"chip", led.chip},
                             {"line", led.line},
                             {"value", on == led.active_high ? 1 : 0},
                             {"led", led.id},
                             {"on", on}});
      t_event += 1000;  // lines are written one after another, 1 µs apart
      lit[i] = on;
    }
    if (si > 0) light_change_ns = t_event + static_cast<int64_t>(options.led_latency_us * 1000);

    json state_frames = json::array();
    std::vector<uint32_t> sum;
    std::vector<std::vector<uint32_t>> bracket_sums;
    core::CaptureFrame cframe;
    cframe.state = static_cast<int>(si);
    for (double exposure : state.capture.exposures_us) {
      std::vector<uint32_t> acc(std::size_t(w) * h * channels, 0);
      const int frames = seq.settle_frames + state.kept_frames;
      for (int f = 0; f < frames; ++f) {
        const auto t_frame = Clock::now();
        const int64_t t0 = options.start_time_ns + static_cast<int64_t>(sequence_number * frame_interval_ns) +
                           static_cast<int64_t>(options.frame_jitter_us * 1000 * jitter(timing_rng));
        const double exposure_ns = std::min(exposure * 1000, frame_interval_ns);
        // Fraction of the exposure window after the light changed to this state.
        double weight = 1;
        if (light_change_ns > t0) weight = std::clamp((t0 + exposure_ns - light_change_ns) / exposure_ns, 0.0, 1.0);
        const float gain_cur = static_cast<float>(weight * exposure / kReferenceExposureUs);
        const float gain_prev = static_cast<float>((1 - weight) * exposure / kReferenceExposureUs);
        // Blend, to the format's channels, noise, clamp (saturation), quantise.
        core::Image frame(w, h, channels);
        const uint64_t frame_seed = SplitMix(options.scene.seed * 0x100000001b3ULL + uint64_t(sequence_number));
        ParallelFor(h, options.scene.threads, [&](int j0, int j1) {
          for (int j = j0; j < j1; ++j) {
            std::mt19937_64 rng(SplitMix(frame_seed ^ (uint64_t(j) << 32)));
            uint64_t bits = 0;
            int have = 0;
            float* out = &frame.at(0, j, 0);
            const float* a = &cur_image.at(0, j, 0);
            const float* b = &prev_image.at(0, j, 0);
            for (int i = 0; i < w; ++i) {
              float px[3];
              for (int c = 0; c < 3; ++c) px[c] = gain_cur * a[3 * i + c] + gain_prev * b[3 * i + c];
              const int nc = channels;
              if (nc == 1) px[0] = 0.2126f * px[0] + 0.7152f * px[1] + 0.0722f * px[2];
              for (int c = 0; c < nc; ++c) {
                double v = std::max(0.0f, px[c]);
                if (options.noise) {
                  if (have == 0) {
                    bits = rng();
                    have = 2;
                  }
                  const float z = normal(static_cast<uint32_t>(bits >> (32 * --have)));
                  const double e = v * options.full_well_e;
                  v += z * std::sqrt(e + options.read_noise_e * options.read_noise_e) / options.full_well_e;
                }
                out[nc * i + c] = static_cast<float>(std::clamp(v + options.black_level, 0.0, 1.0));
              }
            }
          }
        });
        auto bytes = std::make_shared<std::vector<uint8_t>>(std::size_t(w) * h * rigconfig::BytesPerPixel(format));
        ParallelFor(
            h, options.scene.threads,
            [&](int j0, int j1) {
              EncodeFrameInto(frame.view().Rows(j0, j1 - j0), format, cam.transfer,
                              bytes->data() + std::size_t(j0) * w * rigconfig::BytesPerPixel(format));
            },
            32);
        const bool kept = f >= seq.settle_frames;
        if (kept && state.in_capture && options.write_capture) {
          const int bpl = w * rigconfig::BytesPerPixel(format);
          ParallelFor(
              h, options.scene.threads,
              [&](int j0, int j1) {
                std::vector<uint16_t> decoded(std::size_t(w) * channels * (j1 - j0));
                DecodeRowsInto(bytes->data() + std::size_t(j0) * bpl, w, j1 - j0, format, cam.transfer, decoded.data());
                uint32_t* a = acc.data() + std::size_t(j0) * w * channels;
                for (std::size_t i = 0; i < decoded.size(); ++i) a[i] += decoded[i];
              },
              32);
          if (cframe.sequence.empty()) cframe.timestamp_ns = t0;
          cframe.sequence.push_back(sequence_number);
        }
        summary.frame_seconds += Seconds(t_frame);
        const std::string file = "frames/" + FrameFileName(sequence_number);
        if (options.write_recording && state.in_recording) {
          // Written in the background (fsync is slow); at most a few files in flight.
          const auto t_write = Clock::now();
          pending_writes.push_back(std::async(std::launch::async, [path = recording_dir / file, bytes] {
            core::WriteFileAtomic(path, std::string_view(reinterpret_cast<const char*>(bytes->data()), bytes->size()));
          }));
          while (pending_writes.size() > 3) {
            pending_writes.front().get();
            pending_writes.erase(pending_writes.begin());
          }
          summary.write_seconds += Seconds(t_write);
        }
        json blend = json::array();
        if (weight > 0) blend.push_back({{"state", state.capture.name}, {"weight", weight}});
        if (weight < 1) blend.push_back({{"state", states[si > 0 ? si - 1 : 0].capture.name}, {"weight", 1 - weight}});
        if (state.in_recording)
          rec_frames.push_back({{"sequence", sequence_number},
                                {"timestamp_ns", t0},
                                {"file", file},
                                {"state", state.capture.name},
                                {"settled", weight >= 1},
                                {"blend", blend},
                                {"exposure_us", exposure},
                                {"bytes", bytes->size()}});
        if (state.in_recording) state_frames.push_back(sequence_number);
        last_arrival_ns = t0 + static_cast<int64_t>(options.delivery_delay_frames * frame_interval_ns);
        if (state.in_recording) last_recorded_arrival_ns = last_arrival_ns;
        ++sequence_number;
        if (state.in_recording) ++summary.recorded_frames;
      }
      bracket_sums.push_back(std::move(acc));
    }
    if (state.in_recording)
      rec_states.push_back({{"name", state.capture.name},
                            {"kind", state.capture.kind},
                            {"leds", state.capture.leds},
                            {"frames", state_frames}});

    if (!state.in_capture || !options.write_capture) continue;
    // The capture set's frame: the mean of the kept frames; with brackets, an HDR merge
    // (each sample from the longest unsaturated exposure, scaled to the shortest one).
    const auto t_merge = Clock::now();
    const std::vector<double>& ex = state.capture.exposures_us;
    const double shortest = *std::min_element(ex.begin(), ex.end());
    core::Image merged(w, h, channels);
    const double norm = 1.0 / (65535.0 * state.kept_frames);
    if (ex.size() == 1) {
      const uint32_t* a = bracket_sums[0].data();
      for (std::size_t i = 0; i < merged.size(); ++i) merged.data()[i] = static_cast<float>(a[i] * norm);
    } else {
      for (std::size_t i = 0; i < merged.size(); ++i) {
        double best = -1, best_exposure = 0;
        for (std::size_t b = 0; b < ex.size(); ++b) {
          const double v = bracket_sums[b][i] * norm;
          if (v < 0.95 && ex[b] > best_exposure) {
            best = v;
            best_exposure = ex[b];
          }
        }
        if (best < 0) {  // saturated in every bracket: the shortest one
          const std::size_t b = std::min_element(ex.begin(), ex.end()) - ex.begin();
          best = bracket_sums[b][i] * norm;
          best_exposure = ex[b];
        }
        merged.data()[i] = static_cast<float>(std::min(1.0, best * shortest / best_exposure));
      }
    }
    cframe.file = "frames/" + state.capture.name + ".png";
    cframe.exposure_us = shortest;
    cframe.frames_averaged = state.kept_frames;
    cframe.hdr = ex.size() > 1;
    summary.frame_seconds += Seconds(t_merge);
    capture.states.push_back(state.capture);
    cframe.state = static_cast<int>(capture.states.size()) - 1;
    capture.frames.push_back(cframe);
    // PNG encoding is the slow part: overlap it with the next state's rendering.
    const fs::path png = capture_dir / cframe.file;
    pending_writes.push_back(std::async(std::launch::async, [png, img = std::move(merged)] {
      core::WriteOptions o;
      o.bits = 16;
      o.encode = core::WriteOptions::Encode::kLinear;
      o.metadata = {{"png:compressionLevel", "0"}};  // noisy 16-bit data barely compresses; zlib would cost 3x the time
      core::WriteImage(png, img.view(), o);
    }));
    while (pending_writes.size() > 3) {
      pending_writes.front().get();
      pending_writes.erase(pending_writes.begin());
    }
    ++summary.capture_frames;
  }
  // Everything off at the end.
  {
    int64_t t_event = last_recorded_arrival_ns + static_cast<int64_t>(options.switch_delay_us * 1000);
    for (std::size_t i = 0; i < rig.leds.size(); ++i) {
      if (!lit[i]) continue;
      const rigconfig::Led& led = rig.leds[i];
      gpio_events.push_back({{"timestamp_ns", t_event},
                             {"chip", led.chip},
                             {"line", led.line},
                             {"value", led.active_high ? 0 : 1},
                             {"led", led.id},
                             {"on", false}});
      t_event += 1000;
    }
  }
  const auto t_files = Clock::now();
  for (auto& f : pending_writes) f.get();

  const std::string created = "1970-01-01T00:00:01Z";  // the simulated clock (start_time_ns)
  if (options.write_capture) {
    // The sample mask: pixels that see the sample (the fit's region).
    core::Image mask(w, h, 1, 0.0f);
    for (std::size_t p = 0; p < mask.size(); ++p)
      mask.data()[p] = scene.surfaces()[p] == Surface::kSample ? 1.0f : 0.0f;
    core::WriteOptions mo;
    mo.bits = 8;
    mo.encode = core::WriteOptions::Encode::kLinear;
    core::WriteImage(capture_dir / "mask.png", mask.view(), mo);
    capture.mask = "mask.png";
    capture.complete = true;
    capture.created = created;
    capture.extra = {{"simulated",
                      {{"seed", options.scene.seed},
                       {"material", options.scene.material.name},
                       {"truth", "../truth/truth.json"},
                       {"recording", "../recording/recording.json"}}}};
    core::WriteCaptureSet(capture_dir, capture);
  }

  if (options.write_recording) {
    json leds = json::array();
    for (const rigconfig::Led& led : rig.leds) {
      leds.push_back(
          {{"id", led.id}, {"chip", led.chip}, {"line", led.line}, {"active", led.active_high ? "high" : "low"}});
    }
    json recording = {
        {"format", kRecordingFormat},
        {"created", created},
        {"rig", rigconfig::ToJson(rig)},
        {"camera",
         {{"width", w},
          {"height", h},
          {"pixel_format", rigconfig::ToString(format)},
          {"bytes_per_line", w * rigconfig::BytesPerPixel(format)},
          {"transfer", rigconfig::ToString(cam.transfer)},
          {"ycbcr", format == rigconfig::PixelFormat::kYuyv ? "bt601-full" : "none"},
          {"fps", cam.fps},
          {"frame_interval_ns", frame_interval_ns},
          {"timestamp", "start of exposure, simulated CLOCK_MONOTONIC"}}},
        {"timing",
         {{"delivery_delay_frames", options.delivery_delay_frames},
          {"switch_delay_us", options.switch_delay_us},
          {"led_latency_us", options.led_latency_us},
          {"frame_jitter_us", options.frame_jitter_us}}},
        {"leds", leds},
        {"states", rec_states},
        {"frames", rec_frames},
        {"gpio_events", gpio_events},
    };
    core::WriteFileAtomic(recording_dir / "recording.json", recording.dump(1));
  }

  if (options.write_truth) {
    const core::CameraGeometry& geo = scene.camera();
    const Eigen::Vector3d centre = geo.CameraCentreInSample();
    double mean_intensity = 0;
    for (const TrueLed& l : scene.leds()) mean_intensity += l.intensity.mean();
    mean_intensity /= std::max<std::size_t>(1, scene.leds().size());
    json leds = json::array();
    core::Calibration calib;
    calib.camera = geo;
    calib.light_model = core::LightModel::kPoint;
    calib.light_model_reason = "simulated near LEDs (ground truth)";
    for (std::size_t k = 0; k < scene.leds().size(); ++k) {
      const TrueLed& l = scene.leds()[k];
      json highlights = json::array();
      for (std::size_t s = 0; s < rig.targets.spheres.size(); ++s) {
        const auto px = scene.SphereHighlightPixel(int(s), int(k));
        highlights.push_back({{"sphere", s},
                              {"point_mm", core::Vec3Json(scene.SphereHighlightPoint(int(s), int(k)))},
                              {"pixel", px ? json::array({px->x(), px->y()}) : json(nullptr)}});
      }
      leds.push_back({{"id", l.id},
                      {"position_mm", core::Vec3Json(l.position_mm)},
                      {"nominal_position_mm", core::Vec3Json(l.nominal_position_mm)},
                      {"direction", core::Vec3Json(Eigen::Vector3d(l.position_mm.normalized()))},
                      {"intensity", core::Vec3Json(l.intensity)},
                      {"nominal_intensity", core::Vec3Json(l.nominal_intensity)},
                      {"sphere_highlights", highlights}});
      core::LedCalibration lc;
      lc.id = l.id;
      lc.direction_in_sample = l.position_mm.normalized();
      lc.position_in_sample_mm = l.position_mm;
      lc.intensity = (l.intensity / mean_intensity).cast<float>();
      lc.source = "given";
      calib.leds.push_back(lc);
    }
    json tags = json::array();
    for (const TrueTag& t : scene.tags()) {
      json corners = json::array(), pixels = json::array();
      for (const auto& c : t.corners_mm) {
        corners.push_back(core::Vec3Json(c));
        const Eigen::Vector2d px = geo.intrinsics.Project(geo.cam_from_sample * c);
        pixels.push_back({px.x(), px.y()});
      }
      tags.push_back({{"id", t.id}, {"row", t.row}, {"col", t.col}, {"corners_mm", corners}, {"corners_px", pixels}});
    }
    json spheres = json::array();
    for (const auto& s : rig.targets.spheres) {
      const Eigen::Vector2d px = geo.intrinsics.Project(geo.cam_from_sample * s.centre_mm);
      spheres.push_back(
          {{"centre_mm", core::Vec3Json(s.centre_mm)}, {"radius_mm", s.radius_mm}, {"centre_px", {px.x(), px.y()}}});
    }
    json board_views = json::array();
    for (const PlannedState& st : states) {
      if (st.cam_from_board)
        board_views.push_back({{"state", st.capture.name}, {"cam_from_board", Matrix4Json(*st.cam_from_board)}});
    }
    const MaterialSpec& m = options.scene.material;
    const auto& k = geo.intrinsics;
    json truth = {
        {"format", kTruthFormat},
        {"seed", options.scene.seed},
        {"rig", rig.name},
        {"camera",
         {{"width", k.width},
          {"height", k.height},
          {"fx", k.fx},
          {"fy", k.fy},
          {"cx", k.cx},
          {"cy", k.cy},
          {"distortion", k.distortion},
          {"cam_from_sample", Matrix4Json(geo.cam_from_sample)},
          {"centre_in_sample_mm", core::Vec3Json(centre)}}},
        {"radiometry",
         {{"model", "value = scale(exposure) * vignetting(u,v) * sum_k I_k (|p_k|/d_k)^2 f_k"},
          {"radiometric_scale", options.scene.radiometric_scale},
          {"reference_exposure_us", kReferenceExposureUs},
          {"gain", cam.gain},
          {"ambient", options.scene.ambient},
          {"black_level", options.black_level},
          {"full_well_e", options.full_well_e},
          {"read_noise_e", options.read_noise_e},
          {"noise", options.noise},
          {"flat_field", "flat_field.exr"}}},
        {"material",
         {{"name", m.name},
          {"kd", "albedo map (material.exr albedo.*)"},
          {"ks", core::Vec3Json(m.ks)},
          {"n", m.exponent},
          {"s_amplitude", m.s_amplitude},
          {"height_amplitude_mm", m.height_amplitude_mm},
          {"bump_radius_mm", m.bump_radius_mm},
          {"self_shadowing", m.height_amplitude_mm > 0},
          {"maps", "material.exr"},
          {"channels", Scene::TruthChannelNames()}}},
        {"leds", leds},
        {"board", {{"family", "tag36h11"}, {"tags", tags}}},
        {"board_views", board_views},
        {"spheres", spheres},
        {"sample_pixels", std::count(scene.surfaces().begin(), scene.surfaces().end(), Surface::kSample)},
    };
    core::WriteFileAtomic(truth_dir / "truth.json", truth.dump(1));
    calib.flat_field = "flat_field.exr";
    core::WriteCalibration(truth_dir / "calibration.json", calib);
    // A fixed DateTime keeps the file byte-identical between runs (OpenEXR would stamp now).
    WriteFloatImage(truth_dir / "flat_field.exr", scene.Vignetting(), {{"DateTime", "1970:01:01 00:00:01"}});
    const core::Image maps = scene.TruthMaps();
    core::Material material(w, h, Scene::TruthChannelNames());
    std::copy(maps.data(), maps.data() + maps.size(), material.data());
    material.model = "sim-truth";
    material.params = {{"ks", core::Vec3Json(m.ks)}, {"n", m.exponent}, {"material", m.name}};
    material.provenance = {{"tool", "photorig simulate"}, {"rig", rig.name}, {"seed", options.scene.seed}};
    core::WriteMaterial(truth_dir / "material.exr", material);
  }
  summary.write_seconds += Seconds(t_files);
  summary.total_seconds = Seconds(t_start);
  summary.ok = true;
  return summary;
}

}  // namespace photorig::sim
