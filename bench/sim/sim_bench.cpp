// Simulator benchmarks (docs/benchmarks.md, "Simulator"). The target: the 40-LED rig at
// 1280×960 — capture set, recording and truth — in under 20 s on the 2-core build machine.
//
//   build/bench/bench_sim --benchmark_filter=Dome40
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "core/image_io.h"
#include "rig-config/rig.h"
#include "sim/pixel_format.h"
#include "sim/scene.h"
#include "sim/simulate.h"

namespace photorig::sim {
namespace {

namespace fs = std::filesystem;

fs::path BenchDir() {
  const fs::path dir = fs::temp_directory_path() / ("photorig-bench-sim-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  return dir;
}

// The whole `photorig simulate dome-40`: 42 states, 126 recorded YUYV frames, 42 16-bit PNGs.
void BM_SimulateDome40(benchmark::State& state) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-40");
  const fs::path dir = BenchDir();
  SimulateOptions o;
  o.scene.threads = static_cast<int>(state.range(0));
  o.write_recording = state.range(1) != 0;
  SimulateSummary s;
  for (auto _ : state) {
    s = Simulate(rig, o, dir);
    benchmark::DoNotOptimize(s.total_seconds);
  }
  state.counters["scene_s"] = s.scene_seconds;
  state.counters["render_s"] = s.render_seconds;
  state.counters["frames_s"] = s.frame_seconds;
  state.counters["files_s"] = s.write_seconds;
  fs::remove_all(dir);
}
BENCHMARK(BM_SimulateDome40)->Args({2, 1})->Args({2, 0})->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

// One state image of the 40-LED rig at 1280×960 (scene built once).
void BM_RenderOneLedDome40(benchmark::State& state) {
  const rigconfig::Rig rig = rigconfig::LoadRigOrBundled("dome-40");
  SceneOptions o;
  o.threads = static_cast<int>(state.range(0));
  const Scene scene(rig, o);
  int led = 0;
  for (auto _ : state) {
    core::Image img = scene.Render({led++ % 40}, 8000);
    benchmark::DoNotOptimize(img.data());
  }
}
BENCHMARK(BM_RenderOneLedDome40)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_EncodeYuyv1280(benchmark::State& state) {
  core::Image img(1280, 960, 3);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  for (std::size_t i = 0; i < img.size(); ++i) img.data()[i] = u(rng);
  for (auto _ : state) {
    auto bytes = EncodeFrame(img.view(), rigconfig::PixelFormat::kYuyv, rigconfig::Transfer::kSrgb);
    benchmark::DoNotOptimize(bytes.data());
  }
}
BENCHMARK(BM_EncodeYuyv1280)->Unit(benchmark::kMillisecond);

// A capture-set frame: 1280×960 RGB, 16-bit PNG.
void BM_WritePng16_1280(benchmark::State& state) {
  core::Image img(1280, 960, 3);
  std::mt19937 rng(1);
  std::normal_distribution<float> g(0.3f, 0.01f);
  for (std::size_t i = 0; i < img.size(); ++i) img.data()[i] = g(rng);
  const fs::path dir = BenchDir();
  core::WriteOptions o;
  o.bits = 16;
  o.encode = core::WriteOptions::Encode::kLinear;
  if (state.range(0) >= 0) o.metadata = {{"png:compressionLevel", std::to_string(state.range(0))}};
  for (auto _ : state) core::WriteImage(dir / "frame.png", img.view(), o);
  state.counters["bytes"] = double(fs::file_size(dir / "frame.png"));
  fs::remove_all(dir);
}
BENCHMARK(BM_WritePng16_1280)->Arg(-1)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
}  // namespace photorig::sim

BENCHMARK_MAIN();
