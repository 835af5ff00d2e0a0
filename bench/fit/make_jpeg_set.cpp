// make_jpeg_set OUT_DIR [--width W] [--height H] [--lights K] [--quality Q] [--threads T]
//
// Writes a synthetic RTI set like a real camera capture, for the streaming-fit benchmark
// (bench/fit/big_jpeg.sh; docs/benchmarks.md "Fit"): K 8-bit sRGB JPEGs of W × H (default
// 41 × 4608 × 2592, quality 92) of a flat textured sample under directional lights, and
// OUT_DIR/set.lp. The sample: a Blinn-Phong lobe whose albedo varies over the frame (smooth
// patterns plus fine grain), a per-pixel s·H residual, and sensor noise (σ = 1% of full scale)
// so that the files have the size and decoding cost of real photographs (~3-5 MB each).
// Images are written row by row: memory stays small at any size.
#include <OpenImageIO/imageio.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace {

namespace OIIO = OIIO_NAMESPACE;

struct Args {
  std::filesystem::path out;
  int width = 4608, height = 2592, lights = 41, quality = 92, threads = 0;
};

uint32_t Hash(uint32_t x) {
  x ^= x >> 16, x *= 0x7feb352dU, x ^= x >> 15, x *= 0x846ca68bU, x ^= x >> 16;
  return x;
}
float Uniform(uint32_t h) { return (h >> 8) * (1.0f / 16777216.0f); }

float LinearToSrgb(float v) {
  v = std::clamp(v, 0.0f, 1.0f);
  return v <= 0.0031308f ? v * 12.92f : 1.055f * std::pow(v, 1.0f / 2.4f) - 0.055f;
}

void Write(const Args& a, int k, double lx, double ly, double lz) {
  const float hx0 = float(lx), hy0 = float(ly), hz0 = float(lz + 1.0);
  const float hn = std::sqrt(hx0 * hx0 + hy0 * hy0 + hz0 * hz0);
  const float h[3] = {hx0 / hn, hy0 / hn, hz0 / hn};
  const float nl = std::max(0.0f, float(lz));
  const float spec = std::pow(std::max(0.0f, h[2]), 60.0f);
  char name[32];
  std::snprintf(name, sizeof name, "light_%02d.jpg", k);
  const std::string path = (a.out / name).string();
  OIIO::ImageSpec spec_out(a.width, a.height, 3, OIIO::TypeDesc::UINT8);
  spec_out.attribute("CompressionQuality", a.quality);
  auto out = OIIO::ImageOutput::create(path);
  if (!out || !out->open(path, spec_out)) {
    std::fprintf(stderr, "cannot write %s\n", path.c_str());
    std::exit(1);
  }
  std::vector<uint8_t> row(std::size_t(a.width) * 3);
  for (int y = 0; y < a.height; ++y) {
    for (int x = 0; x < a.width; ++x) {
      const float u = float(x) / a.width, v = float(y) / a.height;
      // Albedo: large patches, stripes and grain; s: a slow pattern per channel.
      const float patch = 0.5f + 0.3f * std::sin(9.0f * u + 2.0f * std::sin(7.0f * v)) * std::cos(6.0f * v);
      const float grain = Uniform(Hash(uint32_t(x) * 73856093u ^ uint32_t(y) * 19349663u)) - 0.5f;
      const float stripe = 0.08f * std::sin(0.35f * float(x + 2 * y));
      const float s = 0.05f * std::sin(5.0f * u) * std::cos(4.0f * v);
      for (int c = 0; c < 3; ++c) {
        const float kd = std::clamp((0.35f + 0.1f * c) * (patch + stripe + 0.15f * grain), 0.0f, 1.0f);
        float val = kd * nl + 0.25f * spec + s * (h[c] - 0.3f) * nl;
        const uint32_t r = Hash(uint32_t(k) * 2654435761u ^ Hash(uint32_t(y * a.width + x) * 3u + uint32_t(c)));
        val += 0.01f * (Uniform(r) + Uniform(Hash(r)) - 1.0f) * 2.45f;  // ~N(0, 0.01²)
        row[3 * std::size_t(x) + c] = uint8_t(std::lround(255.0f * LinearToSrgb(val)));
      }
    }
    out->write_scanline(y, 0, OIIO::TypeDesc::UINT8, row.data());
  }
  out->close();
}

}  // namespace

int main(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string s = argv[i];
    auto next = [&]() { return i + 1 < argc ? std::atoi(argv[++i]) : 0; };
    if (s == "--width")
      a.width = next();
    else if (s == "--height")
      a.height = next();
    else if (s == "--lights")
      a.lights = next();
    else if (s == "--quality")
      a.quality = next();
    else if (s == "--threads")
      a.threads = next();
    else if (a.out.empty() && s[0] != '-')
      a.out = s;
    else {
      std::fprintf(stderr,
                   "usage: make_jpeg_set OUT_DIR [--width W] [--height H] [--lights K] [--quality Q] [--threads T]\n");
      return 2;
    }
  }
  if (a.out.empty() || a.width < 8 || a.height < 8 || a.lights < 3) {
    std::fprintf(stderr, "usage: make_jpeg_set OUT_DIR [--width W] [--height H] [--lights K] [--quality Q]\n");
    return 2;
  }
  std::filesystem::create_directories(a.out);
  // Lights on a spiral from 20° to 85° elevation (golden-angle azimuths).
  std::vector<std::array<double, 3>> dirs;
  std::ostringstream lp;
  lp << a.lights << "\n" << std::setprecision(9);
  for (int k = 0; k < a.lights; ++k) {
    const double t = double(k) / (a.lights - 1);
    const double el = (20.0 + t * 65.0) * M_PI / 180.0, az = k * 2.399963;
    dirs.push_back({std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el)});
    char name[32];
    std::snprintf(name, sizeof name, "light_%02d.jpg", k);
    lp << name << " " << dirs[k][0] << " " << dirs[k][1] << " " << dirs[k][2] << "\n";
  }
  const int threads = a.threads > 0 ? a.threads : std::max(1u, std::thread::hardware_concurrency());
  std::atomic<int> next{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t)
    pool.emplace_back([&] {
      for (int k; (k = next.fetch_add(1)) < a.lights;) Write(a, k, dirs[k][0], dirs[k][1], dirs[k][2]);
    });
  for (auto& t : pool) t.join();
  std::ofstream(a.out / "set.lp") << lp.str();
  std::printf("wrote %d JPEGs of %dx%d (quality %d) and set.lp to %s\n", a.lights, a.width, a.height, a.quality,
              a.out.string().c_str());
  return 0;
}
