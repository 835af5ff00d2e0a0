// Fit benchmarks (docs/benchmarks.md, "Fit"). Uses diligent_ball from $PHOTORIG_DATA (or the
// configured data folder) when present, else a synthetic stack of the same shape.
//
//  BM_StreamingRead/threads/cold   a plain read of the same samples the residual stage visits
//                             (masked rows, fit lights, 3 channels, same band order)
//  BM_ResidualStage/threads/cold   the paper's residual stage (fit::FitLinear, phong+srf)
//                             cold = 1: the caches are flushed (a 256 MiB buffer is written,
//                             outside the timed region) before every iteration, so the
//                             samples come from memory as after a decode; cold = 0: the
//                             stack's 8 MB of samples stay in the last-level cache.
//  BM_Decode/threads          core::LoadStack of the whole set
//  BM_DecodeMaskRows/threads  the same, only the mask's bounding rows (what `photorig fit` decodes)
//  BM_LobeFit                 the Ceres paper-mode lobe fit
//  BM_FitEndToEnd             decode + normals + lobe + residual + metrics
//  BM_DefaultOverPaper        the command `photorig fit diligent_ball` (auto) against --model phong+srf,
//                             alternately; counters paper_s, auto_s, ratio
// items_per_second = pixel-samples (one pixel of one image, RGB) per second.
#include <benchmark/benchmark.h>
#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "core/dataset.h"
#include "fit/fit.h"
#include "fit/parallel.h"

namespace photorig::fit {
namespace {

std::filesystem::path DataDir() {
  if (const char* env = std::getenv("PHOTORIG_DATA")) return env;
  return PHOTORIG_DEFAULT_DATA;
}

struct Fixture {
  core::Dataset dataset;
  core::ImageStack stack;
  std::vector<uint8_t> mask;
  FitInputs inputs;
  std::vector<int> lights;
  BlinnPhongParams lobe;
  bool real = false;
};

Fixture& Get() {
  static std::unique_ptr<Fixture> f = [] {
    auto fx = std::make_unique<Fixture>();
    const auto ball = DataDir() / "diligent_ball";
    if (std::filesystem::exists(ball)) {
      fx->dataset = core::OpenDataset(ball);
      core::LoadStackOptions o;
      o.progress = false;
      fx->stack = core::LoadStack(fx->dataset, o);
      fx->mask = core::LoadMask(fx->dataset);
      fx->real = true;
    } else {
      // Synthetic stand-in: 96 lights, 612×512, a disc mask of ~16k pixels, random values.
      const int w = 612, h = 512, k = 96;
      fx->stack = core::ImageStack(k, w, h, 3, core::StackStorage::kUInt16);
      fx->mask.assign(std::size_t(w) * h, 0);
      uint32_t state = 1;
      for (int i = 0; i < k; ++i) {
        core::Light l;
        const double el = 0.3 + 1.2 * i / k, az = i * 2.4;
        l.direction_in_sample = Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
        fx->dataset.lights.lights.push_back(l);
        fx->dataset.images.push_back("synthetic.png");
        auto v = fx->stack.U16(i);
        for (int y = 0; y < h; ++y)
          for (int x = 0; x < w * 3; ++x) v.row(y)[x] = uint16_t((state = state * 1664525u + 1013904223u) >> 18);
      }
      fx->dataset.exposure_scale.assign(k, 1.0);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          fx->mask[std::size_t(y) * w + x] = (x - 306) * (x - 306) + (y - 256) * (y - 256) < 71 * 71;
    }
    fx->inputs = PrepareInputs(fx->dataset, fx->stack, fx->mask);
    std::vector<int> held;
    SplitHoldout(fx->dataset.size(), 8, &fx->lights, &held);
    NormalsOptions no;
    no.mode = NormalsOptions::Mode::kPs;
    EstimateNormals(no, fx->lights, &fx->inputs);
    fx->lobe = FitLobe(fx->inputs, fx->lights, LobeFitOptions{}).params;
    return fx;
  }();
  return *f;
}

// Writes and reads a buffer much larger than the last-level cache, so that no sample of the
// stack stays cached (untimed: called between PauseTiming and ResumeTiming).
void EvictCaches() {
  static std::vector<uint64_t> junk(std::size_t(256) << 17);  // 256 MiB
  uint64_t sum = 0;
  for (std::size_t i = 0; i < junk.size(); i += 8) sum += (junk[i] += i);
  benchmark::DoNotOptimize(sum);
}

int64_t PixelSamples(const Fixture& f) { return f.inputs.mask_pixels * int64_t(f.lights.size()); }

void BM_StreamingRead(benchmark::State& state) {
  Fixture& f = Get();
  const FitInputs& in = f.inputs;
  const int threads = static_cast<int>(state.range(0));
  const int band_rows = 16;
  const int bands = (in.row_end - in.row_begin + band_rows - 1) / band_rows;
  const uint16_t* base = in.stack->U16(0).data();
  const std::size_t ppi = in.stack->pixels_per_image();
  const bool cold = state.range(1) != 0;
  for (auto _ : state) {
    if (cold) {
      state.PauseTiming();
      EvictCaches();
      state.ResumeTiming();
    }
    std::atomic<uint64_t> total{0};
    ParallelFor(bands, threads, [&](int band, int) {
      const int y0 = in.row_begin + band * band_rows, y1 = std::min(in.row_end, y0 + band_rows);
      std::vector<int64_t> pix;
      for (int64_t p = int64_t(y0) * in.width; p < int64_t(y1) * in.width; ++p)
        if (in.mask[p]) pix.push_back(p);
      std::vector<float> acc(pix.size(), 0.0f);
      for (int k : f.lights) {
        const uint16_t* img = base + std::size_t(k) * ppi * 3;
        for (std::size_t i = 0; i < pix.size(); ++i) {
          const uint16_t* s = img + 3 * pix[i];
          acc[i] += float(s[0]) + float(s[1]) + float(s[2]);
        }
      }
      double sum = 0;
      for (float a : acc) sum += a;
      total += uint64_t(sum);
    });
    benchmark::DoNotOptimize(total.load());
  }
  state.SetItemsProcessed(state.iterations() * PixelSamples(f));
  state.SetLabel(f.real ? "diligent_ball" : "synthetic");
}
BENCHMARK(BM_StreamingRead)
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->ArgNames({"threads", "cold"})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

void BM_ResidualStage(benchmark::State& state) {
  Fixture& f = Get();
  LinearFitOptions o;
  o.threads = static_cast<int>(state.range(0));
  core::Material m = NewMaterial(ModelKind::kPhongSrf, f.inputs);
  const bool cold = state.range(1) != 0;
  for (auto _ : state) {
    if (cold) {
      state.PauseTiming();
      EvictCaches();
      state.ResumeTiming();
    }
    const LinearFitSummary s = FitLinear(f.inputs, f.lights, &f.lobe, o, &m);
    benchmark::DoNotOptimize(s.pixels);
  }
  state.SetItemsProcessed(state.iterations() * PixelSamples(f));
  state.SetLabel(f.real ? "diligent_ball" : "synthetic");
}
BENCHMARK(BM_ResidualStage)
    ->ArgsProduct({{1, 2}, {0, 1}})
    ->ArgNames({"threads", "cold"})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

void BM_Decode(benchmark::State& state) {
  Fixture& f = Get();
  if (!f.real) {
    state.SkipWithError("diligent_ball absent");
    return;
  }
  core::LoadStackOptions o;
  o.progress = false;
  o.threads = static_cast<int>(state.range(0));
  for (auto _ : state) {
    const core::ImageStack s = core::LoadStack(f.dataset, o);
    benchmark::DoNotOptimize(s.bytes());
  }
}
BENCHMARK(BM_Decode)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(2);

void BM_DecodeMaskRows(benchmark::State& state) {
  Fixture& f = Get();
  if (!f.real) {
    state.SkipWithError("diligent_ball absent");
    return;
  }
  core::LoadStackOptions o;
  o.progress = false;
  o.threads = static_cast<int>(state.range(0));
  core::MaskRows(f.mask, f.dataset.info.width, &o.row_begin, &o.row_end);
  for (auto _ : state) {
    const core::ImageStack s = core::LoadStack(f.dataset, o);
    benchmark::DoNotOptimize(s.bytes());
  }
  state.SetLabel("rows " + std::to_string(o.row_begin) + ".." + std::to_string(o.row_end));
}
BENCHMARK(BM_DecodeMaskRows)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(2);

void BM_LobeFit(benchmark::State& state) {
  Fixture& f = Get();
  for (auto _ : state) benchmark::DoNotOptimize(FitLobe(f.inputs, f.lights, LobeFitOptions{}).final_cost);
}
BENCHMARK(BM_LobeFit)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_FitEndToEnd(benchmark::State& state) {
  Fixture& f = Get();
  if (!f.real) {
    state.SkipWithError("diligent_ball absent");
    return;
  }
  FitOptions o;
  o.holdout = 8;
  for (auto _ : state) {
    core::LoadStackOptions lo;
    lo.progress = false;
    core::MaskRows(f.mask, f.dataset.info.width, &lo.row_begin, &lo.row_end);
    const core::ImageStack s = core::LoadStack(f.dataset, lo);
    const FitResult r = FitLoaded(f.dataset, s, f.mask, o);
    benchmark::DoNotOptimize(r.summary.fit.sse);
  }
}
BENCHMARK(BM_FitEndToEnd)->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(3);

// Issue 14's target: `photorig fit diligent_ball -o m.exr` (the default, --model auto) against
// `--model phong+srf`, as a user runs them (the photorig binary, start-up, decode, fit, the EXR and
// the report written; --no-html), alternately in one run so both see the same machine state.
// Counters: each command's seconds and their ratio (target <= 3).
int RunCommand(const std::vector<std::string>& args) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return -1;
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

void BM_DefaultOverPaper(benchmark::State& state) {
  const auto ball = DataDir() / "diligent_ball";
  if (!std::filesystem::exists(ball)) {
    state.SkipWithError("diligent_ball absent");
    return;
  }
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("photorig-bench-default-" + std::to_string(getpid()));
  std::filesystem::create_directories(dir);
  double seconds[2] = {0, 0};
  for (auto _ : state) {
    for (int m = 0; m < 2; ++m) {
      std::vector<std::string> args = {PHOTORIG_BINARY,          "fit",      ball.string(), "-o",
                                       (dir / "m.exr").string(), "--no-html"};
      if (m == 0) args.insert(args.end(), {"--model", "phong+srf"});
      const auto t = std::chrono::steady_clock::now();
      const int rc = RunCommand(args);
      seconds[m] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
      if (rc != 0) {
        state.SkipWithError("photorig fit failed");
        std::filesystem::remove_all(dir);
        return;
      }
    }
  }
  std::filesystem::remove_all(dir);
  const double n = double(state.iterations());
  state.counters["paper_s"] = seconds[0] / n;
  state.counters["auto_s"] = seconds[1] / n;
  state.counters["ratio"] = seconds[1] / std::max(1e-9, seconds[0]);
}
BENCHMARK(BM_DefaultOverPaper)->UseRealTime()->Unit(benchmark::kMillisecond)->Iterations(5);

}  // namespace
}  // namespace photorig::fit

BENCHMARK_MAIN();
