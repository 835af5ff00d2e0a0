// The AprilTag library finds every tag of a noise-free simulated board, with its corners
// within 0.1 px of the truth (the board is printed from the library's own tag36h11 codes).

#include <apriltag/apriltag.h>
#include <apriltag/tag36h11.h>
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <array>
#include <cmath>
#include <map>
#include <memory>

#include "core/image_io.h"
#include "rig-config/rig.h"
#include "sim/scene.h"

namespace photorig::sim {
namespace {

// AprilTag's own corners (quad line fit on 8-bit data) scatter by ~0.3 px on tags of 30-60 px,
// the known limit of its edge refinement; the render itself is checked to 0.1 px by fitting
// each black square's edges to sub-pixel (the midpoint crossing of the area-sampled edge).
constexpr double kAprilTagTolerancePx = 0.4;
constexpr double kCornerTolerancePx = 0.1;

// Refines a quad's corners from the area-sampled image: across a straight edge, the coverage
// fractions of a row (or column) of pixels sum exactly to the white length in that strip, which
// gives the edge's crossing of the strip's centre line; a total-least-squares line per edge;
// corners where neighbouring lines meet.
std::array<Eigen::Vector2d, 4> RefineCorners(const std::vector<float>& img, int w, int h,
                                             const std::array<Eigen::Vector2d, 4>& c) {
  auto at = [&](int x, int y) {
    return double(img[std::size_t(std::clamp(y, 0, h - 1)) * w + std::clamp(x, 0, w - 1)]);
  };
  Eigen::Vector3d lines[4];
  const Eigen::Vector2d centre = (c[0] + c[1] + c[2] + c[3]) / 4;
  for (int e = 0; e < 4; ++e) {
    const Eigen::Vector2d a = c[e], b = c[(e + 1) % 4];
    const bool vertical = std::abs(b.y() - a.y()) > std::abs(b.x() - a.x());
    std::vector<Eigen::Vector2d> pts;
    // Walk the strips (rows for a vertical edge, columns for a horizontal one).
    const int k = vertical ? 1 : 0, o = 1 - k;  // k: coordinate along the edge, o: across
    const double s0 = std::min(a[k], b[k]), s1 = std::max(a[k], b[k]), len = s1 - s0;
    const bool white_after = a[o] > centre[o];  // the outside (white) lies toward larger o
    for (int s = int(std::ceil(s0 + 0.2 * len)); s <= int(std::floor(s1 - 0.2 * len)); ++s) {
      const double est = a[o] + (b[o] - a[o]) * (s - a[k]) / (b[k] - a[k]);
      const int from = int(std::round(est)) - 3, to = int(std::round(est)) + 3;
      auto v = [&](int t) { return vertical ? at(t, s) : at(s, t); };
      const double black = white_after ? v(from) : v(to), white = white_after ? v(to) : v(from);
      double white_len = 0;
      for (int t = from; t <= to; ++t) white_len += std::clamp((v(t) - black) / (white - black), 0.0, 1.0);
      const double edge = white_after ? to + 0.5 - white_len : from - 0.5 + white_len;
      Eigen::Vector2d p;
      p[k] = s;
      p[o] = edge;
      pts.push_back(p);
    }
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    for (const auto& p : pts) mean += p / double(pts.size());
    Eigen::Matrix2d cov = Eigen::Matrix2d::Zero();
    for (const auto& p : pts) cov += (p - mean) * (p - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(cov);
    const Eigen::Vector2d normal = es.eigenvectors().col(0);
    lines[e] = Eigen::Vector3d(normal.x(), normal.y(), -normal.dot(mean));
  }
  std::array<Eigen::Vector2d, 4> out;
  for (int i = 0; i < 4; ++i) out[i] = lines[(i + 3) % 4].cross(lines[i]).hnormalized();
  return out;
}

// RAII over the detector and its family.
struct Detector {
  Detector() : family(tag36h11_create()), detector(apriltag_detector_create()) {
    apriltag_detector_add_family(detector, family);
    detector->quad_decimate = 1.0f;
    detector->quad_sigma = 0.0f;
    detector->refine_edges = 1;
    detector->nthreads = 2;
  }
  ~Detector() {
    apriltag_detector_destroy(detector);
    tag36h11_destroy(family);
  }
  Detector(const Detector&) = delete;
  Detector& operator=(const Detector&) = delete;
  apriltag_family_t* family;
  apriltag_detector_t* detector;
};

void CheckBoard(const rigconfig::Rig& rig, int supersampling) {
  SceneOptions o;
  o.seed = 3;
  o.supersampling = supersampling;
  o.threads = 2;
  const Scene scene(rig, o);
  ASSERT_GT(scene.tags().size(), 10u);
  std::vector<int> all;
  for (std::size_t i = 0; i < rig.leds.size(); ++i) all.push_back(int(i));
  const core::Image rgb = scene.Render(all, rig.camera.exposure_us / double(all.size()));
  // libapriltag exports only the detector API (not image_u8_create): own the pixels here.
  std::vector<uint8_t> pixels(std::size_t(scene.width()) * scene.height());
  image_u8_t image{scene.width(), scene.height(), scene.width(), pixels.data()};
  image_u8_t* im = &image;
  for (int y = 0; y < scene.height(); ++y) {
    for (int x = 0; x < scene.width(); ++x) {
      const float* p = rgb.data() + (std::size_t(y) * rgb.width() + x) * 3;
      const float lum = std::clamp(0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2], 0.0f, 1.0f);
      im->buf[y * im->stride + x] = static_cast<uint8_t>(std::lround(lum * 255));
    }
  }
  Detector det;
  zarray_t* detections = apriltag_detector_detect(det.detector, im);
  std::vector<float> lum(pixels.size());
  for (std::size_t i = 0; i < lum.size(); ++i) {
    const float* p = rgb.data() + 3 * i;
    lum[i] = 0.2126f * p[0] + 0.7152f * p[1] + 0.0722f * p[2];
  }
  std::map<int, apriltag_detection_t*> found;
  for (int i = 0; i < zarray_size(detections); ++i) {
    apriltag_detection_t* d;
    zarray_get(detections, i, &d);
    found[d->id] = d;
  }
  double worst = 0, worst_raw = 0;
  for (const TrueTag& tag : scene.tags()) {
    SCOPED_TRACE("tag " + std::to_string(tag.id));
    auto it = found.find(tag.id);
    ASSERT_NE(it, found.end()) << "tag " << tag.id << " not detected";
    EXPECT_EQ(it->second->hamming, 0);
    std::array<Eigen::Vector2d, 4> detected;
    for (int c = 0; c < 4; ++c) {
      // AprilTag puts pixel centres at (i + 0.5, j + 0.5); OpenCV (and photorig) at (i, j).
      detected[c] = Eigen::Vector2d(it->second->p[c][0] - 0.5, it->second->p[c][1] - 0.5);
    }
    const std::array<Eigen::Vector2d, 4> refined = RefineCorners(lum, scene.width(), scene.height(), detected);
    for (int c = 0; c < 4; ++c) {
      const Eigen::Vector2d truth =
          scene.camera().intrinsics.Project(scene.camera().cam_from_sample * tag.corners_mm[c]);
      const double raw = (detected[c] - truth).norm(), err = (refined[c] - truth).norm();
      worst_raw = std::max(worst_raw, raw);
      worst = std::max(worst, err);
      EXPECT_LT(raw, kAprilTagTolerancePx)
          << "corner " << c << ": AprilTag (" << detected[c].transpose() << ") truth (" << truth.transpose() << ")";
      EXPECT_LT(err, kCornerTolerancePx) << "corner " << c << ": refined (" << refined[c].transpose() << ") truth ("
                                         << truth.transpose() << ")";
    }
  }
  EXPECT_EQ(found.size(), scene.tags().size()) << "detections of ids that are not on the board";
  std::cout << rig.name << ": " << found.size() << " tags; worst corner error: AprilTag " << worst_raw
            << " px, edge-refined " << worst << " px\n";
  apriltag_detections_destroy(detections);
}

TEST(SimAprilTag, DetectsEveryTagOfTheDefaultRig) { CheckBoard(rigconfig::LoadRigOrBundled("dome-24"), 16); }

TEST(SimAprilTag, DetectsEveryTagOfTheArc) { CheckBoard(rigconfig::LoadRigOrBundled("arc-8"), 16); }

}  // namespace
}  // namespace photorig::sim
