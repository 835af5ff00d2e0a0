// Viewer frame rate at 1920x1080 (docs/benchmarks.md, "Viewer"). Each run renders `frames`
// frames with the light moving every frame (so nothing can be cached between frames) and
// glFinish after each. Every case runs the naive shader (all of eq. 5 per pixel, three RGBA16F
// maps, sRGB pow in the shader, every window pixel shaded) and the optimised path alternately in
// the same process, so `speedup` (naive CPU ms / optimised CPU ms) holds on a loaded machine.
// Counters: cpu_ms (all llvmpipe threads, per frame), fps_idle_est (cores / cpu_ms: the rate on
// an otherwise idle box, assuming the rasteriser threads scale), fps (wall clock, meaningless
// under load), load1 (/proc/loadavg at the end).
//   xvfb-run -a -s "-noreset -screen 0 1920x1080x24" build/bench/bench_viewer
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdio>
#include <fstream>

#include "tests/viewer/synthetic.h"
#include "viewer/viewer.h"

namespace photorig::viewer {
namespace {

double Load1() {
  std::ifstream in("/proc/loadavg");
  double load = 0;
  in >> load;
  return load;
}

struct Case {
  Model model = Model::kPhongSrf;
  bool flat = true;
  int material_w = 1920, material_h = 1080;
  Geometry geometry = Geometry::kPlane;
  bool swap = false;
  TexturePrecision precision = TexturePrecision::kHalf;
  bool shade_at_material_size = true;
  bool framebuffer_srgb = true;
};

void Run(benchmark::State& state, const Case& c) {
  testing::SyntheticOptions o;
  o.model = c.model;
  o.flat = c.flat;
  o.width = c.material_w;
  o.height = c.material_h;
  const core::Material material = testing::MakeMaterial(o);
  FrameBenchOptions options;
  options.precision = c.precision;
  options.geometry = c.geometry;
  options.swap = c.swap;
  options.shade_at_material_size = c.shade_at_material_size;
  options.framebuffer_srgb = c.framebuffer_srgb;
  options.frames = 20;
  FrameBenchOptions naive = options;
  naive.naive = true;
  // Alternate naive / optimised twice and keep each one's cheaper run (less disturbed by the
  // other processes of a shared machine).
  FrameBenchSummary best, best_naive;
  for (auto _ : state) {
    try {
      for (int round = 0; round < 2; ++round) {
        const FrameBenchSummary n = BenchmarkFrames(material, naive);
        const FrameBenchSummary f = BenchmarkFrames(material, options);
        if (!best_naive.ok || n.cpu_ms < best_naive.cpu_ms) best_naive = n;
        if (!best.ok || f.cpu_ms < best.cpu_ms) best = f;
      }
    } catch (const std::exception& e) {
      state.SkipWithError(e.what());
      return;
    }
  }
  state.counters["cpu_ms"] = best.cpu_ms;
  state.counters["fps_idle_est"] = best.fps_idle_estimate;
  state.counters["fps"] = best.fps;
  state.counters["naive_cpu_ms"] = best_naive.cpu_ms;
  state.counters["naive_fps_idle_est"] = best_naive.fps_idle_estimate;
  state.counters["speedup"] = best.cpu_ms > 0 ? best_naive.cpu_ms / best.cpu_ms : 0;
  state.counters["load1"] = Load1();
  state.SetLabel(best.shader);
}

#define VIEWER_BENCH(name, ...)                                        \
  void name(benchmark::State& state) { Run(state, Case __VA_ARGS__); } \
  BENCHMARK(name)->Iterations(1)->Unit(benchmark::kMillisecond)

// Every model on a flat sample, one texel per pixel at 1080p (the figure).
VIEWER_BENCH(PhongSrf, {Model::kPhongSrf});
VIEWER_BENCH(Phong, {Model::kPhong});
VIEWER_BENCH(Ptm, {Model::kPtm});
VIEWER_BENCH(PtmLrgb, {Model::kPtmLrgb});
VIEWER_BENCH(Hsh2, {Model::kHsh2});
VIEWER_BENCH(Hsh3, {Model::kHsh3});
VIEWER_BENCH(Lambert, {Model::kLambert});
VIEWER_BENCH(PhongSrfAlbedo, {Model::kPhongSrfAlbedo});
VIEWER_BENCH(PhongSrf2, {Model::kPhongSrf2});
VIEWER_BENCH(WardSrf, {Model::kWardSrf});
VIEWER_BENCH(MultiPhongSrf, {Model::kMultiPhongSrf});
// The paper's model: what each step is worth.
VIEWER_BENCH(PhongSrf_Quantised, {.precision = TexturePrecision::kQuantised});
VIEWER_BENCH(Ptm_Quantised, {.model = Model::kPtm, .precision = TexturePrecision::kQuantised});
VIEWER_BENCH(PhongSrf_ShaderSrgb, {.framebuffer_srgb = false});
VIEWER_BENCH(PhongSrf_Normals, {.flat = false});
VIEWER_BENCH(PhongSrf_Swap, {.swap = true});
// A DiLiGenT-sized material stretched to the 1080p frame: shaded at 612x512 and scaled, or
// shaded per window pixel from bilinear maps.
VIEWER_BENCH(PhongSrf_612x512, {.material_w = 612, .material_h = 512});
VIEWER_BENCH(PhongSrf_612x512_PerWindowPixel, {.material_w = 612, .material_h = 512, .shade_at_material_size = false});
VIEWER_BENCH(PhongSrf_Sphere, {.geometry = Geometry::kSphere});

}  // namespace
}  // namespace photorig::viewer

BENCHMARK_MAIN();
