// Viewer frame rate at 1920x1080 (docs/benchmarks.md, "Viewer"). Each benchmark renders
// `frames` frames with the light moving every frame (so nothing can be cached between frames)
// and glFinish after each; the fps counter is the figure to read.
//   xvfb-run -a -s "-screen 0 1920x1080x24" build/bench/bench_viewer
#include <benchmark/benchmark.h>

#include <cstdio>

#include "tests/viewer/synthetic.h"
#include "viewer/viewer.h"

namespace photorig::viewer {
namespace {

void Run(benchmark::State& state, Model model, bool flat, bool naive, TexturePrecision precision,
         Geometry geometry, bool swap, int material_w, int material_h, bool srgb = true) {
  testing::SyntheticOptions o;
  o.model = model;
  o.flat = flat;
  o.width = material_w;
  o.height = material_h;
  const core::Material material = testing::MakeMaterial(o);
  FrameBenchOptions options;
  options.naive = naive;
  options.precision = precision;
  options.geometry = geometry;
  options.swap = swap;
  options.srgb = srgb;
  options.frames = 20;
  FrameBenchSummary summary;
  for (auto _ : state) {
    try {
      summary = BenchmarkFrames(material, options);
    } catch (const std::exception& e) {
      state.SkipWithError(e.what());
      return;
    }
  }
  state.counters["fps"] = summary.fps;
  state.counters["ms_per_frame"] = summary.mean_ms;
  state.counters["cpu_ms_per_frame"] = summary.cpu_ms;
  state.counters["fps_idle_est"] = summary.fps_idle_estimate;
  state.SetLabel(summary.shader);
}

#define VIEWER_BENCH(name, ...)                                                                    \
  void name(benchmark::State& state) { Run(state, __VA_ARGS__); }                                  \
  BENCHMARK(name)->Iterations(1)->Unit(benchmark::kMillisecond)

constexpr auto kHalf = TexturePrecision::kHalf;
constexpr auto kFloat = TexturePrecision::kFloat;
constexpr auto kPlane = Geometry::kPlane;
constexpr auto kSphere = Geometry::kSphere;

// The paper's model on a flat sample, one texel per pixel at 1080p.
VIEWER_BENCH(PhongSrf_Flat_Hoisted_Half, Model::kPhongSrf, true, false, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(PhongSrf_Flat_Hoisted_Float, Model::kPhongSrf, true, false, kFloat, kPlane, false, 1920, 1080);
VIEWER_BENCH(PhongSrf_Flat_Hoisted_Half_NoSrgb, Model::kPhongSrf, true, false, kHalf, kPlane, false, 1920, 1080, false);
VIEWER_BENCH(PhongSrf_Naive_Half, Model::kPhongSrf, true, true, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(PhongSrf_Normals_Hoisted_Half, Model::kPhongSrf, false, false, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(PhongSrf_Flat_Hoisted_Half_Swap, Model::kPhongSrf, true, false, kHalf, kPlane, true, 1920, 1080);
VIEWER_BENCH(PhongSrf_Flat_Hoisted_Half_Diligent612x512, Model::kPhongSrf, true, false, kHalf, kPlane, false, 612, 512);
VIEWER_BENCH(Phong_Flat_Hoisted_Half, Model::kPhong, true, false, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(Ptm_Hoisted_Half, Model::kPtm, true, false, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(Ptm_Naive_Half, Model::kPtm, true, true, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(Hsh3_Hoisted_Half, Model::kHsh3, true, false, kHalf, kPlane, false, 1920, 1080);
VIEWER_BENCH(PhongSrf_Sphere_Half, Model::kPhongSrf, true, false, kHalf, kSphere, false, 1920, 1080);

}  // namespace
}  // namespace photorig::viewer

BENCHMARK_MAIN();
