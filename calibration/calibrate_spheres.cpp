#include "calibration/calibrate_spheres.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <numeric>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "calibration/report.h"
#include "core/dataset.h"
#include "core/error.h"
#include "core/exif.h"
#include "core/fs.h"
#include "core/image_io.h"
#include "core/image_stream.h"
#include "core/json_util.h"
#include "core/parallel.h"
#include "core/relight_files.h"

namespace photorig::calibration {
namespace fs = std::filesystem;
namespace {

std::string Lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

std::string Fmt(double v, int precision = 3) {
  std::ostringstream s;
  s << std::setprecision(precision) << v;
  return s.str();
}

std::string CircleText(const SphereCircle& c) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(2) << "(" << c.centre_px.x() << ", " << c.centre_px.y() << ") r " << c.radius_px
    << " px";
  return s.str();
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

float Lum(const float* rgb) { return 0.2126f * rgb[0] + 0.7152f * rgb[1] + 0.0722f * rgb[2]; }

// The box of a sphere's crop: its circle and a ring of 25% of the radius (the outline search
// reaches 15% out), clamped to the frame.
struct Box {
  int x0 = 0, y0 = 0, w = 0, h = 0;
};
Box CropBox(const SphereCircle& c, int width, int height) {
  const double reach = c.radius_px * 1.25 + 4;
  Box b;
  b.x0 = std::max(0, static_cast<int>(std::floor(c.centre_px.x() - reach)));
  b.y0 = std::max(0, static_cast<int>(std::floor(c.centre_px.y() - reach)));
  const int x1 = std::min(width - 1, static_cast<int>(std::ceil(c.centre_px.x() + reach)));
  const int y1 = std::min(height - 1, static_cast<int>(std::ceil(c.centre_px.y() + reach)));
  b.w = x1 - b.x0 + 1;
  b.h = y1 - b.y0 + 1;
  return b;
}

double Bilinear(const cv::Mat& m, double x, double y, bool* ok) {
  const int ix = static_cast<int>(std::floor(x)), iy = static_cast<int>(std::floor(y));
  if (ix < 0 || iy < 0 || ix + 1 >= m.cols || iy + 1 >= m.rows) {
    *ok = false;
    return 0;
  }
  const double fx = x - ix, fy = y - iy;
  return (1 - fy) * ((1 - fx) * m.at<float>(iy, ix) + fx * m.at<float>(iy, ix + 1)) +
         fy * ((1 - fx) * m.at<float>(iy + 1, ix) + fx * m.at<float>(iy + 1, ix + 1));
}

struct OutlineFit {
  std::optional<SphereCircle> circle;
  double rms_px = 0;
  int points = 0;
};

// The sphere's outline near `guess` in `lum` (crop coordinates): along 360 rays the strongest
// radial step of the dominant polarity from −`search` to +`search_out` (default `search`) of the
// radius, sub-pixel by a parabola,
// then a circle fitted with outliers (a highlight or shadow at the rim) dropped by a MAD rule.
OutlineFit RefineOutline(const cv::Mat& lum, const SphereCircle& guess, double search, double search_out = -1) {
  if (search_out < 0) search_out = search;
  cv::Mat blurred;
  cv::GaussianBlur(lum, blurred, cv::Size(0, 0), 1.0);
  const int rays = 360;
  const double step = 0.25;
  struct RayEdge {
    double pos_r = -1, pos_g = 0, neg_r = -1, neg_g = 0;
  };
  std::vector<RayEdge> edges(rays);
  for (int k = 0; k < rays; ++k) {
    const double a = 2 * M_PI * k / rays;
    const Eigen::Vector2d dir(std::cos(a), std::sin(a));
    std::vector<double> g;
    const double r_begin = guess.radius_px * (1 - search);
    bool ok = true;
    for (double r = r_begin; r <= guess.radius_px * (1 + search_out) && ok; r += step) {
      const Eigen::Vector2d pa = guess.centre_px + (r - 0.5) * dir, pb = guess.centre_px + (r + 0.5) * dir;
      const double va = Bilinear(blurred, pa.x(), pa.y(), &ok);
      const double vb = Bilinear(blurred, pb.x(), pb.y(), &ok);
      if (ok) g.push_back(vb - va);
    }
    if (g.size() < 5) continue;
    auto peak = [&](int sign, double* r_out, double* g_out) {
      std::size_t best = 0;
      for (std::size_t i = 1; i < g.size(); ++i)
        if (sign * g[i] > sign * g[best]) best = i;
      if (best == 0 || best + 1 >= g.size() || !(sign * g[best] > 0)) return;
      const double y0 = sign * g[best - 1], y1 = sign * g[best], y2 = sign * g[best + 1];
      const double den = y0 - 2 * y1 + y2;
      const double off = den < 0 ? std::clamp(0.5 * (y0 - y2) / den, -0.5, 0.5) : 0.0;
      *r_out = r_begin + (best + off) * step;
      *g_out = y1;
    };
    peak(+1, &edges[k].pos_r, &edges[k].pos_g);
    peak(-1, &edges[k].neg_r, &edges[k].neg_g);
  }
  // The polarity: the sphere darker than its surround (a step up outward) or brighter.
  std::vector<double> pos_g, neg_g;
  for (const auto& e : edges) pos_g.push_back(e.pos_g), neg_g.push_back(e.neg_g);
  const bool up = Median(pos_g) >= Median(neg_g);
  std::vector<Eigen::Vector2d> pts;
  for (int k = 0; k < rays; ++k) {
    const double r = up ? edges[k].pos_r : edges[k].neg_r;
    if (r <= 0) continue;
    const double a = 2 * M_PI * k / rays;
    pts.push_back(guess.centre_px + r * Eigen::Vector2d(std::cos(a), std::sin(a)));
  }
  OutlineFit out;
  auto fit = FitCircleToPoints(pts);
  for (int pass = 0; fit && pass < 6; ++pass) {
    std::vector<double> res;
    for (const auto& p : pts) res.push_back(std::abs((p - fit->centre_px).norm() - fit->radius_px));
    const double limit = std::max(0.3, 3.0 * 1.4826 * Median(res));
    std::vector<Eigen::Vector2d> kept;
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (res[i] <= limit) kept.push_back(pts[i]);
    if (kept.size() < 20) return out;
    const bool changed = kept.size() != pts.size();
    pts = kept;
    fit = FitCircleToPoints(pts);
    if (!changed) break;
  }
  if (!fit) return out;
  double se = 0;
  for (const auto& p : pts) se += std::pow((p - fit->centre_px).norm() - fit->radius_px, 2);
  out.circle = fit;
  out.points = static_cast<int>(pts.size());
  out.rms_px = std::sqrt(se / std::max<std::size_t>(1, pts.size()));
  return out;
}

// How much a candidate circle behaves like a mirror sphere over the reduced frames: the
// fraction of frames whose brightest spot inside it is compact (a glint, not shading), times
// (0.5 + the glints' mean distance from the centre / radius) × (1 − the distance of the glints'
// mean from the centre / radius): a dome's glints spread over the whole sphere, around its
// centre and out to its rim for low LEDs, where a larger circle around the sphere (the platform
// it sits on, or a chance circle through it) holds them in its middle or off its centre.
double MirrorScore(const std::vector<std::vector<float>>& small, int w, int h, const SphereCircle& c) {
  const double r = c.radius_px * 0.92;
  std::vector<int> idx;
  for (int y = std::max(0, int(c.centre_px.y() - r)); y <= std::min(h - 1, int(c.centre_px.y() + r)); ++y)
    for (int x = std::max(0, int(c.centre_px.x() - r)); x <= std::min(w - 1, int(c.centre_px.x() + r)); ++x)
      if (std::pow(x - c.centre_px.x(), 2) + std::pow(y - c.centre_px.y(), 2) <= r * r) idx.push_back(y * w + x);
  if (idx.size() < 20) return 0;
  int glints = 0;
  double rim = 0;
  Eigen::Vector2d mean_glint = Eigen::Vector2d::Zero();
  std::vector<float> v(idx.size());
  for (const auto& im : small) {
    float peak = 0;
    std::size_t at = 0;
    for (std::size_t i = 0; i < idx.size(); ++i) {
      v[i] = im[idx[i]];
      if (v[i] > peak) peak = v[i], at = i;
    }
    std::vector<float> s = v;
    std::nth_element(s.begin(), s.begin() + s.size() / 2, s.end());
    const float med = s[s.size() / 2];
    if (peak - med < 0.08f) continue;
    const float t = med + 0.5f * (peak - med);
    std::size_t above = 0;
    for (float x : v) above += x > t;
    if (above <= std::max<std::size_t>(6, idx.size() / 50)) {
      ++glints;
      const int px = idx[at] % w, py = idx[at] / w;
      rim += std::hypot(px - c.centre_px.x(), py - c.centre_px.y()) / c.radius_px;
      mean_glint += Eigen::Vector2d(px, py);
    }
  }
  if (glints == 0) return 0;
  mean_glint /= glints;
  const double off_centre = std::min(1.0, (mean_glint - c.centre_px).norm() / c.radius_px);
  return double(glints) / small.size() * (0.5 + rim / glints) * (1 - off_centre);
}

// Whether a sphere's disc (+2 %, +2 px) lies inside the frame.
bool InFrame(const SphereCircle& g, int width, int height) {
  const double m = g.radius_px * 1.02 + 2;
  return g.centre_px.x() - m >= 0 && g.centre_px.y() - m >= 0 && g.centre_px.x() + m <= width - 1 &&
         g.centre_px.y() + m <= height - 1;
}

[[noreturn]] void ThrowAtEdge(const fs::path& file, const SphereCircle& g, int width, int height) {
  core::ThrowInput(file, 0,
                   "the sphere at " + CircleText(g) + " reaches past the frame's edge (" + std::to_string(width) + "x" +
                       std::to_string(height) +
                       "); expected every sphere wholly in view, with a margin: move it inward and capture again");
}

// Elevation of an image-aligned direction, degrees.
double ElevationDeg(const Eigen::Vector3d& d) {
  return std::asin(std::clamp(d.normalized().z(), -1.0, 1.0)) * 180 / M_PI;
}

}  // namespace

bool CalibrateSpheresOptions::IsValid(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (max_spheres < 1 || max_spheres > 16) return fail("max_spheres: must be in [1, 16]");
  for (const auto& c : spheres)
    if (!(c.radius_px > 0) || !c.centre_px.allFinite()) return fail("spheres: each circle needs a radius > 0");
  if (!(sphere_diameter_mm >= 0)) return fail("sphere_diameter_mm: must be >= 0");
  if (!(focal_mm >= 0) || !(sensor_width_mm >= 0)) return fail("focal_mm, sensor_width_mm: must be >= 0");
  if (search_max_side_px < 64 || search_max_side_px > 8192) return fail("search_max_side_px: must be in [64, 8192]");
  if (!(min_confidence >= 0 && min_confidence <= 1)) return fail("min_confidence: must be in [0, 1]");
  if (!(doubled_uniqueness >= 0 && doubled_uniqueness < 1)) return fail("doubled_uniqueness: must be in [0, 1)");
  if (!(highlight_inner_fraction > 0 && highlight_inner_fraction <= 1))
    return fail("highlight_inner_fraction: must be in (0, 1]");
  if (!(clipped_margin_px >= 0)) return fail("clipped_margin_px: must be >= 0");
  if (!(ring_tolerance_deg > 0)) return fail("ring_tolerance_deg: must be > 0");
  if (!(highlight_sigma_px > 0)) return fail("highlight_sigma_px: must be > 0");
  if (!(mask_sphere_margin >= 0 && mask_sphere_margin <= 1)) return fail("mask_sphere_margin: must be in [0, 1]");
  if (!(mask_dark_fraction >= 0 && mask_dark_fraction < 1)) return fail("mask_dark_fraction: must be in [0, 1)");
  if (!(mask_min_variation >= 0 && mask_min_variation < 1)) return fail("mask_min_variation: must be in [0, 1)");
  return highlight.IsValid(why) && sphere_refine.IsValid(why) && light_model.IsValid(why);
}

std::string CalibrateSpheresSummary::BriefReport() const {
  std::ostringstream s;
  s << (usable ? "calibrated" : "calibration failed: " + message) << "; " << images.size() << " frames " << width << "x"
    << height << "; " << spheres.size() << " sphere(s)";
  for (std::size_t i = 0; i < spheres.size(); ++i)
    s << "; sphere " << i << " " << CircleText(spheres[i].circle) << (spheres[i].given ? " (given)" : "");
  s << "; " << calibration.leds.size() << " lights calibrated, " << flags.size()
    << " flag(s); lights: " << light_model.reason;
  if (!calibration_file.empty()) s << "; wrote " << calibration_file.string();
  return s.str();
}

std::vector<fs::path> ListFolderFrames(const fs::path& folder, int* width, int* height) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) core::ThrowInput(folder, 0, "not a folder; expected a folder of photographs");
  std::vector<fs::path> frames;
  for (const auto& e : fs::directory_iterator(folder, ec)) {
    if (!e.is_regular_file()) continue;
    const std::string ext = Lower(e.path().extension().string());
    if (ext != ".jpg" && ext != ".jpeg" && ext != ".png" && ext != ".tif" && ext != ".tiff") continue;
    const std::string stem = Lower(e.path().stem().string());
    if (stem.rfind("sphere_", 0) == 0 || stem.find("mask") != std::string::npos) continue;  // ReLight's crops, masks
    frames.push_back(e.path());
  }
  std::sort(frames.begin(), frames.end());
  if (frames.size() < 2)
    core::ThrowInput(folder, 0,
                     "found " + std::to_string(frames.size()) +
                         " image(s); expected a folder of at least two photographs (.jpg, .png, .tif), one per light");
  const core::ImageInfo first = core::ReadImageInfo(frames[0]);
  for (std::size_t i = 1; i < frames.size(); ++i) {
    const core::ImageInfo info = core::ReadImageInfo(frames[i]);
    if (info.width != first.width || info.height != first.height)
      core::ThrowInput(frames[i], 0,
                       "frame is " + std::to_string(info.width) + "x" + std::to_string(info.height) + " but " +
                           frames[0].filename().string() + " is " + std::to_string(first.width) + "x" +
                           std::to_string(first.height) + "; every frame of the folder must have one size");
  }
  if (width) *width = first.width;
  if (height) *height = first.height;
  return frames;
}

namespace {

// One run of CalibrateSpheres: the state its stages share (the frames, the reduced images, the
// spheres' crops, the camera, the rays and lights, the mask), one member function a stage, in
// the order Run() calls them.
struct SpheresRun {
  const fs::path& folder;
  const CalibrateSpheresOptions& o;
  CalibrateSpheresSummary s;
  HighlightOptions ho;
  std::vector<fs::path> frames;
  int n = 0, width = 0, height = 0, threads = 1;
  core::ReadOptions read;
  // Wall time per stage, for the notes (docs/benchmarks.md).
  std::chrono::steady_clock::time_point clock_start = std::chrono::steady_clock::now();
  std::string timing;
  // The reduced frames (luminance) and their mean, maximum and minimum.
  int factor = 1, rw = 0, rh = 0;
  std::vector<std::vector<float>> small;
  cv::Mat mean_small, max_small, min_small;
  // The spheres: their circles, then their crop boxes and every frame's crops of them.
  std::vector<SphereCircle> guesses;
  int ns = 0;
  std::vector<Box> boxes;
  std::vector<std::vector<core::Image>> crops;  // [frame][sphere]
  std::vector<int> outline_rays;                // per sphere: rays its refined outline was found on (searched)
  // The camera (when the geometry allows) and the spheres' centres in it.
  bool geometry = false, ortho_rays = false, metric = false;
  core::CameraIntrinsics intr;
  core::CameraGeometry camera;
  double radius_mm = 1.0;
  std::vector<Eigen::Vector3d> centres;
  // The lights: every frame's rays, and what they resolve to.
  struct Resolved {
    bool ok = false;
    Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
    std::optional<Eigen::Vector3d> position;
    std::optional<double> sigma;
    double confidence = 0, residual_deg = 0;
    std::string source;
  };
  std::vector<std::vector<LightRay>> rays;
  bool near = false;
  std::vector<Resolved> res;
  nlohmann::json led_errors;
  ReportData report;
  core::Image mask;
  fs::path out_dir;

  SpheresRun(const fs::path& folder_in, const CalibrateSpheresOptions& options) : folder(folder_in), o(options) {}
  CalibrateSpheresSummary Run();

  void stage(const char* name) {
    const auto now = std::chrono::steady_clock::now();
    timing += (timing.empty() ? "" : ", ") + std::string(name) + " " +
              Fmt(std::chrono::duration<double>(now - clock_start).count(), 3) + " s";
    clock_start = now;
  }
  void flag(int k, int si, const std::string& kind, const std::string& detail) {
    s.flags.push_back({k, s.images[k], si, kind, detail});
  }
  void DecodeReduced();
  void FindSpheres();
  void DropGlintlessReduced();
  void RefineReducedOutlines();
  void ReadCrops();
  void OutlinesAndHighlights();
  void GlassLimb(int si, const cv::Mat& mean, const Box& b, SphereCircle* circle);
  void DropGlintless();
  void SetUpCamera();
  void FlagHighlights();
  void CollectRays();
  void ResolveLights();
  void FillMissing();
  bool AssembleCalibration();
  void SampleMask();
  void WriteOutputs();
  void WriteSpheresReport();
};

// --- reduced decode of every frame: the search, the mask ----------------------------------
void SpheresRun::DecodeReduced() {
  factor = 1;
  while (factor < 8 && std::max(width, height) / factor > o.search_max_side_px) factor *= 2;
  s.search_factor = factor;
  rw = (width + factor - 1) / factor, rh = (height + factor - 1) / factor;
  small.assign(n, {});
  // A JPEG is decoded reduced by libjpeg's DCT scaling to its luma channel only (no chroma IDCT,
  // upsampling or colour conversion: 94 against 118 ms a 12 MP frame, 1 CPU-s of 8 on 41
  // frames), the codes linearised; other files, and a JPEG OpenCV does not give at that size,
  // through core's reader (luminance of linear RGB).
  std::array<float, 256> srgb_lut;
  for (int v = 0; v < 256; ++v) srgb_lut[v] = core::SrgbToLinear(v / 255.0f);
  const int gray_mode = factor == 2   ? cv::IMREAD_REDUCED_GRAYSCALE_2
                        : factor == 4 ? cv::IMREAD_REDUCED_GRAYSCALE_4
                                      : cv::IMREAD_REDUCED_GRAYSCALE_8;
  core::ParallelFor(n, threads, [&](int k, int) {
    small[k].resize(std::size_t(rw) * rh);
    if (factor > 1 && core::IsJpegFile(frames[k])) {
      const cv::Mat g = cv::imread(frames[k].string(), gray_mode | cv::IMREAD_IGNORE_ORIENTATION);
      if (g.type() == CV_8UC1 && g.cols == rw && g.rows == rh && g.isContinuous()) {
        for (std::size_t i = 0; i < small[k].size(); ++i) small[k][i] = srgb_lut[g.data[i]];
        return;
      }
    }
    std::vector<float> rgb(std::size_t(rw) * rh * 3);
    core::ReadImageReduced(frames[k], read, width, height, factor, core::StackStorage::kFloat, 1.0f, nullptr,
                           rgb.data());
    for (std::size_t i = 0; i < small[k].size(); ++i) small[k][i] = Lum(&rgb[3 * i]);
  });
  mean_small = cv::Mat(rh, rw, CV_32F, cv::Scalar(0));
  max_small = cv::Mat(rh, rw, CV_32F, cv::Scalar(0));
  min_small = cv::Mat(rh, rw, CV_32F, cv::Scalar(1e9));
  for (const auto& im : small) {
    for (int i = 0; i < rw * rh; ++i) {
      mean_small.ptr<float>()[i] += im[i] / n;
      max_small.ptr<float>()[i] = std::max(max_small.ptr<float>()[i], im[i]);
      min_small.ptr<float>()[i] = std::min(min_small.ptr<float>()[i], im[i]);
    }
  }
}

// --- the spheres: given, or searched on the reduced mean --------------------------------------
void SpheresRun::FindSpheres() {
  if (!o.spheres.empty()) {
    guesses = o.spheres;
  } else {
    cv::Mat u8;
    double lo, hi;
    cv::minMaxLoc(mean_small, &lo, &hi);
    cv::Mat enc;
    // sRGB-like encoding so the dark sphere against a dark surround keeps its contrast.
    cv::pow(mean_small * (1.0 / std::max(1e-6, hi)), 1 / 2.2, enc);
    enc.convertTo(u8, CV_8U, 255.0);
    cv::GaussianBlur(u8, u8, cv::Size(0, 0), 1.5);
    const double short_side = std::min(rw, rh);
    const int rmin = std::max(6, static_cast<int>(short_side / 40));
    const int rmax = static_cast<int>(short_side / 2);
    std::vector<cv::Vec3f> circles;
    cv::HoughCircles(u8, circles, cv::HOUGH_GRADIENT, 1.0, 2.0 * rmin, 60, 18, rmin, rmax);
    if (circles.size() > 40) circles.resize(40);
    std::vector<std::pair<double, SphereCircle>> scored;
    for (const auto& c : circles) {
      const SphereCircle sc{{c[0], c[1]}, c[2]};
      const double score = MirrorScore(small, rw, rh, sc);
      if (score >= 0.3) scored.push_back({score, sc});
    }
    // Strongest first, no two overlapping.
    std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    std::optional<SphereCircle> at_edge;
    int noted = 0;
    for (const auto& [score, c] : scored) {
      const SphereCircle full{(c.centre_px + Eigen::Vector2d::Constant(0.5)) * factor - Eigen::Vector2d::Constant(0.5),
                              c.radius_px * factor};
      if (++noted <= 6) s.notes.push_back("candidate " + CircleText(full) + ": mirror score " + Fmt(score, 3));
      if (!InFrame(full, width, height)) {
        if (!at_edge) at_edge = full;
        continue;
      }
      bool overlaps = false;
      for (const auto& g : guesses)
        overlaps = overlaps || (g.centre_px - full.centre_px).norm() < g.radius_px + full.radius_px;
      if (overlaps) continue;
      // Back to full-resolution pixels: a reduced pixel j covers [j·f, (j+1)·f).
      guesses.push_back(full);
      if (static_cast<int>(guesses.size()) >= o.max_spheres) break;
    }
    if (guesses.empty() && at_edge) ThrowAtEdge(frames[0], *at_edge, width, height);
    if (guesses.empty())
      core::ThrowInput(folder, 0,
                       "no mirror sphere found (" + std::to_string(circles.size()) +
                           " circles tried on the frames' mean, none with a compact glint in most of the frames); "
                           "expected a chrome or black glass sphere in view, or give its circle with "
                           "--sphere CX,CY,R (pixels)");
    // Left to right, so that sphere indices are stable.
    std::sort(guesses.begin(), guesses.end(),
              [](const SphereCircle& a, const SphereCircle& b) { return a.centre_px.x() < b.centre_px.x(); });
  }
  for (const auto& g : guesses)
    if (!InFrame(g, width, height)) ThrowAtEdge(frames[0], g, width, height);
}

void SpheresRun::DropGlintlessReduced() {
  // A searched circle where few reduced frames show a clean glint (a glossy sample's sparkle)
  // is dropped here, before its crop of every frame is read at full size; the full-size test
  // below (a clean glint in half the frames) judges the rest.
  if (o.spheres.empty() && factor > 1) {
    for (int gi = static_cast<int>(guesses.size()) - 1; gi >= 0 && guesses.size() > 1; --gi) {
      const SphereCircle reduced{
          (guesses[gi].centre_px + Eigen::Vector2d::Constant(0.5)) / factor - Eigen::Vector2d::Constant(0.5),
          guesses[gi].radius_px / factor};
      const Box b = CropBox(reduced, rw, rh);
      const SphereCircle local{reduced.centre_px - Eigen::Vector2d(b.x0, b.y0), reduced.radius_px};
      std::vector<int> clean(n, 0);
      core::ParallelFor(n, threads, [&](int k, int) {
        core::Image crop(b.w, b.h, 1);
        for (int y = 0; y < b.h; ++y)
          for (int x = 0; x < b.w; ++x) crop.at(x, y) = small[k][std::size_t(b.y0 + y) * rw + b.x0 + x];
        const Highlight h = FindHighlight(crop, local, ho);
        clean[k] = h.found && h.confidence / std::max(1e-6, h.uniqueness) >= o.min_confidence;
      });
      const int good = std::accumulate(clean.begin(), clean.end(), 0);
      if (4 * good >= n) continue;
      s.notes.push_back("candidate " + CircleText(guesses[gi]) + " dropped: a clean glint in only " +
                        std::to_string(good) + " of " + std::to_string(n) + " reduced frames");
      guesses.erase(guesses.begin() + gi);
    }
  }
}

void SpheresRun::RefineReducedOutlines() {
  // The outline on the reduced mean, searched further out than in (−12 %, +40 %): on a black
  // glass sphere over a lit plane the gamma-encoded mean's strongest circle can be the inner
  // edge of the rim band that mirrors the plane (at ~0.72 R on the simulated glass folder,
  // `simulate --diy-glass`), while the linear mean's strongest step is the limb itself.
  if (o.spheres.empty()) {
    for (auto& g : guesses) {
      const SphereCircle reduced{
          (g.centre_px + Eigen::Vector2d::Constant(0.5)) / factor - Eigen::Vector2d::Constant(0.5),
          g.radius_px / factor};
      const OutlineFit fit = RefineOutline(mean_small, reduced, 0.12, 0.40);
      if (!fit.circle || fit.points < 180 || fit.circle->radius_px < 0.85 * reduced.radius_px ||
          fit.circle->radius_px > 1.45 * reduced.radius_px)
        continue;
      const SphereCircle full{
          (fit.circle->centre_px + Eigen::Vector2d::Constant(0.5)) * factor - Eigen::Vector2d::Constant(0.5),
          fit.circle->radius_px * factor};
      if (std::abs(full.radius_px - g.radius_px) > 0.05 * g.radius_px)
        s.notes.push_back("candidate " + CircleText(g) + ": its outline on the reduced mean is " + CircleText(full));
      g = full;
      if (!InFrame(g, width, height)) ThrowAtEdge(frames[0], g, width, height);
    }
  }
}

// --- full resolution: each sphere's crop of every frame, in one pass of row reads ----------------
void SpheresRun::ReadCrops() {
  ns = static_cast<int>(guesses.size());
  int row_min = height, row_max = 0;
  for (const auto& g : guesses) {
    boxes.push_back(CropBox(g, width, height));
    row_min = std::min(row_min, boxes.back().y0);
    row_max = std::max(row_max, boxes.back().y0 + boxes.back().h);
  }
  crops.clear();
  crops.resize(n);
  for (auto& c : crops) c.resize(ns);
  core::ParallelFor(n, threads, [&](int k, int) {
    auto reader = core::ImageRowReader::Open(frames[k], read, width, height, core::StackStorage::kFloat);
    for (int si = 0; si < ns; ++si) crops[k][si] = core::Image(boxes[si].w, boxes[si].h, 1);
    reader->Skip(row_min);
    const int band = 32;
    std::vector<float> rows(std::size_t(band) * width * 3);
    for (int y = row_min; y < row_max; y += band) {
      const int count = std::min(band, row_max - y);
      reader->Read(count, rows.data());
      for (int si = 0; si < ns; ++si) {
        const Box& b = boxes[si];
        for (int yy = std::max(y, b.y0); yy < std::min(y + count, b.y0 + b.h); ++yy) {
          const float* src = &rows[(std::size_t(yy - y) * width + b.x0) * 3];
          for (int x = 0; x < b.w; ++x) crops[k][si].at(x, yy - b.y0) = Lum(src + 3 * x);
        }
      }
    }
  });
}

// --- outlines (refined on the crops' mean) and highlights ---------------------------------------
void SpheresRun::OutlinesAndHighlights() {
  s.spheres.resize(ns);
  outline_rays.assign(ns, 360);
  for (int si = 0; si < ns; ++si) {
    FoundSphere& fsph = s.spheres[si];
    const Box& b = boxes[si];
    fsph.given = !o.spheres.empty();
    SphereCircle circle = guesses[si];
    if (!fsph.given) {
      cv::Mat mean(b.h, b.w, CV_32F, cv::Scalar(0));
      for (int k = 0; k < n; ++k)
        for (int i = 0; i < b.w * b.h; ++i) mean.ptr<float>()[i] += crops[k][si].data()[i] / n;
      SphereCircle local{circle.centre_px - Eigen::Vector2d(b.x0, b.y0), circle.radius_px};
      // Coarse (the reduced search is a few pixels off), then fine around the refined circle.
      OutlineFit fit = RefineOutline(mean, local, 0.12);
      if (fit.circle) fit = RefineOutline(mean, *fit.circle, 0.04);
      // A sphere cut by the frame's edge can pass the search as the smaller circle inscribed in
      // what is left of it; its outline is then missing on most rays (a whole sphere's is found
      // on 329–360 of 360 on the simulated folders and the marble set). Near the edge that is
      // the cut sphere: refused by name rather than calibrated from a wrong circle.
      const bool box_at_edge = b.x0 == 0 || b.y0 == 0 || b.x0 + b.w >= width || b.y0 + b.h >= height;
      if (box_at_edge && (!fit.circle || fit.points < 180))
        core::ThrowInput(frames[0], 0,
                         "the sphere near " + CircleText(circle) + " runs into the frame's edge (" +
                             std::to_string(width) + "x" + std::to_string(height) + "): its outline is found on " +
                             std::to_string(fit.circle ? fit.points : 0) +
                             " of 360 rays; expected every sphere wholly in view, with a margin: move it inward and "
                             "capture again");
      outline_rays[si] = fit.circle ? fit.points : 0;
      if (fit.circle && std::abs(fit.circle->radius_px - local.radius_px) < 0.15 * local.radius_px) {
        circle = {fit.circle->centre_px + Eigen::Vector2d(b.x0, b.y0), fit.circle->radius_px};
        fsph.outline_rms_px = fit.rms_px;
        fsph.outline_points = fit.points;
        s.notes.push_back("sphere " + std::to_string(si) + ": outline refined at full resolution to " +
                          CircleText(circle) + " (" + std::to_string(fit.points) + " of 360 rays, rms " +
                          Fmt(fit.rms_px) + " px)");
        GlassLimb(si, mean, b, &circle);
      } else {
        s.notes.push_back("sphere " + std::to_string(si) + ": outline not refined (no clean edge): the search's " +
                          CircleText(circle));
      }
    }
    fsph.circle = circle;
    fsph.highlights.resize(n);
    fsph.used.assign(n, false);
    fsph.directions.assign(n, Eigen::Vector3d::Zero());
    const SphereCircle local{circle.centre_px - Eigen::Vector2d(b.x0, b.y0), circle.radius_px};
    core::ParallelFor(n, threads, [&](int k, int) {
      Highlight h = FindHighlight(crops[k][si], local, ho);
      h.pixel += Eigen::Vector2d(b.x0, b.y0);
      fsph.highlights[k] = h;
    });
  }
}

// A black glass sphere's rim mirrors the plane ever more brightly toward the limb (Fresnel), so
// the plane's step there vanishes and, blurred, the steepest step lies inside the limb by a
// fraction of the blur's σ (simplertidome marble: 1.5 px at σ 3.6 px). When the rim model of a glass sphere explains
// the crops' mean better than a metal's (FitRimModel), its limb radius replaces the step's; the centre is the step's
// (the ramp is the same all around). A chrome sphere's step is its limb: kept.
void SpheresRun::GlassLimb(int si, const cv::Mat& mean, const Box& b, SphereCircle* circle) {
  if (!o.glass_limb) return;
  core::Image lum(b.w, b.h, 1);
  for (int y = 0; y < b.h; ++y)
    for (int x = 0; x < b.w; ++x) lum.at(x, y) = mean.at<float>(y, x);
  const SphereCircle local{circle->centre_px - Eigen::Vector2d(b.x0, b.y0), circle->radius_px};
  const RimFit rim = FitRimModel(lum, local);
  const std::string name = "sphere " + std::to_string(si) + ": ";
  if (!rim.ok) {
    s.notes.push_back(name + "rim model not fitted (" + rim.note + "): the outline's step is kept");
    return;
  }
  const std::string models = "rim rms " + Fmt(rim.glass_rms, 3) + " as black glass (limb r " +
                             Fmt(rim.glass_radius_px, 5) + " px, blur σ " + Fmt(rim.glass_sigma_px, 3) + " px), " +
                             Fmt(rim.metal_rms, 3) + " as metal (k " + Fmt(rim.metal_k, 2) + ", limb r " +
                             Fmt(rim.metal_radius_px, 5) + " px)";
  if (!rim.glass) {
    s.notes.push_back(name + models + ": a metal's rim, the outline's step is kept");
    return;
  }
  s.notes.push_back(name + models + ": a glass sphere's rim, radius " + Fmt(circle->radius_px, 5) + " -> " +
                    Fmt(rim.glass_radius_px, 5) + " px");
  circle->radius_px = rim.glass_radius_px;
}

void SpheresRun::DropGlintless() {
  // A searched circle whose outline is found on fewer than half of the rays is no sphere's (a
  // whole sphere's is found on 329–360 of 360 on the simulated folders and the marble set): on
  // uw_psm_chrome, a chrome sphere invisible against black but for its glint, the search's only
  // candidate was a 10 px circle around a glint and gave 7 wrong lights. Dropped, with a note;
  // none left is the error of no sphere found.
  if (o.spheres.empty()) {
    std::string dropped;
    for (int si = ns - 1; si >= 0; --si) {
      if (2 * outline_rays[si] >= 360) continue;
      const std::string what = "candidate " + CircleText(s.spheres[si].circle) + " (its outline found on " +
                               std::to_string(outline_rays[si]) + " of 360 rays)";
      s.notes.push_back(what + " dropped");
      dropped += (dropped.empty() ? "" : "; ") + what;
      s.spheres.erase(s.spheres.begin() + si);
      boxes.erase(boxes.begin() + si);
      for (auto& c : crops) c.erase(c.begin() + si);
      outline_rays.erase(outline_rays.begin() + si);
      --ns;
    }
    if (ns == 0)
      core::ThrowInput(folder, 0,
                       "no mirror sphere found: no candidate circle has an outline on at least half of its rays (" +
                           dropped +
                           "); expected a chrome or black glass sphere standing out from its surround, or give its "
                           "circle with --sphere CX,CY,R (pixels)");
  }
  // A searched circle where most frames show no clean glint is not a mirror sphere (a glossy
  // sample's sparkle can pass the reduced search): dropped, with a note.
  if (o.spheres.empty()) {
    for (int si = ns - 1; si >= 0 && ns > 1; --si) {
      int good = 0;
      for (const auto& h : s.spheres[si].highlights)
        good += h.found && h.confidence / std::max(1e-6, h.uniqueness) >= o.min_confidence;
      if (2 * good >= n) continue;
      s.notes.push_back("candidate " + CircleText(s.spheres[si].circle) + " dropped: a clean glint in only " +
                        std::to_string(good) + " of " + std::to_string(n) + " frames");
      s.spheres.erase(s.spheres.begin() + si);
      boxes.erase(boxes.begin() + si);
      for (auto& c : crops) c.erase(c.begin() + si);
      outline_rays.erase(outline_rays.begin() + si);
      --ns;
    }
  }
}

// --- the camera, when the geometry allows ---------------------------------------------------------
void SpheresRun::SetUpCamera() {
  const std::optional<core::ExifFocal> exif = core::ReadExifFocal(frames[0]);
  if (o.focal_mm > 0 && o.sensor_width_mm > 0) {
    s.focal_px = o.focal_mm / o.sensor_width_mm * width;
    s.focal_source = "--focal-mm / --sensor-width-mm";
  } else if (exif) {
    core::ExifFocal e = *exif;
    if (o.focal_mm > 0) e.focal_mm = o.focal_mm;
    if (o.sensor_width_mm > 0 && e.focal_mm > 0) {
      s.focal_px = e.focal_mm / o.sensor_width_mm * width;
      s.focal_source = "EXIF focal length and --sensor-width-mm";
    } else {
      s.focal_px = e.FocalPixels(width);
      s.focal_source = "EXIF";
    }
  }
  if (s.focal_px > 0)
    s.notes.push_back("focal length " + Fmt(s.focal_px, 6) + " px (" + s.focal_source + ")");
  else
    s.notes.push_back("focal length unknown (no EXIF focal-plane resolution; give --focal-mm and --sensor-width-mm)");
  // Two or more spheres give rays in 3-D, in one of three frames: with the spheres' diameter and
  // a focal length, millimetres (perspective); with a focal length only, units of the sphere
  // radius (perspective: directions and the per-pixel light direction are exact, only the
  // scale is unknown); with no focal length, pixels of an orthographic view (ReLight's
  // assumption), the spheres resting on one plane. In each the light-model test decides:
  // directions, or LED positions — which give every pixel its own direction, between and
  // around the spheres.
  s.position_unit = ns < 2                                       ? ""
                    : s.focal_px > 0 && o.sphere_diameter_mm > 0 ? "mm"
                    : s.focal_px > 0                             ? "sphere radius"
                                                                 : "pixel";
  geometry = ns >= 2 && s.focal_px > 0;  // perspective rays
  ortho_rays = ns >= 2 && !geometry;     // orthographic rays, pixel units
  metric = s.position_unit == "mm";
  intr.width = width, intr.height = height;
  intr.fx = intr.fy = s.focal_px > 0 ? s.focal_px : 1;
  intr.cx = (width - 1) / 2.0, intr.cy = (height - 1) / 2.0;
  camera = core::CameraGeometry{intr, Eigen::Isometry3d::Identity()};
  radius_mm = metric ? o.sphere_diameter_mm / 2 : 1.0;
  if (geometry) {
    double depth = 0;
    for (const auto& sp : s.spheres) {
      centres.push_back(SphereCentreFromCircle(intr, sp.circle, radius_mm));
      depth += centres.back().z() / ns;
    }
    // The sample frame: image-aligned (x right, y up, z toward the camera), its origin where the
    // optical axis meets the plane the spheres rest on (their centres' mean depth + a radius).
    Eigen::Matrix3d r = Eigen::Vector3d(1, -1, -1).asDiagonal();
    camera.cam_from_sample.linear() = r;
    camera.cam_from_sample.translation() = Eigen::Vector3d(0, 0, depth + radius_mm);
    if (!metric)
      s.notes.push_back(
          "no --sphere-diameter-mm: the spheres' geometry in units of their radius (directions exact, scale "
          "unknown; no joint refinement of the centres)");
  } else if (ortho_rays) {
    // A pinhole so far away that its rays are parallel (10^7 px: 0.006° at 1000 px off the axis)
    // and one pixel of the sample plane is one unit: the fit's per-pixel L then comes from the
    // LED positions in pixels.
    const double far = 1e7;
    intr.fx = intr.fy = far;
    camera.intrinsics = intr;
    camera.cam_from_sample.linear() = Eigen::Vector3d(1, -1, -1).asDiagonal();
    camera.cam_from_sample.translation() = Eigen::Vector3d(0, 0, far);
    s.notes.push_back(
        "no focal length (EXIF or --focal-mm/--sensor-width-mm): rays from an orthographic view in pixel units, the "
        "spheres resting on one plane");
  }
}

// --- flags and directions per sphere --------------------------------------------------------------
void SpheresRun::FlagHighlights() {
  for (int si = 0; si < ns; ++si) {
    FoundSphere& sp = s.spheres[si];
    for (int k = 0; k < n; ++k) {
      const Highlight& h = sp.highlights[k];
      if (!h.found) {
        flag(k, si, "missing", "no highlight: " + h.note);
        continue;
      }
      const double confidence = h.confidence / std::max(1e-6, h.uniqueness);
      if (confidence < o.min_confidence) {
        flag(k, si, "missing",
             "highlight at (" + Fmt(h.pixel.x(), 6) + ", " + Fmt(h.pixel.y(), 6) + ") too weak (confidence " +
                 Fmt(confidence, 2) + " < " + Fmt(o.min_confidence, 2) + "): " + h.note);
        continue;
      }
      if (h.uniqueness < o.doubled_uniqueness) {
        flag(k, si, "doubled",
             "a second bright spot reaches " + Fmt(100 * (1 - h.uniqueness), 3) + "% of the highlight's contrast; " +
                 h.note);
        continue;
      }
      const double blob_r = std::sqrt(h.area_px / M_PI);
      if ((h.rim_fraction * sp.circle.radius_px + blob_r + o.clipped_margin_px) >=
          ho.inner_fraction * sp.circle.radius_px)
        flag(k, si, "clipped",
             "at " + Fmt(h.rim_fraction, 3) + " of the radius, its " + Fmt(2 * blob_r, 3) +
                 " px spot cut by the search boundary (" + Fmt(ho.inner_fraction, 3) +
                 " R): its centre is biased inward");
      std::optional<Eigen::Vector3d> d;
      if (geometry) {
        const auto refl = ReflectPerspective(intr, centres[si], radius_mm, h.pixel);
        if (refl) d = camera.cam_from_sample.linear().transpose() * refl->light_dir_in_cam;
      } else {
        d = ReflectOrthographic(sp.circle, h.pixel);
      }
      if (!d) {
        flag(k, si, "missing", "highlight outside the sphere's circle");
        continue;
      }
      sp.directions[k] = d->normalized();
      sp.used[k] = true;
    }
    // Off the expected ring: a DIY dome's LEDs lie on rings of equal elevation; a direction
    // whose elevation no other light shares is likely a wrong highlight.
    std::vector<double> elev(n, 0);
    for (int k = 0; k < n; ++k)
      if (sp.used[k]) elev[k] = ElevationDeg(sp.directions[k]);
    int used = 0;
    for (int k = 0; k < n; ++k) used += sp.used[k];
    // (With two or more spheres each sees the dome from its own place: no rings; the light-model
    // test and the triangulation's residual check the highlights there.)
    if (used >= 6 && ns == 1) {
      for (int k = 0; k < n; ++k) {
        if (!sp.used[k]) continue;
        double nearest = 1e9;
        for (int j = 0; j < n; ++j)
          if (j != k && sp.used[j]) nearest = std::min(nearest, std::abs(elev[j] - elev[k]));
        if (nearest > o.ring_tolerance_deg) {
          flag(k, si, "off-ring",
               "elevation " + Fmt(elev[k], 3) + "° is " + Fmt(nearest, 2) + "° from every other light's (tolerance " +
                   Fmt(o.ring_tolerance_deg, 2) + "°)");
          sp.used[k] = false;
        }
      }
    }
  }
}

// --- lights ----------------------------------------------------------------------------------
void SpheresRun::CollectRays() {
  rays.assign(n, {});
  if (geometry) {
    std::vector<SphereHighlightObservation> obs;
    for (int si = 0; si < ns; ++si)
      for (int k = 0; k < n; ++k)
        if (s.spheres[si].used[k]) {
          const Highlight& h = s.spheres[si].highlights[k];
          obs.push_back({k, si, h.pixel,
                         ReflectionAngleSigma(s.spheres[si].circle.radius_px, h.rim_fraction, o.highlight_sigma_px),
                         std::max(1e-3, h.confidence)});
        }
    if (o.refine_spheres && metric) {
      s.sphere_refine = RefineSphereCentres(camera, std::vector<double>(ns, radius_mm), obs, &centres, o.sphere_refine);
      s.notes.push_back(s.sphere_refine.BriefReport());
    }
    const Eigen::Isometry3d sample_from_cam = camera.cam_from_sample.inverse();
    for (const auto& ob : obs) {
      const auto refl = ReflectPerspective(intr, centres[ob.sphere], radius_mm, ob.pixel);
      if (!refl) continue;
      rays[ob.led].push_back({sample_from_cam * refl->point_in_cam, sample_from_cam.linear() * refl->light_dir_in_cam,
                              ob.sigma_rad, ob.weight});
      s.spheres[ob.sphere].directions[ob.led] = rays[ob.led].back().direction;
    }
    for (int si = 0; si < ns; ++si) s.spheres[si].centre_in_cam_mm = centres[si];
    s.light_model = ChooseLightModel(rays, o.light_model);
  } else if (ortho_rays) {
    // Each ray leaves the sphere's surface point under the highlight (the sphere of radius R px
    // resting on the plane z = 0, its centre at height R), toward its orthographic reflection.
    for (int si = 0; si < ns; ++si) {
      const SphereCircle& c = s.spheres[si].circle;
      const Eigen::Vector3d centre(c.centre_px.x() - intr.cx, -(c.centre_px.y() - intr.cy), c.radius_px);
      for (int k = 0; k < n; ++k) {
        if (!s.spheres[si].used[k]) continue;
        const Highlight& h = s.spheres[si].highlights[k];
        const Eigen::Vector2d q = (h.pixel - c.centre_px) / c.radius_px;
        const Eigen::Vector3d normal(q.x(), -q.y(), std::sqrt(std::max(0.0, 1 - q.squaredNorm())));
        rays[k].push_back({centre + c.radius_px * normal, s.spheres[si].directions[k],
                           ReflectionAngleSigma(c.radius_px, h.rim_fraction, o.highlight_sigma_px),
                           std::max(1e-3, h.confidence)});
      }
    }
    s.light_model = ChooseLightModel(rays, o.light_model);
  } else {
    for (int k = 0; k < n; ++k)
      if (s.spheres[0].used[k]) rays[k].push_back({Eigen::Vector3d::Zero(), s.spheres[0].directions[k], 1e-3, 1});
    s.light_model.model = core::LightModel::kDirectional;
    s.light_model.reason = "directional: one sphere (orthographic reflection, as ReLight)";
  }
  if (!metric && s.light_model.model == core::LightModel::kPoint)
    s.light_model.reason += "; LED positions in units of " + s.position_unit +
                            " (per-pixel light directions between the spheres; give --sphere-diameter-mm and a focal "
                            "length for millimetres)";
}

void SpheresRun::ResolveLights() {
  near = s.light_model.model == core::LightModel::kPoint;
  res.assign(n, {});
  std::vector<double> distances;
  for (int k = 0; k < n; ++k) {
    if (rays[k].empty()) continue;
    Resolved& r = res[k];
    r.ok = true;
    for (const auto& ray : rays[k]) r.confidence += ray.weight / rays[k].size();
    if (near && rays[k].size() >= 2) {
      const NearLightEstimate e = TriangulateRays(rays[k]);
      if (e.ok) {
        r.position = e.position_mm;
        r.sigma = e.sigma_mm;
        r.direction = e.position_mm.normalized();
        r.residual_deg = e.rms_angle_deg;
        r.source = "spheres";
        distances.push_back(e.position_mm.norm());
        continue;
      }
    }
    r.direction = MeanDirection(rays[k], &r.residual_deg);
    r.source = rays[k].size() > 1 ? "spheres" : "sphere";
  }
  if (near) {
    // An LED seen on one sphere only: along its ray, at the median distance of the others.
    const double dist = Median(distances);
    for (int k = 0; k < n; ++k) {
      if (!res[k].ok || res[k].position) continue;
      const LightRay& ray = rays[k][0];
      Eigen::Vector3d p = ray.origin_mm + ray.direction * dist;
      for (int it = 0; it < 5; ++it) p = ray.origin_mm + ray.direction * (dist - (p.norm() - dist));
      res[k].position = p;
      res[k].direction = p.normalized();
      res[k].source = "sphere";
      flag(
          k, -1, "one-sphere",
          "seen on one sphere only: placed along its ray at the other LEDs' median distance (" + Fmt(dist, 4) + " mm)");
    }
  }
}

void SpheresRun::FillMissing() {
  // Unresolved lights: interpolated from their neighbours in capture order, or left out.
  for (int k = 0; k < n; ++k) {
    if (res[k].ok) continue;
    if (!o.fill_missing) {
      flag(k, -1, "dropped",
           "no usable highlight on any sphere: left out of the calibration (give --fill-missing to "
           "interpolate it from its neighbours)");
      continue;
    }
    int prev = -1, next = -1;
    for (int d = 1; d < n && (prev < 0 || next < 0); ++d) {
      if (prev < 0 && res[(k - d + n) % n].ok && res[(k - d + n) % n].source != "interpolated") prev = (k - d + n) % n;
      if (next < 0 && res[(k + d) % n].ok && res[(k + d) % n].source != "interpolated") next = (k + d) % n;
    }
    if (prev < 0 || next < 0) {
      flag(k, -1, "dropped", "no usable highlight and no neighbours to interpolate from");
      continue;
    }
    Resolved& r = res[k];
    r.ok = true;
    r.source = "interpolated";
    r.confidence = 0;
    if (res[prev].position && res[next].position) {
      r.position = 0.5 * (*res[prev].position + *res[next].position);
      r.direction = r.position->normalized();
    } else {
      r.direction = (res[prev].direction + res[next].direction).normalized();
    }
    flag(k, -1, "filled",
         "interpolated from its neighbours " + s.images[prev] + " and " + s.images[next] + " (--fill-missing)");
  }
}

// The calibration from the resolved lights; false when there is none.
bool SpheresRun::AssembleCalibration() {
  core::Calibration& cal = s.calibration;
  if (geometry || (ortho_rays && near)) cal.camera = camera;
  cal.light_model = s.light_model.model;
  cal.light_model_reason = s.light_model.reason;
  led_errors = nlohmann::json::array();
  report.title = "photorig calibrate spheres";
  for (int k = 0; k < n; ++k) {
    if (!res[k].ok) continue;
    core::LedCalibration lc;
    lc.id = k;
    lc.direction_in_sample = res[k].direction;
    lc.position_in_sample_mm = res[k].position;
    lc.position_sigma_mm = res[k].sigma;
    lc.confidence = res[k].confidence;
    lc.source = res[k].source;
    cal.leds.push_back(lc);
    s.lights.push_back(k);
    led_errors.push_back(
        {{"id", k}, {"image", s.images[k]}, {"rays", rays[k].size()}, {"residual_deg", res[k].residual_deg}});
    report.leds.push_back({k, lc.direction_in_sample, res[k].residual_deg, lc.confidence, lc.source});
  }
  if (cal.leds.empty()) {
    s.message = "no light found on any sphere";
    return false;
  }
  return true;
}

// --- the sample mask ----------------------------------------------------------------------------
void SpheresRun::SampleMask() {
  mask = core::Image(width, height, 1);
  {
    std::vector<float> maxima;
    std::vector<uint8_t> in_sphere_small(std::size_t(rw) * rh, 0);
    for (int y = 0; y < rh; ++y)
      for (int x = 0; x < rw; ++x) {
        const Eigen::Vector2d p((x + 0.5) * factor - 0.5, (y + 0.5) * factor - 0.5);
        bool in = false;
        for (const auto& sp : s.spheres) in = in || (p - sp.circle.centre_px).norm() < sp.circle.radius_px * 1.3;
        in_sphere_small[y * rw + x] = in;
        if (!in) maxima.push_back(max_small.at<float>(y, x));
      }
    std::sort(maxima.begin(), maxima.end());
    const float p99 = maxima.empty() ? 1.0f : maxima[std::min(maxima.size() - 1, std::size_t(0.99 * maxima.size()))];
    cv::Mat fg(rh, rw, CV_8U, cv::Scalar(0));
    for (int i = 0; i < rw * rh; ++i) {
      const float mx = max_small.ptr<float>()[i], mn = min_small.ptr<float>()[i];
      const bool dark = mx < o.mask_dark_fraction * p99;
      const bool flat = mx <= 0 || (mx - mn) / mx < o.mask_min_variation;
      fg.ptr<uint8_t>()[i] = (!dark && !flat) ? 255 : 0;
    }
    // Speckle out, holes closed.
    const cv::Mat k3 = cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(3, 3));
    cv::morphologyEx(fg, fg, cv::MORPH_OPEN, k3);
    cv::morphologyEx(fg, fg, cv::MORPH_CLOSE, k3);
    // Full resolution: bilinear on the reduced mask, then the spheres' discs exactly.
    cv::Mat fgf, up;
    fg.convertTo(fgf, CV_32F, 1 / 255.0);
    cv::resize(fgf, up, cv::Size(width, height), 0, 0, cv::INTER_LINEAR);
    std::size_t on = 0;
    for (int y = 0; y < height; ++y) {
      const float* row = up.ptr<float>(y);
      for (int x = 0; x < width; ++x) {
        bool keep = row[x] >= 0.5f;
        for (const auto& sp : s.spheres)
          keep = keep && (Eigen::Vector2d(x, y) - sp.circle.centre_px).norm() >
                             sp.circle.radius_px * (1 + o.mask_sphere_margin) + 1;
        mask.at(x, y) = keep ? 1.0f : 0.0f;
        on += keep;
      }
    }
    s.mask_fraction = double(on) / (double(width) * height);
  }
}

// --- output -----------------------------------------------------------------------------------
void SpheresRun::WriteOutputs() {
  const fs::path out = o.output.empty() ? folder / "calibration.json" : o.output;
  out_dir = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  fs::create_directories(out_dir);
  core::Calibration& cal = s.calibration;
  if (o.write_mask && s.mask_fraction > 0) {
    s.mask_file = out_dir / "sample_mask.png";
    core::WriteOptions wo;
    wo.bits = 8;
    wo.encode = core::WriteOptions::Encode::kLinear;
    core::WriteImage(s.mask_file, mask.view(), wo);
    cal.sample_mask = s.mask_file.filename().string();
    s.notes.push_back("sample mask: " + Fmt(100 * s.mask_fraction, 3) + "% of the frame -> " +
                      s.mask_file.filename().string());
  }
  nlohmann::json spheres_json = nlohmann::json::array();
  for (int si = 0; si < ns; ++si) {
    const auto& sp = s.spheres[si];
    nlohmann::json j = {{"centre_px", {sp.circle.centre_px.x(), sp.circle.centre_px.y()}},
                        {"radius_px", sp.circle.radius_px},
                        {"given", sp.given},
                        {"outline_rms_px", sp.outline_rms_px},
                        {"outline_points", sp.outline_points}};
    if (sp.centre_in_cam_mm) j["centre_in_cam_mm"] = core::Vec3Json(*sp.centre_in_cam_mm);
    nlohmann::json hl = nlohmann::json::array();
    for (int k = 0; k < n; ++k) {
      const Highlight& h = sp.highlights[k];
      nlohmann::json e = {{"image", s.images[k]}, {"found", h.found}, {"used", static_cast<bool>(sp.used[k])}};
      if (h.found) {
        e["pixel"] = {h.pixel.x(), h.pixel.y()};
        e["confidence"] = h.confidence;
        if (sp.used[k]) e["direction"] = core::Vec3Json(sp.directions[k]);
      }
      hl.push_back(e);
    }
    j["highlights"] = hl;
    spheres_json.push_back(j);
  }
  nlohmann::json flags_json = nlohmann::json::array();
  for (const auto& f : s.flags)
    flags_json.push_back({{"image", f.file}, {"sphere", f.sphere}, {"kind", f.kind}, {"detail", f.detail}});
  cal.errors = {{"spheres", spheres_json},          {"flags", flags_json}, {"light_model", s.light_model.ToJson()},
                {"position_unit", s.position_unit}, {"leds", led_errors},  {"notes", s.notes}};
  // The frames, in LED order: what makes the folder a data set (core::OpenDataset).
  nlohmann::json doc = core::ToJson(cal);
  nlohmann::json images = nlohmann::json::array();
  for (int k : s.lights) {
    std::error_code ec;
    const fs::path rel = fs::relative(fs::absolute(frames[k]), fs::absolute(out_dir), ec);
    images.push_back(ec || rel.empty() ? frames[k].string() : rel.generic_string());
  }
  doc["images"] = images;
  core::WriteFileAtomic(out, doc.dump(2) + "\n");
  s.calibration_file = out;
  // .lp and ReLight's .dome: the directions in the image-aligned frame (= this sample frame).
  {
    std::vector<core::LpEntry> lp;
    core::RelightDome dome;
    dome.label = folder.filename().string();
    // ReLight's positions3d are millimetres: written only when the positions are.
    dome.configuration = near && metric ? "lights3d" : "directional";
    for (std::size_t i = 0; i < cal.leds.size(); ++i) {
      lp.push_back({images[i].get<std::string>(), cal.leds[i].direction_in_sample, 0});
      dome.directions.push_back(cal.leds[i].direction_in_sample);
      if (near && cal.leds[i].position_in_sample_mm) dome.positions_mm.push_back(*cal.leds[i].position_in_sample_mm);
    }
    if (near && metric && dome.positions_mm.size() == dome.directions.size()) {
      std::vector<double> d;
      for (const auto& p : dome.positions_mm) d.push_back(p.norm());
      dome.dome_diameter_mm = 2 * Median(d);
      dome.image_width_mm = width * camera.cam_from_sample.translation().z() / intr.fx;
    } else {
      dome.configuration = "directional";
      dome.positions_mm.clear();
    }
    s.lp_file = out_dir / "calibration.lp";
    core::WriteLp(s.lp_file, lp);
    s.dome_file = out_dir / "calibration.dome";
    core::WriteRelightDome(s.dome_file, dome);
  }
}

// --- report ------------------------------------------------------------------------------------
void SpheresRun::WriteSpheresReport() {
  if (!o.write_report) return;
  {
    const fs::path dir = o.report_dir.empty() ? out_dir / "calibration-report" : o.report_dir;
    fs::create_directories(dir);
    report.summary_lines = {s.BriefReport()};
    for (int si = 0; si < ns; ++si) {
      const Box& b = boxes[si];
      cv::Mat mx(b.h, b.w, CV_32F, cv::Scalar(0));
      for (int k = 0; k < n; ++k)
        for (int i = 0; i < b.w * b.h; ++i) mx.ptr<float>()[i] = std::max(mx.ptr<float>()[i], crops[k][si].data()[i]);
      cv::Mat enc, u8, bgr;
      cv::pow(cv::min(mx, 1.0), 1 / 2.2, enc);
      enc.convertTo(u8, CV_8U, 255.0);
      cv::cvtColor(u8, bgr, cv::COLOR_GRAY2BGR);
      const double scale = std::min(1.0, 700.0 / std::max(b.w, b.h));
      if (scale < 1) cv::resize(bgr, bgr, cv::Size(), scale, scale, cv::INTER_AREA);
      const auto& sp = s.spheres[si];
      auto pt = [&](const Eigen::Vector2d& p) {
        return cv::Point(static_cast<int>((p.x() - b.x0) * scale + 0.5),
                         static_cast<int>((p.y() - b.y0) * scale + 0.5));
      };
      cv::circle(bgr, pt(sp.circle.centre_px), static_cast<int>(sp.circle.radius_px * scale), cv::Scalar(255, 200, 0),
                 1, cv::LINE_AA);
      for (int k = 0; k < n; ++k) {
        const Highlight& h = sp.highlights[k];
        if (!h.found) continue;
        const cv::Scalar colour = sp.used[k] ? cv::Scalar(0, 220, 0) : cv::Scalar(0, 0, 255);
        cv::circle(bgr, pt(h.pixel), 6, colour, 1, cv::LINE_AA);
        cv::putText(bgr, std::to_string(k), pt(h.pixel) + cv::Point(7, -7), cv::FONT_HERSHEY_PLAIN, 0.8, colour, 1,
                    cv::LINE_AA);
      }
      const std::string name = "sphere_" + std::to_string(si) + ".png";
      core::Image im(bgr.cols, bgr.rows, 3);
      for (int y = 0; y < bgr.rows; ++y)
        for (int x = 0; x < bgr.cols; ++x)
          for (int c = 0; c < 3; ++c) im.at(x, y, c) = core::SrgbToLinear(bgr.at<cv::Vec3b>(y, x)[2 - c] / 255.0f);
      core::WriteOptions wo;
      wo.bits = 8;
      core::WriteImage(dir / name, im.view(), wo);
      report.spheres.push_back({name, "Sphere " + std::to_string(si) + ": " + CircleText(sp.circle),
                                "the brightest value over all frames; every highlight marked with its frame's index "
                                "(green: used, red: flagged)"});
    }
    // The mask over the frames' mean, reduced.
    {
      double lo, hi;
      cv::minMaxLoc(mean_small, &lo, &hi);
      core::Image im(rw, rh, 3);
      for (int y = 0; y < rh; ++y)
        for (int x = 0; x < rw; ++x) {
          const float v = std::min(1.0f, mean_small.at<float>(y, x) / static_cast<float>(std::max(1e-6, hi)));
          const int fx = std::min(width - 1, x * factor + factor / 2),
                    fy = std::min(height - 1, y * factor + factor / 2);
          const bool on = mask.at(fx, fy) > 0.5f;
          im.at(x, y, 0) = on ? v : 0.3f * v + 0.4f;
          im.at(x, y, 1) = on ? v : 0.3f * v;
          im.at(x, y, 2) = on ? v : 0.3f * v;
        }
      core::WriteOptions wo;
      wo.bits = 8;
      core::WriteImage(dir / "mask.png", im.view(), wo);
    }
    report.mask.push_back({"mask.png", "sample mask",
                           Fmt(100 * s.mask_fraction, 3) +
                               "% of the frame, over the frames' mean; left out (red): the spheres' discs and the "
                               "background"});
    report.show_flags = true;
    for (const auto& f : s.flags)
      report.flags.push_back({f.file, f.sphere < 0 ? std::string("all") : std::to_string(f.sphere), f.kind, f.detail});
    report.notes = s.notes;
    s.report_html = WriteReport(dir, report).html;
  }
}

CalibrateSpheresSummary SpheresRun::Run() {
  ho = o.highlight;
  ho.inner_fraction = o.highlight_inner_fraction;
  frames = ListFolderFrames(folder, &width, &height);
  n = static_cast<int>(frames.size());
  s.width = width, s.height = height;
  for (const auto& f : frames) s.images.push_back(f.filename().string());
  threads = core::ResolveThreads(o.threads);
  clock_start = std::chrono::steady_clock::now();
  DecodeReduced();
  stage("reduced decode");
  FindSpheres();
  DropGlintlessReduced();
  RefineReducedOutlines();
  stage("search");
  ReadCrops();
  stage("full-resolution crops");
  OutlinesAndHighlights();
  DropGlintless();
  stage("outlines and highlights");
  SetUpCamera();
  FlagHighlights();
  CollectRays();
  ResolveLights();
  FillMissing();
  if (!AssembleCalibration()) return s;
  stage("lights");
  SampleMask();
  stage("mask");
  WriteOutputs();
  stage("output files");
  // Written: the calibration is usable (the report's summary says so).
  s.usable = true;
  s.message = "ok";
  WriteSpheresReport();
  stage("report");
  s.notes.push_back("wall time per stage: " + timing);
  return s;
}

}  // namespace

CalibrateSpheresSummary CalibrateSpheres(const fs::path& folder, const CalibrateSpheresOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) throw core::InputError({"", 0, 0, "calibrate spheres options"}, why);
  return SpheresRun(folder, o).Run();
}

}  // namespace photorig::calibration
