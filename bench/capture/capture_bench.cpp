// Capture benchmarks (docs/benchmarks.md, "Capture"). Every figure of a sequence is a ratio
// to its lower bound taken within the run (the bound is computed, not measured), with the
// 1-minute load average and the process CPU time beside it, because the machine is shared.
//
//  - BM_Sequence: a full sequence on the replay camera at a fixed frame rate against its
//    lower bound states × (settle + kept frames) / fps. `writer`: 0 = none (RunSequence
//    with a sink that drops the result: the sequencing overhead alone), 1 = 16-bit PNG
//    (level 0), 2 = 16-bit uncompressed TIFF, 3 = PNG level 1 (the full RunCaptureJob).
//    Counters: capture_ratio (last frame dequeued, LEDs off / bound; target ≤ 1.05),
//    sequence_ratio (every state converted and handed to the writer / bound), job_ratio
//    (everything on disk, capture.json final / bound: bounded by the encode throughput),
//    drops (sequence gaps seen), cpu_s (process CPU per run), load1, max_lag_ms (longest a
//    finished frame waited for the capture thread), queue_wait_s (capture thread blocked on
//    a full conversion queue).
//  - BM_Stream1280x960Yuyv60: the V4L2 backend on the fake device at 60 fps, 1280×960
//    YUYV, every frame dequeued and converted to linear RGB. Target: no frame dropped.
//  - BM_ConvertYuyv1280x960 / BM_AccumulateYuyv1280x960: the conversion alone.
//  - BM_EncodeFrame1280x960: one 1280×960 RGB state through core::WriteImage: format 0 PNG
//    level 0 with libpng's adaptive row filters (the writer's old default), 1 PNG level 1,
//    2 PNG level 6, 3 TIFF zip (OIIO's default), 4 EXR float, 5 PNG level 0 without filters
//    (the writer's default now), 6 TIFF uncompressed (the writer's TIFF default now), 7 PNG
//    level 1 without filters: CPU ms per frame and MB/s of 16-bit RGB (7.4 MB a frame).
//  - BM_CaptureJsonRewrite: one atomic capture.json replace (temp, fsync, rename) of a
//    42-state set, the writer's per-frame cost for "a kill loses at most the frame in flight".
#include <benchmark/benchmark.h>
#include <sys/resource.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <random>
#include <sstream>

#include "capture/backend.h"
#include "capture/capture_job.h"
#include "capture/convert.h"
#include "capture/v4l2/fake_v4l2_device.h"
#include "capture/v4l2/v4l2_camera.h"
#include "core/capture_set.h"
#include "core/image_io.h"
#include "rig-config/plan.h"
#include "rig-config/rig.h"

namespace photorig::capture {
namespace {

namespace fs = std::filesystem;

rigconfig::Rig BenchRig(int leds, int width, int height, double fps, int settle, int kept) {
  std::ostringstream y;
  y << "format: photorig.rig/1\nname: bench\ncamera:\n  width: " << width << "\n  height: " << height
    << "\n  pixel_format: YUYV\n  fps: " << fps << "\n  exposure_us: 4000\nleds:\n";
  for (int i = 0; i < leds; ++i)
    y << "  - {id: " << i << ", line: " << i << ", position_mm: [" << 10 * i << ", 0, 100]}\n";
  y << "sequence:\n  settle_frames: " << settle << "\n  frames_per_state: " << kept << "\n  dark_frames: " << kept
    << "\n";
  return rigconfig::ParseRig(y.str(), "bench.yaml");
}

fs::path TempDir() {
  std::random_device rd;
  fs::path p = fs::temp_directory_path() / ("photorig_bench_" + std::to_string(rd()));
  fs::create_directories(p);
  return p;
}

double ProcessCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double Load1() {
  double l[1] = {0};
  return getloadavg(l, 1) == 1 ? l[0] : -1;
}

// Args: writer, fps, LEDs, settle frames, kept frames, width, rt (SCHED_FIFO priority of
// the capture thread, 0 = normal).
void BM_Sequence(benchmark::State& state) {
  const int writer = static_cast<int>(state.range(0));
  const double fps = static_cast<double>(state.range(1));
  const int leds = static_cast<int>(state.range(2));
  const int settle = static_cast<int>(state.range(3));
  const int kept = static_cast<int>(state.range(4));
  const int width = static_cast<int>(state.range(5));
  const int height = width * 3 / 4;
  const int rt = static_cast<int>(state.range(6));
  const rigconfig::Rig rig = BenchRig(leds, width, height, fps, settle, kept);
  SequencerOptions so = SequencerOptionsFromRig(rig);
  so.realtime_priority = rt;
  BackendOptions bo;
  bo.replay.latency_frames = 1;
  Backend backend(rig, bo);
  const fs::path root = TempDir();
  const std::vector<core::CaptureState> plan = rigconfig::PlanStates(rig);
  const int states = static_cast<int>(plan.size());
  const double bound_s = states * (settle + kept) / fps;
  double capture_s = 0, seq_s = 0, job_s = 0, cpu_s = 0, load = 0, lag_ms = 0, wait_s = 0;
  int64_t drops = 0, n = 0;
  int run = 0;
  for (auto _ : state) {
    auto camera = backend.OpenCamera();
    load += Load1();
    const double cpu0 = ProcessCpuSeconds();
    const auto t0 = std::chrono::steady_clock::now();
    SequenceSummary s;
    if (writer == 0) {
      std::vector<int> todo(plan.size());
      for (int i = 0; i < states; ++i) todo[i] = i;
      int64_t kept_states = 0;
      s = RunSequence(
          plan, todo, so, backend.leds(), camera.get(),
          [&](StateResult&& r) { kept_states += r.image.empty() ? 0 : 1; }, {}, nullptr);
      if (!s.ok() || kept_states != states) state.SkipWithError(s.BriefReport().c_str());
    } else {
      CaptureJobOptions o;
      o.dir = root / ("run" + std::to_string(run++));
      o.sequencer = so;
      o.writer.image_format = writer == 2 ? "tiff" : "png";
      o.writer.png_compression = writer == 3 ? 1 : 0;
      const CaptureJobSummary js = RunCaptureJob(rig, backend.leds(), camera.get(), o, {}, nullptr);
      if (js.result != "complete") state.SkipWithError(js.BriefReport().c_str());
      s = js.sequence;
    }
    job_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    cpu_s += ProcessCpuSeconds() - cpu0;
    capture_s += s.capture_seconds;
    seq_s += s.seconds;
    drops += s.frames_dropped;
    if (rt > 0 && !s.realtime) state.SkipWithError("no privilege for SCHED_FIFO");
    lag_ms = std::max(lag_ms, s.max_dequeue_lag_ms);
    wait_s += s.queue_wait_seconds;
    ++n;
  }
  fs::remove_all(root);
  state.counters["lower_bound_s"] = bound_s;
  state.counters["capture_ratio"] = capture_s / n / bound_s;
  state.counters["sequence_ratio"] = seq_s / n / bound_s;
  state.counters["job_ratio"] = job_s / n / bound_s;
  state.counters["drops"] = static_cast<double>(drops);
  state.counters["cpu_s"] = cpu_s / n;
  state.counters["max_lag_ms"] = lag_ms;
  state.counters["queue_wait_s"] = wait_s / n;
  state.counters["load1"] = load / n;
}
BENCHMARK(BM_Sequence)
    ->ArgNames({"writer", "fps", "leds", "settle", "kept", "width", "rt"})
    ->Args({0, 30, 24, 2, 1, 640, 0})
    ->Args({1, 30, 24, 2, 1, 640, 0})
    ->Args({0, 60, 24, 2, 2, 640, 0})
    ->Args({1, 60, 24, 2, 2, 640, 0})
    ->Args({0, 60, 8, 2, 4, 1280, 0})
    ->Args({1, 60, 8, 2, 4, 1280, 0})
    ->Args({2, 60, 8, 2, 4, 1280, 0})
    ->Args({3, 60, 8, 2, 4, 1280, 0})
    ->Args({0, 60, 8, 2, 4, 1280, 10})
    ->Args({1, 60, 8, 2, 4, 1280, 10})
    ->Args({2, 60, 8, 2, 4, 1280, 10})
    ->Iterations(2)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_Stream1280x960Yuyv60(benchmark::State& state) {
  const int w = 1280, h = 960;
  std::vector<uint8_t> frame(std::size_t(w) * h * 2);
  for (std::size_t i = 0; i < frame.size(); ++i) frame[i] = static_cast<uint8_t>((i * 7) & 0xff);
  FakeV4l2Options fo;
  fo.formats = {{kFourccYuyv, w, h}};
  fo.fps = 60;
  auto dev = std::make_shared<FakeV4l2Device>(fo, [&](const FakeFrameRequest&, uint8_t* dst, std::size_t cap) {
    const std::size_t n = std::min(cap, frame.size());
    std::memcpy(dst, frame.data(), n);
    return n;
  });
  V4l2CameraOptions co;
  co.width = w;
  co.height = h;
  co.fps = 60;
  co.exposure_us = 5000;
  const int frames = static_cast<int>(state.range(0));
  int64_t gaps = 0, got = 0;
  double convert_s = 0;
  for (auto _ : state) {
    V4l2Camera cam(co, dev);
    cam.Start();
    RawFrame f;
    core::Image img, acc(w, h, 3);
    int64_t last = -1;
    for (int i = 0; i < frames; ++i) {
      if (!cam.Next(std::chrono::milliseconds(1000), &f)) {
        state.SkipWithError("timeout");
        break;
      }
      if (last >= 0) gaps += f.sequence - last - 1;
      last = f.sequence;
      const auto t0 = std::chrono::steady_clock::now();
      AccumulateLinear(f, {}, &acc, &img);
      convert_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      ++got;
    }
    cam.Stop();
    benchmark::DoNotOptimize(acc.data());
  }
  const FakeV4l2Stats st = dev->stats();
  state.counters["frames"] = static_cast<double>(got);
  state.counters["sequence_gaps"] = static_cast<double>(gaps);
  state.counters["dropped_no_buffer"] = static_cast<double>(st.dropped_no_buffer);
  state.counters["convert_ms_per_frame"] = 1000.0 * convert_s / std::max<int64_t>(1, got);
  state.counters["fps"] = benchmark::Counter(static_cast<double>(got), benchmark::Counter::kIsRate);
  state.counters["load1"] = Load1();
}
BENCHMARK(BM_Stream1280x960Yuyv60)->Arg(300)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_ConvertYuyv1280x960(benchmark::State& state) {
  RawFrame f;
  f.format = {kFourccYuyv, 1280, 960, 2560, 2560 * 960};
  f.bytes.assign(2560 * 960, 100);
  core::Image out;
  for (auto _ : state) {
    ConvertToLinear(f, {}, &out);
    benchmark::DoNotOptimize(out.data());
  }
}
BENCHMARK(BM_ConvertYuyv1280x960)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_AccumulateYuyv1280x960(benchmark::State& state) {
  RawFrame f;
  f.format = {kFourccYuyv, 1280, 960, 2560, 2560 * 960};
  f.bytes.assign(2560 * 960, 100);
  core::Image sum, scratch;
  for (auto _ : state) {
    AccumulateLinear(f, {}, &sum, &scratch);
    benchmark::DoNotOptimize(sum.data());
  }
}
BENCHMARK(BM_AccumulateYuyv1280x960)->Unit(benchmark::kMillisecond)->UseRealTime();

// A noisy linear RGB frame: what a 4-frame average of a real sample looks like to zlib.
core::Image NoisyFrame(int w, int h) {
  core::Image img(w, h, 3);
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> noise(-0.01f, 0.01f);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) img.at(x, y, c) = std::clamp(0.2f + 0.1f * c + 0.0002f * x + noise(rng), 0.0f, 1.0f);
    }
  }
  return img;
}

// Arg: the format numbers of the header comment.
void BM_EncodeFrame1280x960(benchmark::State& state) {
  const int format = static_cast<int>(state.range(0));
  const core::Image img = NoisyFrame(1280, 960);
  const fs::path dir = TempDir();
  const char* ext[] = {".png", ".png", ".png", ".tif", ".exr", ".png", ".tif", ".png"};
  const int level[] = {0, 1, 6, 0, 0, 0, 0, 1};
  core::WriteOptions wo;
  wo.bits = format == 4 ? 32 : 16;
  wo.encode = core::WriteOptions::Encode::kLinear;
  if (ext[format] == std::string(".png")) wo.metadata["png:compressionLevel"] = std::to_string(level[format]);
  if (format >= 5 && ext[format] == std::string(".png")) wo.metadata["png:filter"] = "8";
  if (format == 6) wo.metadata["compression"] = "none";
  const double cpu0 = ProcessCpuSeconds();
  int64_t frames = 0;
  for (auto _ : state) {
    core::WriteImage(dir / (std::string("frame") + ext[format]), img.view(), wo);
    ++frames;
  }
  const double cpu = ProcessCpuSeconds() - cpu0;
  std::uintmax_t bytes = fs::file_size(dir / (std::string("frame") + ext[format]));
  fs::remove_all(dir);
  const double mb16 = 1280.0 * 960 * 3 * 2 / 1e6;
  state.counters["cpu_ms_per_frame"] = 1000 * cpu / frames;
  state.counters["cpu_MBps_16bit"] = mb16 * frames / cpu;
  state.counters["file_MB"] = bytes / 1e6;
  state.counters["load1"] = Load1();
}
BENCHMARK(BM_EncodeFrame1280x960)->ArgName("format")->DenseRange(0, 7)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_CaptureJsonRewrite(benchmark::State& state) {
  const rigconfig::Rig rig = BenchRig(40, 1280, 960, 60, 2, 4);
  const fs::path dir = TempDir();
  core::CaptureSet set;
  set.states = rigconfig::PlanStates(rig);
  for (int i = 0; i < static_cast<int>(set.states.size()); ++i) {
    core::CaptureFrame f;
    f.state = i;
    f.file = "frames/" + set.states[i].name + ".png";
    f.exposure_us = 4000;
    f.sequence = {6 * i + 2, 6 * i + 3, 6 * i + 4, 6 * i + 5};
    set.frames.push_back(f);
  }
  const double cpu0 = ProcessCpuSeconds();
  int64_t n = 0;
  for (auto _ : state) {
    core::WriteCaptureSet(dir, set);
    ++n;
  }
  state.counters["cpu_ms"] = 1000 * (ProcessCpuSeconds() - cpu0) / n;
  state.counters["bytes"] = static_cast<double>(fs::file_size(dir / "capture.json"));
  fs::remove_all(dir);
}
BENCHMARK(BM_CaptureJsonRewrite)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace photorig::capture

BENCHMARK_MAIN();
