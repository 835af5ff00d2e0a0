// Capture benchmarks (docs/benchmarks.md, "Capture"):
//  - BM_SequenceVsLowerBound: a full capture (sequencer + writer, replay camera at a fixed
//    frame rate) against its lower bound states × (settle + kept frames) / fps. Target:
//    ratio ≤ 1.05.
//  - BM_Stream1280x960Yuyv60: the V4L2 backend on the fake device at 60 fps, 1280×960
//    YUYV, every frame dequeued and converted to linear RGB (the sequencer's work for a
//    kept frame). Target: no frame dropped.
//  - BM_ConvertYuyv1280x960: the conversion alone.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>
#include <sstream>

#include "capture/backend.h"
#include "capture/capture_job.h"
#include "capture/convert.h"
#include "capture/v4l2/fake_v4l2_device.h"
#include "capture/v4l2/v4l2_camera.h"
#include "rig-config/rig.h"

namespace photorig::capture {
namespace {

namespace fs = std::filesystem;

rigconfig::Rig BenchRig(int leds, int width, int height, double fps, int settle, int kept) {
  std::ostringstream y;
  y << "format: photorig.rig/1\nname: bench\ncamera:\n  width: " << width << "\n  height: " << height
    << "\n  pixel_format: YUYV\n  fps: " << fps << "\n  exposure_us: 4000\nleds:\n";
  for (int i = 0; i < leds; ++i) y << "  - {id: " << i << ", line: " << i << ", position_mm: [" << 10 * i << ", 0, 100]}\n";
  y << "sequence:\n  settle_frames: " << settle << "\n  frames_per_state: " << kept << "\n  dark_frames: " << kept << "\n";
  return rigconfig::ParseRig(y.str(), "bench.yaml");
}

fs::path TempDir() {
  std::random_device rd;
  fs::path p = fs::temp_directory_path() / ("photorig_bench_" + std::to_string(rd()));
  fs::create_directories(p);
  return p;
}

// Args: fps, LEDs, settle frames, kept frames, width.
void BM_SequenceVsLowerBound(benchmark::State& state) {
  const double fps = static_cast<double>(state.range(0));
  const int leds = static_cast<int>(state.range(1));
  const int settle = static_cast<int>(state.range(2));
  const int kept = static_cast<int>(state.range(3));
  const int width = static_cast<int>(state.range(4));
  const int height = width * 3 / 4;
  const rigconfig::Rig rig = BenchRig(leds, width, height, fps, settle, kept);
  BackendOptions bo;
  bo.replay.latency_frames = 1;
  Backend backend(rig, bo);
  const fs::path root = TempDir();
  const int states = leds + 2;
  const double bound_s = states * (settle + kept) / fps;
  double seq_s = 0, job_s = 0;
  int64_t drops = 0, n = 0;
  int run = 0;
  for (auto _ : state) {
    CaptureJobOptions o;
    o.dir = root / ("run" + std::to_string(run++));
    o.sequencer = SequencerOptionsFromRig(rig);
    auto camera = backend.OpenCamera();
    const auto t0 = std::chrono::steady_clock::now();
    const CaptureJobSummary s = RunCaptureJob(rig, backend.leds(), camera.get(), o, {}, nullptr);
    job_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (s.result != "complete") state.SkipWithError(s.BriefReport().c_str());
    seq_s += s.sequence.seconds;
    drops += s.sequence.frames_dropped;
    ++n;
  }
  fs::remove_all(root);
  state.counters["lower_bound_s"] = bound_s;
  state.counters["sequence_s"] = seq_s / n;
  state.counters["job_s"] = job_s / n;
  state.counters["ratio"] = seq_s / n / bound_s;
  state.counters["job_ratio"] = job_s / n / bound_s;
  state.counters["drops"] = static_cast<double>(drops);
}
BENCHMARK(BM_SequenceVsLowerBound)
    ->ArgNames({"fps", "leds", "settle", "kept", "width"})
    ->Args({30, 24, 2, 1, 640})
    ->Args({60, 24, 2, 2, 640})
    ->Args({60, 8, 2, 4, 1280})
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

}  // namespace
}  // namespace photorig::capture

BENCHMARK_MAIN();
