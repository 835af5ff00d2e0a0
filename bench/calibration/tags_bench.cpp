// AprilTag detection: time and corner error over quad_decimate × refine_edges, on
// AprilTag's official test images ($PHOTORIG_DATA/apriltag_official_test, skipped when
// absent; error against upstream's expected corners) and on a synthetic board view
// (error against the exact projection).
//   build-*/bench/bench_calibration_tags --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>

#include "calibration/board.h"
#include "calibration/tags.h"
#include "tests/calibration/synthetic.h"

namespace photorig::calibration {
namespace {

struct Golden {
  GreyImage image;
  std::vector<std::pair<int, std::array<Eigen::Vector2d, 4>>> expected;  // our pixel convention
};

std::filesystem::path DataRoot() {
  const char* env = std::getenv("PHOTORIG_DATA");
  return env ? std::filesystem::path(env) : std::filesystem::path("../shared/data");
}

const std::vector<Golden>& Official() {
  static const std::vector<Golden> g = [] {
    std::vector<Golden> out;
    const auto dir = DataRoot() / "apriltag_official_test";
    for (const char* stem : {"33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c", "34139872896_defdb2f8d9_c"}) {
      if (!std::filesystem::exists(dir / (std::string(stem) + ".jpg"))) continue;
      Golden x;
      x.image = ReadGrey((dir / (std::string(stem) + ".jpg")).string());
      std::ifstream in(dir / (std::string(stem) + ".txt"));
      std::string line;
      while (std::getline(in, line)) {
        int id;
        double v[8];
        if (std::sscanf(line.c_str(), "%d, (%lf %lf), (%lf %lf), (%lf %lf), (%lf %lf)", &id, &v[0], &v[1], &v[2], &v[3],
                        &v[4], &v[5], &v[6], &v[7]) != 9)
          continue;
        std::array<Eigen::Vector2d, 4> c;
        for (int k = 0; k < 4; ++k) c[k] = {v[2 * k] - kAprilTagPixelOffset, v[2 * k + 1] - kAprilTagPixelOffset};
        x.expected.push_back({id, c});
      }
      out.push_back(std::move(x));
    }
    return out;
  }();
  return g;
}

const Golden& Synthetic() {
  static const Golden g = [] {
    GridBoardOptions bo;
    bo.rows = 7;
    bo.cols = 9;
    bo.tag_size_mm = 8;
    bo.spacing_mm = 2.5;
    const TagBoard board = MakeGridBoard(bo);
    core::CameraGeometry cam;
    cam.intrinsics.width = 640;
    cam.intrinsics.height = 480;
    cam.intrinsics.fx = cam.intrinsics.fy = 1000;
    cam.intrinsics.cx = 319.5;
    cam.intrinsics.cy = 239.5;
    cam.cam_from_sample = testing::LookAt({6, -10, 250}, {0, 0, 0}, {0, 1, 0});
    Golden x;
    x.image = testing::RenderBoardView(board, cam, 3, 0.01, 7);
    for (const auto& t : board.tags) {
      std::array<Eigen::Vector2d, 4> c;
      const auto corners = *board.Corners(t.id);
      for (int k = 0; k < 4; ++k) c[k] = cam.intrinsics.Project(cam.cam_from_sample * corners[k]);
      x.expected.push_back({t.id, c});
    }
    return x;
  }();
  return g;
}

void Run(benchmark::State& state, const std::vector<const Golden*>& set) {
  if (set.empty()) {
    state.SkipWithError("data absent");
    return;
  }
  TagDetectorOptions o;
  o.quad_decimate = state.range(0) / 10.0;
  o.refine_edges = state.range(1) != 0;
  const TagDetector detector(o);
  for (auto _ : state)
    for (const Golden* g : set) benchmark::DoNotOptimize(detector.Detect(g->image.view()));
  int expected = 0, found = 0, within01 = 0, corners = 0;
  double se = 0, worst = 0;
  for (const Golden* g : set) {
    const auto dets = detector.Detect(g->image.view());
    for (const auto& [id, c] : g->expected) {
      ++expected;
      double best = 1e9;
      const TagDetection* hit = nullptr;
      for (const auto& d : dets) {
        if (d.id != id) continue;
        double m = 0;
        for (int k = 0; k < 4; ++k) m = std::max(m, (d.corners[k] - c[k]).norm());
        if (m < best) best = m, hit = &d;
      }
      if (!hit || best > 5) continue;
      ++found;
      for (int k = 0; k < 4; ++k) {
        const double e = (hit->corners[k] - c[k]).norm();
        se += e * e, worst = std::max(worst, e), within01 += e <= 0.1, ++corners;
      }
    }
  }
  state.counters["found"] = found;
  state.counters["expected"] = expected;
  state.counters["rms_px"] = corners ? std::sqrt(se / corners) : 0;
  state.counters["worst_px"] = worst;
  state.counters["within_0.1px"] = within01;
}

void BM_Official(benchmark::State& state) {
  std::vector<const Golden*> set;
  for (const auto& g : Official()) set.push_back(&g);
  Run(state, set);
}
void BM_Synthetic(benchmark::State& state) { Run(state, {&Synthetic()}); }

void Args(benchmark::internal::Benchmark* b) {
  for (int d : {10, 15, 20, 30, 40})
    for (int r : {0, 1}) b->Args({d, r});
  b->ArgNames({"decimate_x10", "refine"})->Unit(benchmark::kMillisecond);
}
BENCHMARK(BM_Official)->Apply(Args);
BENCHMARK(BM_Synthetic)->Apply(Args);

}  // namespace
}  // namespace photorig::calibration

BENCHMARK_MAIN();
